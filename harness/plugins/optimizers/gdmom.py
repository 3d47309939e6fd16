"""Optimizer `gdmom`: gradient descent with momentum, dw(i) = -eta g(i) + alpha dw(i-1) (eq 3.20).

eta from eq 3.17, alpha = 0.9 by default (section 3.6.3); w(i+1) = w(i) + dw(i) (eq 3.19).
`gdmomB` (eq 3.63) is this algorithm with the gradient term scaled by (1 - alpha).
"""

from __future__ import annotations

import numpy as np

from poleharness import hookimpl
from poleharness.budget import axpy
from poleharness.optimizer import Optimizer, default_step
from poleharness.params import Param
from poleharness.preset import FOLLOWS_THESIS

ALPHA = (Param("alpha", 0.9, "momentum term alpha (section 3.6.3)", low=0.0, high=1.0, high_open=True,
               source="thesis: eq 3.20 (section 3.6.3; 0.9 for gdmom and gdmomB in sections 3.9.3-3.9.4)"),)


class Momentum(Optimizer):
    """Gradient descent with momentum, eq 3.20 (alpha = 0.9 by default)."""

    name = "gdmom"
    presets = FOLLOWS_THESIS
    description = __doc__
    parameters = ALPHA
    #: Scale of the gradient term: 1 for eq 3.20, (1 - alpha) for eq 3.63.
    damped = False

    def iterate(self, objective, w0):
        alpha = self.params["alpha"]
        w = w0
        f, g = objective.f_and_grad(w)
        eta = default_step(g, objective.flops) * ((1.0 - alpha) if self.damped else 1.0)
        dw = np.zeros_like(w)
        yield w, f
        while True:
            objective.flops.charge(axpy(w.size) + w.size + w.size)  # alpha dw - eta g, then w + dw
            dw = alpha * dw - eta * g
            w = w + dw
            f, g = objective.f_and_grad(w)
            yield w, f


@hookimpl
def register_optimizers(register) -> None:
    register(Momentum)
