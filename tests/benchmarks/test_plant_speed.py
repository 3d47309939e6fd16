"""Steps per second: the `barto` plant (friction on, default parameters) beside Gymnasium's CartPole.

Not part of the default run (pyproject ignores tests/benchmarks). Run with

    python -m pytest tests/benchmarks -p no:cacheprovider -o addopts=""

Both sides run a bang-bang regulator u = 10 N * sign(k.s), k = table B.4's (-19, -7, 1, 2) on
(theta, theta_dot, x, x_dot). Gymnasium's theta is minus the thesis's, so on its observation
(x, x_dot, theta_g, theta_dot_g) the same rule is k.s = 19 theta_g + 7 theta_dot_g + x + 2 x_dot,
action 1 (+10 N) when positive, else 0 (-10 N), as `linear_force` gives -bang at zero.

single: one environment, 100,000 steps, a new trial from U(-0.05, 0.05) at each collapse.
        poleharness: repeated compiled `linear_trial` calls; gymnasium: a Python loop over
        `CartPole-v1`'s unwrapped `step`, with `reset` at termination. Same seed, so the same
        start states (gymnasium's reset draws U(-0.05, 0.05)^4 from default_rng(seed)'s stream).
batch:  4096 states stepped together, 100 steps a round. poleharness: `plant.step` on a
        (4096, 4) array, then `plant.failed` on the batch and a reset of the collapsed rows
        (timed, as Gymnasium's termination test and autoreset are inside its `step`);
        gymnasium: `CartPoleVectorEnv.step`. Both sides' force rule is a NumPy expression.
        Both keep states realistic (resets at collapse), so neither computes trig of exploding
        angles. In practice the regulator holds every state near upright on both sides (no
        collapses; Gymnasium's vector env also restarts each env at its 500-step limit), and
        `1-thread` repeats the poleharness batch with numba pinned to one thread, as NumPy is.

The rates and the ratios poleharness / gymnasium are in the terminal summary and in each
benchmark's extra_info; no wall time is asserted. The functional assertions check the number of
steps simulated and that the states stayed realistic.
"""

from __future__ import annotations

import math

import gymnasium
import numba
import numpy as np
import pytest
from gymnasium.envs.classic_control.cartpole import CartPoleVectorEnv

from poleharness.plugins.plants.barto import Barto
from poleharness.regulator import linear_trial

SEED = 12345
FORCE = 10.0
GAINS = np.array([-19.0, -7.0, 1.0, 2.0])  # table B.4, on (theta, theta_dot, x, x_dot)
GYM_GAINS = np.array([1.0, 2.0, 19.0, 7.0])  # the same rule on gymnasium's (x, x_dot, theta_g, theta_dot_g)
SINGLE_STEPS = 100_000
BATCH = 4096
BATCH_STEPS = 100  # batch steps per timed call
SPREAD = 0.05


def thesis_start(rng: np.random.Generator) -> tuple[float, float, float, float]:
    """A start drawn exactly as gymnasium's reset draws it (x, x_dot, theta_g, theta_dot_g), mapped."""
    x, x_dot, theta_g, theta_dot_g = rng.uniform(-SPREAD, SPREAD, 4)
    return (-theta_g, -theta_dot_g, x, x_dot)


# --- single environment --------------------------------------------------------------------


def poleharness_single(plant: Barto, seed: int, total: int) -> tuple[int, int]:
    """`total` steps of bang-bang control in compiled trials; (steps, collapses)."""
    step_one, p, bounds = type(plant).step_one, plant.p, plant.bounds
    rng = np.random.default_rng(seed)
    done = collapses = 0
    while done < total:
        steps, collapsed, _ = linear_trial(step_one, p, bounds, GAINS, 0.0, FORCE, thesis_start(rng), total - done)
        done += steps
        collapses += collapsed
    return done, collapses


def gymnasium_single(env, seed: int, total: int) -> tuple[int, int]:
    """`total` steps of the same bang-bang rule in a plain Python loop; (steps, collapses)."""
    obs, _ = env.reset(seed=seed)
    collapses = 0
    for _ in range(total):
        x, x_dot, theta, theta_dot = obs
        action = 1 if 19.0 * theta + 7.0 * theta_dot + x + 2.0 * x_dot > 0.0 else 0
        obs, _, terminated, _, _ = env.step(action)
        if terminated:
            collapses += 1
            obs, _ = env.reset()
    return total, collapses


def test_single_poleharness(benchmark, record_rate):
    plant = Barto()
    assert plant.p[5] > 0.0 and plant.p[6] > 0.0  # friction on
    poleharness_single(plant, SEED, 1000)  # compile / load the numba cache outside the timing
    steps, collapses = benchmark.pedantic(
        poleharness_single, args=(plant, SEED, SINGLE_STEPS), rounds=30, iterations=1, warmup_rounds=1
    )
    assert steps == SINGLE_STEPS
    assert 0 <= collapses <= SINGLE_STEPS // 2
    benchmark.extra_info["collapses"] = collapses
    record_rate(benchmark, "single", "poleharness", SINGLE_STEPS)


def test_single_gymnasium(benchmark, record_rate):
    env = gymnasium.make("CartPole-v1").unwrapped
    try:
        steps, collapses = benchmark.pedantic(
            gymnasium_single, args=(env, SEED, SINGLE_STEPS), rounds=5, iterations=1, warmup_rounds=1
        )
    finally:
        env.close()
    assert steps == SINGLE_STEPS
    assert 0 <= collapses <= SINGLE_STEPS // 2
    benchmark.extra_info["collapses"] = collapses
    record_rate(benchmark, "single", "gymnasium", SINGLE_STEPS)


