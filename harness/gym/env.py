"""Every simulated plant as a Gymnasium environment (`PlantEnv`), registered as
``poleharness/NAME-v0`` (discrete actions) and ``poleharness/NAME-continuous-v0``.

- Observation: the plant's state in its own order, units and sign convention (the cart-pole's
  is (theta, theta_dot, x, x_dot) of eq 6.1, theta > 0 leaning towards -x, figure B.1), float64,
  in a Box of the whole finite float64 range (a collapsing step leaves the plant's bounds, so
  the bounds are not the space; they are `env.unwrapped.plant.bounds`).
- Actions: ``Discrete(2)``, action 1 the force +`force` and 0 the force -`force` (the thesis's
  bang-bang ±10 N, Barto et al.'s and CartPole's convention); or (``-continuous-``) a
  ``Box(-1, 1, (1,), float32)``, the force ``force * clip(a, -1, 1)`` (a normalised space, as
  Gymnasium recommends).
- Dynamics: the plant's own `step_one`, the one implementation of its physics.
- Termination: collapse, the state outside the plant's bounds (or NaN): `Plant.failed`.
  Truncation: registered with ``max_episode_steps=100_000`` (a trial of 100,000 steps is a
  success, 2000 s at dt = 0.02 s); pass ``max_episode_steps=-1`` to `gymnasium.make` for none.
- Reward: ``reward="survival"`` (default) gives +1 for every step, the terminating one included
  (CartPole's); ``reward="thesis"`` gives 0, and -1 at the collapse (Barto et al. 1983's
  reinforcement, the one the harness's learners see).
- Reset: ``env.reset(seed=...)`` seeds the environment's generator (`np_random`), from which a
  drawn start takes its state (`Start.draw`); the start is `start` (constructor) or
  ``options={"start": NAME}``: by default the plant's ``random`` start when it has one (each
  variable from U(-0.05, 0.05), as CartPole's), else its `default_start`. ``options={"state":
  [...]}`` starts from a given state.

Keyword arguments of `gymnasium.make` other than these are the plant's parameters, validated as
``--plant-param`` values are: ``gymnasium.make("poleharness/barto-v0", mu_p=0, mu_r=0, g=9.8)`` is
CartPole-v1's plant (tests/gym/test_gym_env.py checks it step for step under the sign mapping).
"""

from __future__ import annotations

import math
import re
from functools import lru_cache
from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces

from poleharness.errors import HarnessError
from poleharness.plant import SimulatedPlant, outside
from poleharness.registry.manager import Registry

NAMESPACE = "poleharness"
#: The success criterion's length: the episodes' time limit as registered.
MAX_EPISODE_STEPS = 100_000
#: The bang-bang force of Barto et al. (table B.3's 10 N), the actions' scale.
FORCE = 10.0
ACTIONS = ("discrete", "continuous")
REWARDS = ("survival", "thesis")
_BIG = np.finfo(np.float64).max


@lru_cache(maxsize=1)
def _registry() -> Registry:
    """The plugins, loaded once per process (quietly: a command's own registry reports problems)."""
    return Registry.load(strict=False, warn=lambda message: None)


def env_id(plant: str, action: str = "discrete") -> str:
    """The registered id of `plant`'s environment with `action` ("discrete" or "continuous")."""
    return f"{NAMESPACE}/{plant}{'' if action == 'discrete' else '-continuous'}-v0"


