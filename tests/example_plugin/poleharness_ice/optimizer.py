"""Optimizer `backtrack`: steepest descent with a backtracking (Armijo) line search.

From w with gradient g, try w - eta g; while f there exceeds f(w) - c eta |g|^2 (the sufficient
decrease condition), shrink eta by `shrink` and try again; accept the first point that passes,
take its gradient, and grow eta by `grow` for the next iteration. The search has converged when
the gradient is zero or eta falls below `eta_min`.

Flops (poleharness.budget's table) besides the objective's own evaluations, which the objective
charges: |g|^2, a length-n dot product (2n - 1); per trial point, w - eta g (a*x + y, 2n), the
bound f - c eta |g|^2 (3) and its comparison (1); each change of eta (1).
"""

from __future__ import annotations

from poleharness.budget import axpy, dot
from poleharness.optimizer import Optimizer
from poleharness.params import Param


class Backtrack(Optimizer):
    """Steepest descent with a backtracking (Armijo) line search."""

    name = "backtrack"
    description = "Steepest descent with a backtracking (Armijo) line search"
    parameters = (
        Param("eta", 0.1, "initial step size", low=0.0, low_open=True,
              source="harness: a first step; it adapts at once"),
        Param("shrink", 0.5, "factor of eta after a failed trial point", low=0.0, high=1.0, low_open=True, high_open=True,
              source="harness: halve on failure"),
        Param("grow", 2.0, "factor of eta after an accepted point", low=1.0, source="harness: double on success"),
        Param("c", 1e-4, "sufficient decrease constant of the Armijo condition", low=0.0, high=1.0, low_open=True,
              high_open=True, source="harness: a small sufficient-decrease constant"),
        Param("eta_min", 1e-12, "converged when eta falls below this", low=0.0, low_open=True,
              source="harness: a convergence tolerance"),
    )

    def iterate(self, objective, w0):
        q, flops = self.params, objective.flops
        w = w0
        f, g = objective.f_and_grad(w)
        eta = q["eta"]
        yield w, f
        while True:
            flops.charge(dot(w.size))
            gg = float(g @ g)
            if gg == 0.0:
                return
            while True:
                flops.charge(axpy(w.size) + 3 + 1)
                trial = w - eta * g
                if objective.f(trial) <= f - q["c"] * eta * gg:
                    break
                flops.charge(1)
                eta *= q["shrink"]
                if eta < q["eta_min"]:
                    return
            w = trial
            f, g = objective.f_and_grad(w)  # f was just evaluated here: only the gradient is charged
            flops.charge(1)
            eta *= q["grow"]
            yield w, f