# --- batch of 4096 ---------------------------------------------------------------------------


class PoleharnessBatch:
    """4096 states under bang-bang control; rows that leave the bounds restart from U(-0.05, 0.05)."""

    def __init__(self, plant: Barto, seed: int) -> None:
        self.plant = plant
        self.rng = np.random.default_rng(seed)
        self.low = plant.bounds[:, 0].copy()
        self.high = plant.bounds[:, 1].copy()
        self.states = self.rng.uniform(-SPREAD, SPREAD, (BATCH, 4))
        self.stepped = 0
        self.resets = 0

    def run(self, steps: int) -> None:
        plant, rng = self.plant, self.rng
        states = self.states
        for _ in range(steps):
            forces = np.where(states @ GAINS > 0.0, FORCE, -FORCE)
            states = plant.step(states, forces)
            failed = plant.failed(states)  # the compiled batch collapse check (NaN is outside)
            n = int(np.count_nonzero(failed))
            if n:
                states[failed] = rng.uniform(-SPREAD, SPREAD, (n, 4))
                self.resets += n
        self.states = states
        self.stepped += steps * BATCH


class GymnasiumBatch:
    """CartPoleVectorEnv(4096) under the same rule; its autoreset restarts terminated envs."""

    def __init__(self, seed: int) -> None:
        self.env = CartPoleVectorEnv(num_envs=BATCH)
        self.obs, _ = self.env.reset(seed=seed)
        self.stepped = 0
        self.terminations = 0
        self.truncations = 0

    def run(self, steps: int) -> None:
        env, obs = self.env, self.obs
        for _ in range(steps):
            actions = (obs @ GYM_GAINS > 0.0).astype(np.int64)
            obs, _, terminated, truncated, _ = env.step(actions)
            self.terminations += int(np.count_nonzero(terminated))
            self.truncations += int(np.count_nonzero(truncated))
        self.obs = obs
        self.stepped += steps * BATCH


def test_batch_reset_restarts_rows_that_leave_the_bounds():
    """The reset path of the batch loop (the bang-bang regulator rarely exercises it)."""
    batch = PoleharnessBatch(Barto(), SEED)
    batch.states[:3] = [(0.3, 0.0, 0.0, 0.0), (0.0, 0.0, -2.5, 0.0), (np.nan, 0.0, 0.0, 0.0)]
    kept = batch.states[3:].copy()
    batch.run(1)
    assert batch.resets == 3 and batch.stepped == BATCH
    assert np.all(np.abs(batch.states[:3]) < SPREAD)
    assert np.all((batch.states > batch.low) & (batch.states < batch.high))
    assert not np.allclose(batch.states[3:], kept)  # the others were stepped, not reset


@pytest.mark.parametrize("threads", [None, 1], ids=["default-threads", "1-thread"])
def test_batch_poleharness(benchmark, record_rate, threads):
    """`plant.step` threads over rows (numba prange); `1-thread` pins it to one, like NumPy."""
    plant = Barto()
    batch = PoleharnessBatch(plant, SEED)
    previous = numba.get_num_threads()
    if threads is not None:
        numba.set_num_threads(threads)
    try:
        batch.run(2)  # compile / load the numba cache outside the timing
        before = batch.stepped
        rounds, warmup = 30, 1
        benchmark.pedantic(batch.run, args=(BATCH_STEPS,), rounds=rounds, iterations=1, warmup_rounds=warmup)
        used = numba.get_num_threads()
    finally:
        numba.set_num_threads(previous)
    assert batch.stepped - before == (rounds + warmup) * BATCH_STEPS * BATCH
    # every row is strictly inside the bounds after its reset, so none drifts towards large angles
    assert batch.states.shape == (BATCH, 4)
    assert np.all((batch.states > batch.low) & (batch.states < batch.high))
    benchmark.extra_info["row_resets"] = batch.resets
    benchmark.extra_info["numba_threads"] = used
    side = "poleharness" if threads is None else f"poleharness-{threads}thread"
    record_rate(benchmark, "batch", side, BATCH_STEPS * BATCH)


def test_batch_gymnasium(benchmark, record_rate):
    batch = GymnasiumBatch(SEED)
    rounds, warmup = 30, 1
    try:
        benchmark.pedantic(batch.run, args=(BATCH_STEPS,), rounds=rounds, iterations=1, warmup_rounds=warmup)
        state = batch.env.state  # (4, n): x, x_dot, theta, theta_dot
    finally:
        batch.env.close()
    assert batch.stepped == (rounds + warmup) * BATCH_STEPS * BATCH
    # autoreset keeps it realistic: at most one step past the bounds before the reset
    assert state.shape == (4, BATCH) and np.all(np.isfinite(state))
    assert np.all(np.abs(state[2]) < 2 * math.radians(12.0)) and np.all(np.abs(state[0]) < 2 * 2.4)
    benchmark.extra_info["terminations"] = batch.terminations
    benchmark.extra_info["truncations"] = batch.truncations  # its 500-step limit, then autoreset
    record_rate(benchmark, "batch", "gymnasium", BATCH_STEPS * BATCH)
