"""Reference optimizers `scipy-bfgs`, `scipy-cg`, `scipy-lbfgsb`: scipy.optimize.minimize's BFGS,
CG (Polak-Ribiere) and L-BFGS-B on the same objectives, for comparison with this project's own.

Every function and gradient evaluation scipy asks for goes through the objective and is charged
with this project's counts, so all optimizers are compared under one flop budget; scipy's own
vector and matrix arithmetic is not charged (it is not visible from outside), which favours
these references. Their tolerances are set to zero so that they run until the budget is spent
(or scipy stops on its own, e.g. at a loss of precision).
"""

from __future__ import annotations

import math
from typing import ClassVar

import numpy as np
import scipy.optimize

from poleharness import hookimpl
from poleharness.budget import FlopBudgetExhausted
from poleharness.optimizer import OptimizeResult, Optimizer

_OPTIONS = {
    "BFGS": {"gtol": 0.0, "maxiter": 10**9},
    "CG": {"gtol": 0.0, "maxiter": 10**9},
    "L-BFGS-B": {"gtol": 0.0, "ftol": 0.0, "maxiter": 10**9, "maxfun": 10**9},
}


class ScipyReference(Optimizer):
    """Base of the scipy references: runs scipy.optimize.minimize and records its iterates."""

    method: ClassVar[str]

    def minimize(self, objective, w0, max_iterations=None) -> OptimizeResult:
        curve: list[dict[str, float]] = []
        last = [np.array(w0, dtype=np.float64), math.nan]

        def record(w: np.ndarray) -> None:
            f = objective.f(w)  # the point scipy just evaluated: reused, not charged again
            last[0], last[1] = np.array(w), f
            curve.append({"iteration": len(curve), "flops": objective.flops.spent, "objective": f,
                          "training_error": objective.training_error(w)})
            if max_iterations is not None and len(curve) > max_iterations:
                raise StopIteration

        stop = "converged"
        try:
            objective.f_and_grad(last[0])
            record(last[0])
            options = dict(_OPTIONS[self.method])
            scipy.optimize.minimize(objective.f_and_grad, last[0], jac=True, method=self.method,
                                    callback=record, options=options)
        except FlopBudgetExhausted:
            stop = "flops"
        except StopIteration:
            stop = "iterations"
        return OptimizeResult(last[0], float(last[1]), max(len(curve) - 1, 0), stop, curve)


class ScipyBFGS(ScipyReference):
    """scipy.optimize BFGS (reference; only its evaluations are charged)."""

    name = "scipy-bfgs"
    description = __doc__
    method = "BFGS"


class ScipyCG(ScipyReference):
    """scipy.optimize CG, Polak-Ribiere (reference; only its evaluations are charged)."""

    name = "scipy-cg"
    description = __doc__
    method = "CG"


class ScipyLBFGSB(ScipyReference):
    """scipy.optimize L-BFGS-B (reference; only its evaluations are charged)."""

    name = "scipy-lbfgsb"
    description = __doc__
    method = "L-BFGS-B"


@hookimpl
def register_optimizers(register) -> None:
    register(ScipyBFGS)
    register(ScipyCG)
    register(ScipyLBFGSB)
