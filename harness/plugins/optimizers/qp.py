"""Optimizer `qp`: Fahlman's (1988) quickprop, section 3.8.3.

Each weight is treated as if the objective were a parabola in that weight alone, fitted to the
gradients g(i-1), g(i) either side of the previous change dw(i-1); the quickprop step jumps to
its minimum (eq 3.60):

    dw_qp(i) = -g(i) dw(i-1) / (g(i) - g(i-1)),

mended as the thesis describes after eq 3.60:
- a zero denominator (no curvature information) gives dw_qp = 0 for that weight (the thesis's
  rule; Fahlman's code takes mu dw(i-1) there), and the gradient term below keeps it moving;
- a step to a maximum of the parabola (its curvature (g(i) - g(i-1)) / dw(i-1) < 0) is replaced
  by mu dw(i-1), mu = 1.75;
- every quickprop step is limited to mu times the previous change: |dw_qp| <= mu |dw(i-1)|. The
  thesis says "the minimum of the quickprop weight change and 1.75 times the previous weight
  change", read here as a limit on the size of every quickprop step, forward or back (Fahlman's
  code applies it as one test on the ratio of slopes, which agrees with this when the previous
  change went downhill).
Then a gradient step -eta g(i) is added (eq 3.61), with eta the default step of eq 3.17 times
the parameter `eta`.

Correction of eq 3.61 (a slip of the printed thesis). As printed, eq 3.61 adds the gradient term only
where g(i) g(i-1) < 0, so from a zero start (dw(0) = 0, hence dw_qp = 0, and no g(0)) the weights
never move, and a weight whose change became zero stays stuck, contradicting the text beside it
("this starts the algorithm when all the quickprop steps are zero, and helps to change weights
whose previous changes were zero"). Fahlman 1988 adds the gradient term where the slope still
points the way the weight last moved (g(i) dw(i-1) < 0), and where dw(i-1) = 0 takes the plain
gradient step alone. That is what is implemented (`gradient_term = "fahlman"`); the first
iteration, where dw(0) = 0 for every weight, is therefore a plain gradient step of eq 3.17's size.
`gradient_term = "printed"` keeps eq 3.61's sign-change test but with the same zero-change rule,
so the printed variant also starts. Fahlman's other modifications (adding 0.1 to sigma', a weight
decay term, an arctan error) are not part of the thesis's comparison and not implemented.

Flops: one f_and_grad, the default step (`default_step`) and eta (1) at the start; then each
iteration `quickprop_flops(n)` + `gradient_flops(n)` = 16n, n for the weight update, and one
f_and_grad.
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np

from poleharness import hookimpl
from poleharness.budget import FlopCounter
from poleharness.nn.objective import Objective
from poleharness.optimizer import Optimizer, default_step
from poleharness.params import Param
from poleharness.preset import FOLLOWS_THESIS

GRADIENT_TERMS = ("fahlman", "printed")


def quickprop_flops(n: int) -> int:
    """Flops of one `quickprop_step` on n weights. Eq 3.60: g(i-1) - g(i), its test for zero,
    g(i) over it, times dw(i-1) (4n); the maximum test (g(i-1) - g(i)) dw(i-1) > 0 (2n);
    mu dw(i-1) and its size (2n); the bound's negation and the two-sided limit (3n)."""
    return 11 * n


def quickprop_step(g: np.ndarray, g_prev: np.ndarray, dw_prev: np.ndarray, mu: float, flops: FlopCounter) -> np.ndarray:
    """The quickprop step of eq 3.60, mended: 0 where the denominator is 0, mu dw(i-1) where the
    parabola has a maximum, and limited to mu |dw(i-1)| in size."""
    flops.charge(quickprop_flops(g.size))
    denominator = g_prev - g
    flat = denominator == 0
    dw_qp = np.divide(g, denominator, out=np.zeros_like(g), where=~flat) * dw_prev
    growth = mu * dw_prev
    limit = np.abs(growth)
    dw_qp = np.where(denominator * dw_prev > 0, growth, dw_qp)
    return np.minimum(np.maximum(dw_qp, -limit), limit)


def gradient_flops(n: int) -> int:
    """Flops of the gradient term of `update` on n weights: its test (a product and a
    comparison, 2n), dw(i-1) = 0 (n), eta g(i) and the sum (2n)."""
    return 5 * n


def update(
    g: np.ndarray, g_prev: np.ndarray, dw_prev: np.ndarray,
    eta: float, mu: float, gradient_term: str, flops: FlopCounter,
) -> np.ndarray:
    """The weight change dw(i) of eq 3.61, corrected as the module describes."""
    dw_qp = quickprop_step(g, g_prev, dw_prev, mu, flops)
    flops.charge(gradient_flops(g.size))
    other = dw_prev if gradient_term == "fahlman" else g_prev
    add = (g * other < 0) | (dw_prev == 0)
    return np.where(add, dw_qp - eta * g, dw_qp)


class Quickprop(Optimizer):
    """Quickprop (Fahlman 1988), eqs 3.60-3.61: per-weight parabola steps, growth at most 1.75."""

    name = "qp"
    presets = FOLLOWS_THESIS
    description = __doc__
    parameters = (
        Param("mu", 1.75, "maximum growth factor of a weight's change (section 3.8.3)", low=0.0, low_open=True,
              source="thesis: section 3.8.3"),
        Param("eta", 1.0, "step of the gradient term (eq 3.61), a multiple of eq 3.17's default step",
              low=0.0, low_open=True, source="thesis: eq 3.61 (the default step of eq 3.17)"),
        Param("gradient_term", "fahlman", "where the gradient term is added: 'fahlman' where g(i) dw(i-1) < 0 "
              "(Fahlman 1988), 'printed' where g(i) g(i-1) < 0 (eq 3.61); both also where dw(i-1) = 0",
              kind=str, choices=GRADIENT_TERMS,
              source="authors: Fahlman 1988 (eq 3.61 as printed never moves from a zero start)"),
    )

    def iterate(self, objective: Objective, w0: np.ndarray) -> Iterator[tuple[np.ndarray, float]]:
        p = self.params
        w = w0
        f, g = objective.f_and_grad(w)
        step = default_step(g, objective.flops)
        objective.flops.charge(1)  # eta times the default step
        eta = p["eta"] * step
        g_prev, dw = np.zeros_like(w), np.zeros_like(w)
        yield w, f
        while True:
            dw = update(g, g_prev, dw, eta, p["mu"], p["gradient_term"], objective.flops)
            objective.flops.charge(w.size)
            w = w + dw
            g_prev = g
            f, g = objective.f_and_grad(w)
            yield w, f


@hookimpl
def register_optimizers(register) -> None:
    register(Quickprop)
