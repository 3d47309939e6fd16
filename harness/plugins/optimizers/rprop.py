"""Optimizer `rprop`: resilient back-propagation (Riedmiller & Braun 1993), section 3.8.2.

Each weight w_k has its own step size eta_k and moves by it against the sign of its gradient,
ignoring the gradient's magnitude. The step size grows by eta_plus (1.2), at most to eta_max (1),
while consecutive gradients g_k(i), g_k(i-1) agree in sign, and shrinks by eta_minus (0.5), at
least to eta_min (1e-7), when they disagree (eq 3.58). The weight change is -sign(g_k(i)) eta_k(i)
when g_k(i) g_k(i-1) >= 0 and 0 otherwise (eq 3.59), and after a sign change the stored previous
gradient is set to zero (the thesis's text after eq 3.59), so the next iteration steps with the
reduced eta_k and leaves it unchanged.

Which RProp: this is the thesis's eqs 3.58-3.59 as printed. Riedmiller & Braun's 1993 RProp also
zeroes the stored gradient after a sign change but, instead of a zero change, takes back the
previous weight change ("weight-backtracking"); the thesis's variant without backtracking is the
one Igel & Huesken (2000) call iRprop-. So every weight change is exactly +-eta_k or 0.

Step sizes start at the default step of eq 3.17, eta = 0.01 / |g(1)| (section 3.8.2), clipped into
[eta_min, eta_max]; the first iteration has no previous gradient (taken as 0), so it steps
-sign(g) eta.

Flops: one f_and_grad, the default step (`default_step`) and its clipping (2) at the start; then
each iteration `update_flops(n)` = 7n for eqs 3.58-3.59, n for the weight update, and one
f_and_grad.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import numpy as np

from poleharness import hookimpl
from poleharness.budget import FlopCounter
from poleharness.errors import HarnessError
from poleharness.nn.objective import Objective
from poleharness.optimizer import Optimizer, default_step
from poleharness.params import Param
from poleharness.preset import FOLLOWS_THESIS


def update_flops(n: int) -> int:
    """Flops of one `update` on n weights: the signs of g(i) and g(i-1) and their product (3n),
    the scaled step size (n) and its bound (n, eq 3.58), the negated sign times eta (2n, eq 3.59)."""
    return 7 * n


def update(
    g: np.ndarray, g_prev: np.ndarray, eta: np.ndarray,
    eta_plus: float, eta_minus: float, eta_max: float, eta_min: float, flops: FlopCounter,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Eqs 3.58-3.59 for the gradient g(i) and the stored g(i-1): (weight change, eta(i), the
    gradient to store for the next iteration, zero where the sign changed).

    Signs are multiplied rather than gradients, so tiny gradients cannot underflow to "no sign".
    """
    flops.charge(update_flops(g.size))
    sign = np.sign(g)
    agreement = sign * np.sign(g_prev)
    grow, shrink = agreement > 0, agreement < 0
    eta = np.where(grow, np.minimum(eta_plus * eta, eta_max),
                   np.where(shrink, np.maximum(eta_minus * eta, eta_min), eta))
    sign = np.where(shrink, 0.0, sign)
    return -sign * eta, eta, np.where(shrink, 0.0, g)


class RProp(Optimizer):
    """RProp, eqs 3.58-3.59 (no weight-backtracking): per-weight steps of +-eta_k, eta in [1e-7, 1]."""

    name = "rprop"
    presets = FOLLOWS_THESIS
    description = __doc__
    parameters = (
        Param("eta_plus", 1.2, "growth factor of a step size while the gradient keeps its sign (eq 3.58)",
              low=1.0, source="thesis: eq 3.58"),
        Param("eta_minus", 0.5, "shrink factor of a step size when the gradient changes sign (eq 3.58)",
              low=0.0, high=1.0, low_open=True, source="thesis: eq 3.58"),
        Param("eta_max", 1.0, "largest step size (eq 3.58)", low=0.0, low_open=True,
              source="thesis: section 3.8.2 (eq 3.58's eta_max = 1)"),
        Param("eta_min", 1e-7, "smallest step size (eq 3.58)", low=0.0, low_open=True,
              source="thesis: section 3.8.2 (eq 3.58's eta_min = 1e-7)"),
    )

    def __init__(self, **overrides: Any) -> None:
        super().__init__(**overrides)
        if self.params["eta_min"] > self.params["eta_max"]:
            raise HarnessError(
                f"eta_min ({self.params['eta_min']:g}) must not exceed eta_max ({self.params['eta_max']:g}) "
                f"of optimizer {self.name!r}"
            )

    def iterate(self, objective: Objective, w0: np.ndarray) -> Iterator[tuple[np.ndarray, float]]:
        p = self.params
        w = w0
        f, g = objective.f_and_grad(w)
        step = default_step(g, objective.flops)
        objective.flops.charge(2)  # clip into [eta_min, eta_max]
        eta = np.full(w.size, min(max(step, p["eta_min"]), p["eta_max"]))
        g_prev = np.zeros_like(w)
        yield w, f
        while True:
            dw, eta, g_prev = update(g, g_prev, eta, p["eta_plus"], p["eta_minus"], p["eta_max"], p["eta_min"],
                                     objective.flops)
            objective.flops.charge(w.size)
            w = w + dw
            f, g = objective.f_and_grad(w)
            yield w, f


@hookimpl
def register_optimizers(register) -> None:
    register(RProp)
