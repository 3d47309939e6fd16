"""Every simulated plant as a Gymnasium environment (poleharness.gym.env).

The registered ids follow the registry: both variants of every SimulatedPlant, so a plant added
by a plugin (the `rig`, `lqr` ...) appears without a change here. check_env runs with Gymnasium's
warnings as errors. The identity with CartPole-v1 compares the environment's float64 internal
state, as tests/plugins/plants/test_barto_gymnasium_equivalence.py does for the plant itself.
"""

from __future__ import annotations

import math
import warnings

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import poleharness.gym  # noqa: F401  (registers the environments)
from poleharness.errors import HarnessError
from poleharness.gym.env import MAX_EPISODE_STEPS, PlantEnv, env_id, register_envs
from poleharness.plant import Plant, SimulatedPlant, Start
from poleharness.plugins.plants.barto import Barto
from poleharness.registry.entries import PluginInfo
from poleharness.registry.manager import Registry

IDS = sorted(i for i in gymnasium.registry if i.startswith("poleharness/"))
TOY = PluginInfo(name="toy", distribution="toy-dist", version="1", module="toy")


def to_thesis(gym_state):
    x, x_dot, theta, theta_dot = gym_state
    return np.array([-theta, -theta_dot, x, x_dot])


def test_every_simulated_plant_of_the_registry_has_both_environments(registry):
    simulated = [n for n in registry.names("plants")
                 if issubclass(registry.get("plants", n), SimulatedPlant)]
    assert {"barto", "geva"} <= set(simulated)
    expected = sorted(env_id(n, a) for n in simulated for a in ("discrete", "continuous"))
    assert IDS == expected
    assert "poleharness/barto-v0" in IDS and "poleharness/barto-continuous-v0" in IDS
    assert gymnasium.spec("poleharness/barto-v0").max_episode_steps == MAX_EPISODE_STEPS


def test_registration_is_generic_over_the_registry():
    class LivePole(Plant):
        """a live plant: a session only"""
        name, description, parameters = "live-pole", "live", ()
        state_names = ("theta",)
        starts = {"zero": Start("zero", "zero", (0.0,))}

        def session(self):
            raise NotImplementedError

    class ToyPole(Barto):
        """a third party's simulated plant"""
        name = "toy-pole-gymtest"

    registry = Registry()
    registry.add("plants", LivePole, TOY)
    registry.add("plants", ToyPole, TOY)
    ids = register_envs(registry)
    assert ids == ["poleharness/toy-pole-gymtest-v0", "poleharness/toy-pole-gymtest-continuous-v0"]
    env = gymnasium.make("poleharness/toy-pole-gymtest-v0")
    assert type(env.unwrapped.plant) is ToyPole
    assert register_envs(registry) == ids  # registering again is a no-op


@pytest.mark.parametrize("id_", IDS)
def test_check_env_passes_for_every_registered_plant_environment(id_):
    env = gymnasium.make(id_)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # Gymnasium's checker warns through warnings.warn
        check_env(env.unwrapped)
    plant = env.unwrapped.plant
    assert env.observation_space.shape == (len(plant.state_names),)
    assert env.observation_space.dtype == np.float64
    env.reset(seed=5)
    env.action_space.seed(5)
    steps, terminated = 0, False
    while not terminated and steps < 10_000:
        obs, reward, terminated, truncated, _ = env.step(env.action_space.sample())
        assert obs in env.observation_space and reward == 1.0 and not truncated
        assert terminated == bool(plant.failed(obs))  # termination is collapse, and only collapse
        assert np.array_equal(obs, env.unwrapped.state)
        steps += 1
    if plant.name in ("barto", "geva"):
        assert terminated and steps < 1000  # random ±10 N forces topple the cart-poles


def test_barto_environment_equals_cartpole_v1_under_the_sign_mapping():
    ours = gymnasium.make("poleharness/barto-v0", mu_p=0.0, mu_r=0.0, g=9.8)
    ours_continuous = gymnasium.make("poleharness/barto-continuous-v0", mu_p=0.0, mu_r=0.0, g=9.8)
    cartpole = gymnasium.make("CartPole-v1")
    rng = np.random.default_rng(314)
    episodes = steps = 0
    for episode in range(200):
        cartpole.reset(seed=episode)
        start = to_thesis(cartpole.unwrapped.state)
        obs, _ = ours.reset(options={"state": start})
        ours_continuous.reset(options={"state": start})
        assert np.array_equal(obs, start)
        terminated = False
        while not terminated:
            action = int(rng.integers(2))
            _, r_gym, terminated, truncated_gym, _ = cartpole.step(action)
            obs, r, ours_terminated, truncated, _ = ours.step(action)
            obs_c, _, terminated_c, _, _ = ours_continuous.step(np.array([1.0 if action else -1.0], np.float32))
            expected = to_thesis(cartpole.unwrapped.state)
            assert float(np.max(np.abs(obs - expected))) <= 1e-12, (episode, steps)
            assert np.array_equal(obs_c, obs)  # a = ±1 is the force ±10 N
            assert (ours_terminated, terminated_c, r, truncated) == (terminated, terminated, r_gym, truncated_gym)
            steps += 1
        episodes += 1
    assert episodes == 200 and steps > 200 * 8


def test_reset_is_seeded_and_starts_are_the_plants():
    env = gymnasium.make("poleharness/barto-v0")
    a, _ = env.reset(seed=11)
    b, _ = env.reset(seed=11)
    c, _ = env.reset(seed=12)
    assert np.array_equal(a, b) and not np.array_equal(a, c)
    assert np.all(np.abs(a) < 0.05)  # the `random` start, U(-0.05, 0.05) per variable
    zero, _ = env.reset(seed=11, options={"start": "perturbed-barto"})
    assert zero.tolist() == [math.radians(1.0), 0.0, 0.0, 0.0]
    fixed = gymnasium.make("poleharness/geva-v0", start="geva")
    assert fixed.reset(seed=1)[0].tolist() == [0.1, 0.2, 1.0, 1.0]
    with pytest.raises(HarnessError, match="unknown start state of plant 'barto' 'upright'"):
        env.reset(options={"start": "upright"})
    with pytest.raises(HarnessError, match="options\\['state'\\] must have the 4 values"):
        env.reset(options={"state": [0.0]})


def test_actions_parameters_and_rewards():
    env = PlantEnv("barto", reward="thesis", force=5.0, g=9.8)
    assert env.plant.params["g"] == 9.8
    assert env.force_of(1) == 5.0 and env.force_of(0) == -5.0 and env.force_of(np.int64(1)) == 5.0
    with pytest.raises(ValueError, match="action 2 is not in Discrete"):
        env.force_of(2)
    continuous = PlantEnv("barto", action="continuous")
    assert continuous.force_of(np.array([0.25], np.float32)) == 2.5
    assert continuous.force_of(np.array([3.0], np.float32)) == 10.0  # clipped to the space
    env.reset(seed=0, options={"start": "barto"})
    rewards = []
    terminated = False
    while not terminated:
        _, r, terminated, _, _ = env.step(1)
        rewards.append(r)
    assert rewards[-1] == -1.0 and set(rewards[:-1]) == {0.0} and len(rewards) > 1
    with pytest.raises(HarnessError, match="plant 'barto'"):
        gymnasium.make("poleharness/barto-v0", g=-1.0)
    with pytest.raises(HarnessError, match="action must be one of discrete, continuous"):
        PlantEnv("barto", action="both")
