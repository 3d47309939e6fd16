"""Plant `ice`: the cart-pole on ice, a simulated plant with its own compiled dynamics.

The frictionless cart-pole (appendix B's eqs B.23-B.24 with mu_p = mu_r = 0 and I = m l^2 / 3),
integrated by Euler's method with step dt; positions advance with the velocities at the start of
the step. State (theta, theta_dot, x, x_dot), theta > 0 leaning towards -x, so a positive force
raises theta_ddot:

    theta_ddot = (g sin(theta) + cos(theta) (u - m l theta_dot^2 sin(theta)) / (M + m))
                 / (l (4/3 - m cos(theta)^2 / (M + m)))
    x_ddot     = (u + m l (theta_ddot cos(theta) - theta_dot^2 sin(theta))) / (M + m)

The physics is written once, in `ice_step` (numba-compiled, so learners' trial kernels call it in
their compiled loops); `ice_step_rows` applies the same function to the rows of a batch.
"""

from __future__ import annotations

import math
from types import MappingProxyType

import numpy as np
from numba import njit

from poleharness.params import Param
from poleharness.plant import SimulatedPlant, Start

# Indices into the packed parameter vector p (see `Ice.packed`).
G, DT, INV_TOTAL, ML, M_FRAC, L = range(6)


@njit(cache=True)
def ice_step(s: tuple, u: float, p: np.ndarray) -> tuple:
    """One Euler step of dt = p[DT] seconds from state tuple `s` under force `u`: the next state."""
    theta, theta_dot, x, x_dot = s
    sin, cos = math.sin(theta), math.cos(theta)
    w2 = theta_dot * theta_dot
    theta_acc = (p[G] * sin + cos * p[INV_TOTAL] * (u - p[ML] * w2 * sin)) / (
        p[L] * (4.0 / 3.0 - p[M_FRAC] * cos * cos))
    x_acc = (u + p[ML] * (theta_acc * cos - w2 * sin)) * p[INV_TOTAL]
    dt = p[DT]
    return theta + dt * theta_dot, theta_dot + dt * theta_acc, x + dt * x_dot, x_dot + dt * x_acc


@njit(cache=True)
def ice_step_rows(states: np.ndarray, u: np.ndarray, p: np.ndarray, out: np.ndarray) -> None:
    """`ice_step` applied to every row of `states`, written into `out`."""
    for i in range(states.shape[0]):
        out[i, 0], out[i, 1], out[i, 2], out[i, 3] = ice_step(
            (states[i, 0], states[i, 1], states[i, 2], states[i, 3]), u[i], p)


#: The start states the harness's learners ask for by default, and their meaning here.
STARTS = MappingProxyType({
    "barto": Start("barto", "all zeros", (0.0, 0.0, 0.0, 0.0)),
    "perturbed-barto": Start("perturbed-barto", "theta = 1 degree, the rest zero", (math.radians(1.0), 0.0, 0.0, 0.0)),
    "random": Start("random", "each variable from U(-0.05, 0.05), seeded"),
})

THETA_LIMIT = math.radians(12.0)
X_LIMIT = 2.4


class Ice(SimulatedPlant):
    """Cart-pole on ice: the frictionless cart-pole (eqs B.23-B.24 without friction), Euler step 0.02 s."""

    name = "ice"
    description = "Cart-pole on ice: the frictionless cart-pole (eqs B.23-B.24 without friction)"
    parameters = (
        Param("g", 9.81, "gravity, m/s^2", low=0.0, low_open=True, source="thesis: table B.3"),
        Param("M", 1.0, "cart mass, kg", low=0.0, low_open=True, source="thesis: table B.3"),
        Param("m", 0.1, "pole mass, kg", low=0.0, low_open=True, source="authors: Barto et al. 1983"),
        Param("l", 0.5, "pivot to the pole's centre of mass, m", low=0.0, low_open=True, source="thesis: table B.3"),
        Param("dt", 0.02, "Euler integration step, s", low=0.0, low_open=True, high=1.0, source="thesis: table B.3"),
    )
    state_names = ("theta", "theta_dot", "x", "x_dot")
    starts = STARTS
    step_one = ice_step
    step_rows = ice_step_rows

    def __init__(self, **overrides: object) -> None:
        super().__init__(**overrides)
        self.bounds = np.array([[-THETA_LIMIT, THETA_LIMIT], [-np.inf, np.inf], [-X_LIMIT, X_LIMIT], [-np.inf, np.inf]])

    def packed(self) -> np.ndarray:
        q = self.params
        total = q["M"] + q["m"]
        return np.array([q["g"], q["dt"], 1.0 / total, q["m"] * q["l"], q["m"] / total, q["l"]], dtype=np.float64)
