"""Plant `ice-rig`: a live-shaped plant, driven only through its session (reset, apply).

It stands in for a rig over a link (chapter 5): the harness cannot step it from an arbitrary
state, only reset it to a start and apply one force per control period `dt`. Behind the session
here is the `ice` simulation with the rig's actuator: the force is clamped to +-`force_limit`,
and a force that is not finite parks the rig, which ends the trial as a collapse. A real rig's
session would send the force over its link and read the sensors back instead.
"""

from __future__ import annotations

import math

import numpy as np

from poleharness.params import Param
from poleharness.plant import Plant

from poleharness_ice.plant import STARTS, THETA_LIMIT, X_LIMIT, Ice


def out_of_bounds(state: np.ndarray) -> bool:
    """The rig's collapse test: the pole past 12 degrees, the cart past 2.4 m, or a bad reading."""
    theta, _, x, _ = (float(v) for v in state)
    return not (abs(theta) < THETA_LIMIT and abs(x) < X_LIMIT)  # NaN compares false: a collapse


class RigSession:
    """One connection to the rig: `reset(start)` then `apply(u)` once per control period."""

    def __init__(self, rig: "IceRig") -> None:
        self.limit = rig.params["force_limit"]
        self.simulation = Ice(dt=rig.params["dt"])
        self.state = (0.0, 0.0, 0.0, 0.0)

    def reset(self, start: np.ndarray) -> np.ndarray:
        self.state = tuple(float(v) for v in start)
        return np.array(self.state)

    def apply(self, u: float) -> tuple[np.ndarray, bool]:
        if not math.isfinite(u):  # the rig parks: the trial ends
            return np.array(self.state), True
        u = min(max(u, -self.limit), self.limit)
        self.state = Ice.step_one(self.state, u, self.simulation.p)
        observed = np.array(self.state)
        return observed, out_of_bounds(observed)


class IceRig(Plant):
    """A live-shaped stand-in for a cart-pole rig over a link: the session shape only."""

    name = "ice-rig"
    description = "A rig stand-in driven only through its session: the ice cart-pole with a saturating actuator"
    parameters = (
        Param("dt", 0.02, "control period of the link, s (50 Hz)", low=0.0, low_open=True, high=1.0,
              source="harness: the rig's 50 Hz link"),
        Param("force_limit", 10.0, "the actuator's largest force, N", low=0.0, low_open=True,
              source="harness: the actuator's range"),
    )
    state_names = ("theta", "theta_dot", "x", "x_dot")
    starts = STARTS

    def session(self) -> RigSession:
        return RigSession(self)

    def failed(self, state: np.ndarray) -> bool:
        # Only for poleharness releases whose step-by-step loop tests the start state with the
        # plant's failed(); the session's apply() reports every collapse itself.
        return out_of_bounds(state)
