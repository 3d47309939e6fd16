"""Optimizer `scgrbp`: Møller's scaled conjugate gradient (`scg`) with the exact H p of RBackprop
(appendix A) in place of his difference of gradients (eq 3.48) — section 3.7.2, "A place for
RBackprop", and section 3.9.3. This removes sigma and sigma_k (eq 3.49); everything else is `scg`.
"""

from __future__ import annotations

import numpy as np

from poleharness import hookimpl
from poleharness.nn.objective import Objective
from poleharness.plugins.optimizers.scg import SCALING, ScaledConjugateGradient
from poleharness.preset import FOLLOWS_THESIS


class ScaledConjugateGradientRBackprop(ScaledConjugateGradient):
    """Møller's scaled conjugate gradient with the exact H p by RBackprop (section 3.7.2)."""

    name = "scgrbp"
    presets = FOLLOWS_THESIS
    description = __doc__
    parameters = SCALING

    def hessian_times(self, objective: Objective, w: np.ndarray, g: np.ndarray, p: np.ndarray, pp: float) -> np.ndarray:
        """The exact H p at w by RBackprop; only the R pass is charged after the gradient at w."""
        return objective.hvp(w, p)


@hookimpl
def register_optimizers(register) -> None:
    register(ScaledConjugateGradientRBackprop)
