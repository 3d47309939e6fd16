"""Test plants of the other shapes, all with the `barto` dynamics (so their trials can be compared
with the compiled `barto` plant's exactly):

- `live-barto`: a live-only plant (a `Plant` with `session()` only, no `step_one`), the barto
  equations in plain Python behind a session; its starts are named `upright` and `tilted`, so
  learners' default starts fall back to the plant's own (`upright`). `abort_trial` makes the
  session raise `TrialAborted` at step `abort_step` of that trial (a link's missed deadline).
- `py-barto`: a simulated plant whose `step_one` is plain Python (and no `step_rows`).
- `stepped-barto`: `barto` with its compiled `step_one` declared unusable by kernels, so the same
  arithmetic runs through the harness's step-by-step path.
"""

from __future__ import annotations

import math
from types import MappingProxyType

import numpy as np

from poleharness.params import Param
from poleharness.plant import Plant, Start, TrialAborted
from poleharness.plugins.plants.barto import Barto, accelerations
from poleharness.registry.entries import Entry, PluginInfo
from poleharness.registry.manager import Registry

#: The provider the test entries are registered under.
TEST_PLUGIN = PluginInfo("shapes-test", "shapes-test-dist", "0.1", "helpers.plant_shapes")


def py_step(s: tuple, u: float, p: np.ndarray) -> tuple:
    """`cartpole_step` in plain Python (its accelerations too): the same IEEE arithmetic."""
    theta, theta_dot, x, x_dot = s
    theta_acc, x_acc = accelerations.py_func(theta, theta_dot, x_dot, u, p)
    dt = p[7]
    return (theta + dt * theta_dot, theta_dot + dt * theta_acc, x + dt * x_dot, x_dot + dt * x_acc)


class PyBarto(Barto):
    """barto with a plain-Python step_one"""

    name = "py-barto"
    description = "test: barto with a plain-Python step_one"
    step_one = staticmethod(py_step)
    step_rows = None


class SteppedBarto(Barto):
    """barto, its compiled trials disabled: the harness runs it step by step"""

    name = "stepped-barto"
    description = "test: barto driven step by step"
    compiled = False


class LiveSession:
    """A session over the barto equations in plain Python, as a live device would be driven."""

    def __init__(self, plant: LiveBarto) -> None:
        self.plant = plant
        self.state: tuple = ()
        self.trial = 0
        self.steps = 0

    def reset(self, start: np.ndarray) -> np.ndarray:
        self.trial += 1
        self.steps = 0
        self.state = tuple(float(v) for v in start)
        return np.array(self.state)

    def apply(self, u: float) -> tuple[np.ndarray, bool]:
        self.steps += 1
        q = self.plant.params
        if self.trial == q["abort_trial"] and self.steps == q["abort_step"]:
            raise TrialAborted("link: reply missed its 20 ms deadline")
        self.state = py_step(self.state, u, self.plant.p)
        return np.array(self.state), bool(self.plant.failed(self.state))

    def close(self) -> None:
        LiveBarto.closed += 1


class LiveBarto(Plant):
    """A live-only cart-pole (session only) with the barto dynamics"""

    name = "live-barto"
    description = "test: a live-only plant, the barto equations behind a session"
    parameters = Barto.parameters + (
        Param("abort_trial", 0, "the session aborts this trial (0: none)", kind=int, low=0),
        Param("abort_step", 1, "at this step", kind=int, low=1),
    )
    state_names = Barto.state_names
    starts = MappingProxyType({
        "upright": Start("upright", "all zeros", (0.0, 0.0, 0.0, 0.0)),
        "tilted": Start("tilted", "theta = 1 degree", (math.radians(1.0), 0.0, 0.0, 0.0)),
    })
    closed = 0  # sessions closed, over all instances

    def __init__(self, **overrides) -> None:
        super().__init__(**overrides)
        physics = {k: v for k, v in self.params.items() if k not in ("abort_trial", "abort_step")}
        barto = Barto(**physics)
        self.p, self.bounds = barto.p, barto.bounds

    def session(self) -> LiveSession:
        return LiveSession(self)


def add(registry: Registry, kind: str, *classes: type) -> Registry:
    """Register test classes under `TEST_PLUGIN` (a fresh registry per module keeps the shared one clean)."""
    for cls in classes:
        registry.entries[kind][cls.name] = Entry(kind, cls.name, cls, TEST_PLUGIN)
    return registry


def shapes_registry() -> Registry:
    """The real plugins plus the test plants."""
    return add(Registry.load(strict=True), "plants", LiveBarto, PyBarto, SteppedBarto)
