"""Reference optimizers `scipy-bfgs`, `scipy-cg`, `scipy-lbfgsb`: scipy.optimize.minimize's BFGS,
CG (Polak-Ribiere) and L-BFGS-B on the same objectives, for comparison with this project's own.

Every function and gradient evaluation scipy asks for goes through the objective and is charged
with this project's counts, so all optimizers are compared under one flop budget; scipy's own
vector and matrix arithmetic is not charged (it is not visible from outside), which favours
these references. Their tolerances are set to zero so that they run until the budget is spent
(or scipy stops on its own, e.g. at a loss of precision).
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np
import scipy.optimize

from poleharness import hookimpl
from poleharness.budget import FlopBudgetExhausted
from poleharness.optimizer import Optimizer, OptimizeResult, Progress, StopOptimizing

_OPTIONS = {
    "BFGS": {"gtol": 0.0, "maxiter": 10**9},
    "CG": {"gtol": 0.0, "maxiter": 10**9},
    "L-BFGS-B": {"gtol": 0.0, "ftol": 0.0, "maxiter": 10**9, "maxfun": 10**9},
}


class ScipyReference(Optimizer):
    """Base of the scipy references: runs scipy.optimize.minimize and records its iterates."""

    method: ClassVar[str]

    def minimize(self, objective, w0, max_iterations=None, progress=None) -> OptimizeResult:
        """scipy's loop, with the harness's `Progress` recording and checking each of its iterates."""
        progress = progress if progress is not None else Progress(objective, w0, max_iterations)

        def record(w: np.ndarray) -> None:
            progress.record(w, objective.f(w))  # the point scipy just evaluated: reused, not charged again

        stop = "converged"
        try:
            start = progress.w.copy()
            objective.f_and_grad(start)
            record(start)
            options = dict(_OPTIONS[self.method])
            scipy.optimize.minimize(objective.f_and_grad, start, jac=True, method=self.method,
                                    callback=record, options=options)
        except FlopBudgetExhausted:
            stop = "flops"
        except StopOptimizing as stopped:
            stop = stopped.reason
        return progress.result(stop)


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
