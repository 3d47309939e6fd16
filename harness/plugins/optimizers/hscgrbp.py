"""Optimizer `hscgrbp`: conjugate gradient with Hestenes-Stiefel directions and the
quadratic-optimal step along each direction, Hv by RBackprop (sections 3.7.1 and 3.9.3).

Directions v(i) = -g(i) + beta(i) v(i-1) (eq 3.24) with the Hestenes-Stiefel rule

    beta(i) = g(i)^T (g(i) - g(i-1)) / (v(i-1)^T (g(i) - g(i-1))).

Eq 3.26 as printed has v(i) in its denominator, which is not yet known when beta(i) is needed, and
the opposite sign; this is the standard Hestenes-Stiefel form (Hestenes & Stiefel 1952, as quoted by
Møller 1993), which on a quadratic with exact line minimisation gives directions conjugate in the
sense of eq 3.23. The step is r = -v^T g / v^T H v (eq 3.34), Hv exact from `objective.hvp`
(RBackprop, appendix A), so no line search is made: on a quadratic of n_w weights the method reaches
the minimum in at most n_w iterations.

When v^T H v <= 0 there is no minimum along v (the quadratic model is flat or a cap there, and
eq 3.34 would step towards a maximum or to infinity). The method then restarts: v = -g, and the step
is the default step of eq 3.17, r = 0.01/|g|. The directions also restart, v = -g, every `restart`
iterations since the last restart (the thesis: "the algorithm is restarted by setting beta to zero
for a step") — n_w by default — and when v(i-1)^T (g(i) - g(i-1)) = 0 leaves beta undefined.
"""

from __future__ import annotations

import numpy as np

from poleharness import hookimpl
from poleharness.budget import FlopCounter, axpy, dot
from poleharness.optimizer import Optimizer, default_step
from poleharness.params import Param
from poleharness.preset import FOLLOWS_THESIS

RESTART = Param(
    "restart", None, "restart the directions with v = -g after this many iterations (default: the number of weights)",
    kind=int, low=1, optional=True,
    source="thesis: section 3.7.1 (restarted after as many steps as there are weights)",
)


class HestenesStiefelRBackprop(Optimizer):
    """Hestenes-Stiefel conjugate gradient (eqs 3.24, 3.26 corrected) with the quadratic-optimal
    step of eq 3.34 and exact Hv by RBackprop; restarts along -g with eq 3.17's step where v^T H v <= 0."""

    name = "hscgrbp"
    presets = FOLLOWS_THESIS
    description = __doc__
    parameters = (RESTART,)

    def iterate(self, objective, w0):
        flops, n = objective.flops, objective.n_weights
        restart = self.params["restart"] or n
        w = w0
        f, g = objective.f_and_grad(w)
        flops.charge(n)
        v = -g
        since_restart = 0
        yield w, f
        while True:
            hv = objective.hvp(w, v)
            flops.charge(2 * dot(n) + 1)  # v^T H v, v^T g, the sign test
            vhv, vg = float(v @ hv), float(v @ g)
            if vhv > 0:
                flops.charge(2)
                r = -vg / vhv
            else:  # no minimum along v: restart along -g with the default step
                flops.charge(n)
                v, since_restart = -g, 0
                r = default_step(g, flops)
            flops.charge(axpy(n))
            w = w + r * v
            f, g_new = objective.f_and_grad(w)
            since_restart += 1
            v, since_restart = self._next_direction(v, g, g_new, since_restart, restart, flops)
            g = g_new
            yield w, f

    @staticmethod
    def _next_direction(
        v: np.ndarray, g: np.ndarray, g_new: np.ndarray, since_restart: int, restart: int, flops: FlopCounter,
    ) -> tuple[np.ndarray, int]:
        """Eq 3.24 with the Hestenes-Stiefel beta, or -g(i) at a restart; and the new count."""
        n = g.size
        if since_restart < restart:
            flops.charge(n + dot(n) + 1)  # y = g(i) - g(i-1), v^T y, the zero test
            y = g_new - g
            vy = float(v @ y)
            if vy != 0.0:
                flops.charge(dot(n) + 1 + axpy(n))
                return float(g_new @ y) / vy * v - g_new, since_restart
        flops.charge(n)
        return -g_new, 0


@hookimpl
def register_optimizers(register) -> None:
    register(HestenesStiefelRBackprop)
