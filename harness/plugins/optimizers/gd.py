"""Optimizer `gd`: steepest descent, w(i+1) = w(i) - eta g(i) (eq 3.16), eta from eq 3.17."""

from __future__ import annotations

from poleharness import hookimpl
from poleharness.budget import axpy
from poleharness.optimizer import Optimizer, default_step
from poleharness.preset import FOLLOWS_THESIS


class GradientDescent(Optimizer):
    """Steepest descent with the default step size of eq 3.17 (eq 3.16)."""

    name = "gd"
    presets = FOLLOWS_THESIS
    description = __doc__

    def iterate(self, objective, w0):
        w = w0
        f, g = objective.f_and_grad(w)
        eta = default_step(g, objective.flops)
        yield w, f
        while True:
            objective.flops.charge(axpy(w.size))
            w = w - eta * g
            f, g = objective.f_and_grad(w)
            yield w, f


@hookimpl
def register_optimizers(register) -> None:
    register(GradientDescent)
