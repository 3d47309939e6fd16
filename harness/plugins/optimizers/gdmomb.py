"""Optimizer `gdmomB`: momentum with a damped gradient term,
dw(i) = -(1 - alpha) eta g(i) + alpha dw(i-1) (eq 3.63); eta from eq 3.17, alpha = 0.9 by default."""

from __future__ import annotations

from poleharness import hookimpl
from poleharness.plugins.optimizers.gdmom import Momentum
from poleharness.preset import FOLLOWS_THESIS


class MomentumB(Momentum):
    """Gradient descent with momentum, eq 3.63: the gradient term scaled by (1 - alpha)."""

    name = "gdmomB"
    presets = FOLLOWS_THESIS
    description = __doc__
    damped = True


@hookimpl
def register_optimizers(register) -> None:
    register(MomentumB)
