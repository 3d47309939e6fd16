"""The `barto` plant with friction zeroed and g = 9.8 is Gymnasium's CartPole-v1, step for step.

Gymnasium's state is (x, x_dot, theta, theta_dot) with theta positive leaning towards +x; the
thesis's is (theta, theta_dot, x, x_dot) with theta positive leaning towards -x (appendix B,
figure B.1), so theta_thesis = -theta_gym and theta_dot_thesis = -theta_dot_gym. Action 1 is
+10 N and 0 is -10 N in both. Comparisons use the environment's float64 internal state
`env.unwrapped.state`, never its float32 observations.

Gymnasium is a test-only (dev extra) dependency; it is imported normally so that a missing dev
install fails rather than skips.
"""

from __future__ import annotations

import math

import gymnasium
import numpy as np

from poleharness.plugins.plants.barto import Barto

TOL = 1e-12
FORCE = 10.0
EPISODES = 1000
BATCH = 256
MAX_EPISODE_STEPS = 10_000  # random forces end an episode within a few dozen steps


def frictionless() -> Barto:
    return Barto(mu_p=0.0, mu_r=0.0, g=9.8)


def to_thesis(gym_state: np.ndarray) -> np.ndarray:
    """Gymnasium (x, x_dot, theta, theta_dot) to thesis (theta, theta_dot, x, x_dot)."""
    x, x_dot, theta, theta_dot = gym_state
    return np.array([-theta, -theta_dot, x, x_dot], dtype=np.float64)


def to_gym(state: np.ndarray) -> np.ndarray:
    """Thesis (theta, theta_dot, x, x_dot) to Gymnasium (x, x_dot, theta, theta_dot)."""
    theta, theta_dot, x, x_dot = state
    return np.array([x, x_dot, -theta, -theta_dot], dtype=np.float64)


def internal_state(env) -> np.ndarray:
    state = env.state
    assert isinstance(state, np.ndarray) and state.dtype == np.float64 and state.shape == (4,)
    return state


def test_sign_mapping_round_trips():
    s = np.array([0.1, -0.2, 0.3, -0.4])
    assert np.array_equal(to_thesis(to_gym(s)), s)


def test_episodes_match_gymnasium_step_for_step():
    plant = frictionless()
    env = gymnasium.make("CartPole-v1").unwrapped
    rng = np.random.default_rng(20240601)
    total_steps = 0
    worst = 0.0
    try:
        for episode in range(EPISODES):
            env.reset(seed=1000 + episode)
            state = to_thesis(internal_state(env))
            assert not plant.failed(state)
            for step in range(1, MAX_EPISODE_STEPS + 1):
                action = int(rng.integers(2))
                state = plant.step(state, FORCE if action == 1 else -FORCE)
                _, _, terminated, truncated, _ = env.step(action)
                expected = to_thesis(internal_state(env))
                error = float(np.max(np.abs(state - expected)))
                worst = max(worst, error)
                assert error <= TOL, (
                    f"episode {episode} step {step}: plant {state} vs gymnasium {expected} (max |diff| {error:.3g})"
                )
                assert plant.failed(state) == terminated, (
                    f"episode {episode} step {step}: plant failed={plant.failed(state)} "
                    f"but gymnasium terminated={terminated} at {state} (gymnasium {expected})"
                )
                assert not truncated
                total_steps += 1
                if terminated:
                    break
            else:
                raise AssertionError(f"episode {episode} did not terminate in {MAX_EPISODE_STEPS} steps")
    finally:
        env.close()
    # every episode compared at least its terminating step; random forces give a few thousand
    assert total_steps >= EPISODES * 8
    assert worst <= TOL


def test_batch_step_matches_gymnasium():
    plant = frictionless()
    rng = np.random.default_rng(7)
    theta_limit = math.radians(12.0)
    # random states strictly inside the bounds of table B.2, with brisk velocities
    states = np.column_stack(
        [
            rng.uniform(-0.99 * theta_limit, 0.99 * theta_limit, BATCH),
            rng.uniform(-2.0, 2.0, BATCH),
            rng.uniform(-2.35, 2.35, BATCH),
            rng.uniform(-2.0, 2.0, BATCH),
        ]
    )
    actions = rng.integers(2, size=BATCH)
    forces = np.where(actions == 1, FORCE, -FORCE)

    expected = np.empty_like(states)
    terminated = np.empty(BATCH, dtype=bool)
    for i in range(BATCH):
        env = gymnasium.make("CartPole-v1").unwrapped
        env.reset(seed=i)
        env.state = to_gym(states[i])
        _, _, terminated[i], _, _ = env.step(int(actions[i]))
        expected[i] = to_thesis(internal_state(env))
        env.close()

    before = states.copy()
    got = plant.step(states, forces)
    assert np.array_equal(states, before), "plant.step must not write its input"
    assert got.shape == (BATCH, 4) and got.dtype == np.float64
    error = np.abs(got - expected)
    assert float(error.max()) <= TOL, f"max |diff| {error.max():.3g} at row {int(error.max(axis=1).argmax())}"
    # the batch form is the one-state form row by row, exactly
    for i in range(BATCH):
        assert np.array_equal(got[i], plant.step(states[i], forces[i]))
    assert [plant.failed(row) for row in got] == terminated.tolist()
    # the batch is not degenerate: both force signs, and some rows leave the bounds after the step
    assert 0 < actions.sum() < BATCH
    assert 0 < terminated.sum() < BATCH