class PlantEnv(gymnasium.Env):
    """A simulated plant as a `gymnasium.Env` (module docstring): `plant` is a plant name in the
    registry or a `SimulatedPlant` subclass; other keyword arguments are its parameters."""

    metadata: dict[str, Any] = {"render_modes": []}

    def __init__(self, plant: str | type[SimulatedPlant], action: str = "discrete", force: float = FORCE,
                 start: str | None = None, reward: str = "survival", render_mode: str | None = None,
                 **params: Any) -> None:
        cls = _registry().get("plants", plant) if isinstance(plant, str) else plant
        if not (isinstance(cls, type) and issubclass(cls, SimulatedPlant)):
            raise HarnessError(f"plant {getattr(cls, 'name', cls)!r} is not a simulated plant: "
                               "only a SimulatedPlant steps from any state, as an environment must")
        if action not in ACTIONS:
            raise HarnessError(f"action must be one of {', '.join(ACTIONS)}, got {action!r}")
        if reward not in REWARDS:
            raise HarnessError(f"reward must be one of {', '.join(REWARDS)}, got {reward!r}")
        if not (isinstance(force, (int, float)) and math.isfinite(force) and force > 0):
            raise HarnessError(f"force must be a positive finite number of newtons, got {force!r}")
        if render_mode is not None:
            raise HarnessError(f"{cls.name!r} environments do not render (render_mode {render_mode!r})")
        self.plant = cls(**params)
        self.start_name = start if start is not None else (
            "random" if "random" in self.plant.starts else self.plant.default_start)
        self.plant.start(self.start_name)  # an unknown start is an error now, not at reset
        self.action, self.force, self.reward_kind = action, float(force), reward
        self.render_mode = None
        n = len(self.plant.state_names)
        self.observation_space = spaces.Box(-_BIG, _BIG, (n,), np.float64)
        self.action_space = spaces.Discrete(2) if action == "discrete" else spaces.Box(-1.0, 1.0, (1,), np.float32)
        self.metadata = {**type(self).metadata, "render_fps": 1.0 / self.plant.dt}
        self._step_one = type(self.plant).step_one
        self.state: tuple[float, ...] = tuple(0.0 for _ in range(n))

    def force_of(self, action: Any) -> float:
        """The force (N) an action applies: ±force for Discrete(2), force * clip(a, -1, 1) for the Box."""
        if self.action == "discrete":
            if action not in (0, 1):
                raise ValueError(f"action {action!r} is not in Discrete(2) (0: -force, 1: +force)")
            return self.force if action == 1 else -self.force
        return self.force * float(np.clip(np.asarray(action, dtype=np.float64).reshape(-1)[0], -1.0, 1.0))

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        options = options or {}
        n = len(self.plant.state_names)
        if "state" in options:
            state = np.asarray(options["state"], dtype=np.float64)
            if state.shape != (n,):
                raise HarnessError(f"options['state'] must have the {n} values ({', '.join(self.plant.state_names)})")
        else:
            state = self.plant.start(options.get("start", self.start_name)).draw(self.np_random, n)
        self.state = tuple(float(v) for v in state)
        return np.array(self.state, dtype=np.float64), {}

    def step(self, action: Any):
        self.state = tuple(self._step_one(self.state, self.force_of(action), self.plant.p))
        terminated = bool(outside(self.state, self.plant.bounds))
        if self.reward_kind == "survival":
            reward = 1.0
        else:
            reward = -1.0 if terminated else 0.0
        return np.array(self.state, dtype=np.float64), reward, terminated, False, {}


def _simulated(registry: Registry) -> dict[str, type[SimulatedPlant]]:
    """The registry's simulated plants by name (conflicting names left out)."""
    plants = {}
    for name in registry.names("plants"):
        obj = registry.entries["plants"][name].obj
        if ("plants", name) not in registry.conflicts and isinstance(obj, type) and issubclass(obj, SimulatedPlant):
            plants[name] = obj
    return plants


_ID = re.compile(r"[\w.-]+")


def register_envs(registry: Registry | None = None) -> list[str]:
    """Register both environments of every simulated plant of `registry` (the installed plugins'
    when None) with Gymnasium, once; the ids registered by this or an earlier call."""
    registry = _registry() if registry is None else registry
    ids = []
    for name, cls in _simulated(registry).items():
        if not _ID.fullmatch(name):
            continue  # a name Gymnasium's ids cannot carry
        for action in ACTIONS:
            id_ = env_id(name, action)
            if id_ not in gymnasium.registry:
                gymnasium.register(id_, entry_point="poleharness.gym.env:PlantEnv",
                                   max_episode_steps=MAX_EPISODE_STEPS,
                                   kwargs={"plant": cls, "action": action})
            ids.append(id_)
    return ids
