"""Optimizer `deltabardelta`: Jacobs' (1988) delta-bar-delta, one step size per weight (section 3.8.1).

Each weight w_k has its own step size eta_k, changed after every gradient (eqs 3.55-3.56):
eta_k grows by the constant kappa when the gradient g_k(i) agrees in sign with the exponential
average of past gradients delta-bar_k(i-1), shrinks by the fraction phi when they disagree, and
stays put when either is zero; delta-bar_k(i) = (1 - theta) g_k(i) + theta delta-bar_k(i-1)
(eq 3.57), starting at 0. The weights take a gradient step with their own step sizes,
w(i+1) = w(i) - eta(i+1) * g(i) (elementwise); as in Jacobs 1988 the step uses the step sizes
just updated from g(i) (the thesis does not print the weight update).

The thesis's settings (section 3.8.1): phi = 0.1, theta = 0.7, and every eta_k starting at the
default step of eq 3.17, eta = 0.01 / |g(1)|, with kappa equal to that same step. Here `kappa`
is given as a multiple of that default step (1.0 reproduces the thesis). With 0 <= phi < 1 and
kappa >= 0 the step sizes stay positive: a decrease multiplies eta_k by (1 - phi).

Flops: one f_and_grad, the default step (`default_step`) and kappa (1) at the start; then each
iteration `update_flops(n)` = 8n + 2 for the step sizes, delta-bar and eta * g, n for the weight
update, and one f_and_grad.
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


def update_flops(n: int) -> int:
    """Flops of one `update` on n weights: delta-bar g and its sign (2n), -phi (1) times eta (n),
    the new eta (n), the new delta-bar ((1 - theta): 1, two products and a sum: 3n), eta g (n)."""
    return 8 * n + 2


def update(
    g: np.ndarray, delta_bar: np.ndarray, eta: np.ndarray,
    kappa: float, phi: float, theta: float, flops: FlopCounter,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One delta-bar-delta update from the gradient g(i): (eta(i+1), delta-bar(i), eta(i+1) * g(i)).

    eta(i+1) = eta(i) + kappa where delta-bar(i-1) g(i) > 0, eta(i) - phi eta(i) where < 0,
    eta(i) otherwise (eqs 3.55-3.56); delta-bar(i) by eq 3.57. The weight change is minus the
    returned product.
    """
    flops.charge(update_flops(g.size))
    agreement = np.sign(delta_bar * g)
    eta = eta + np.where(agreement > 0, kappa, np.where(agreement < 0, -phi * eta, 0.0))
    delta_bar = (1.0 - theta) * g + theta * delta_bar
    return eta, delta_bar, eta * g


class DeltaBarDelta(Optimizer):
    """Delta-bar-delta (Jacobs 1988), eqs 3.55-3.57: per-weight step sizes, phi 0.1, theta 0.7."""

    name = "deltabardelta"
    presets = FOLLOWS_THESIS
    description = __doc__
    parameters = (
        Param("phi", 0.1, "fraction by which a step size shrinks on disagreement (eq 3.56)",
              low=0.0, high=1.0, high_open=True, source="thesis: section 3.8.1"),
        Param("theta", 0.7, "weight of the past in the gradient average delta-bar (eq 3.57)",
              low=0.0, high=1.0, high_open=True, source="thesis: section 3.8.1"),
        Param("kappa", 1.0, "step-size increment on agreement (eq 3.56), a multiple of eq 3.17's default step",
              low=0.0, source="thesis: section 3.8.1 (kappa is the initial step of eq 3.17)"),
    )

    def iterate(self, objective: Objective, w0: np.ndarray) -> Iterator[tuple[np.ndarray, float]]:
        p = self.params
        w = w0
        f, g = objective.f_and_grad(w)
        step = default_step(g, objective.flops)
        objective.flops.charge(1)  # kappa times the default step
        kappa = p["kappa"] * step
        eta = np.full(w.size, step)
        delta_bar = np.zeros_like(w)
        yield w, f
        while True:
            eta, delta_bar, change = update(g, delta_bar, eta, kappa, p["phi"], p["theta"], objective.flops)
            objective.flops.charge(w.size)
            w = w - change
            f, g = objective.f_and_grad(w)
            yield w, f


@hookimpl
def register_optimizers(register) -> None:
    register(DeltaBarDelta)
