"""Variable metric optimizers (section 3.7.3): DFP and BFGS, each with lnsrch or linmin.

One class, `VariableMetric`, parametrised by the inverse-Hessian update (`update`: "dfp" or
"bfgs") and the line search (`line_search`: "lnsrch" or "linmin", from `poleharness.linesearch`);
the modules `bfgslnsrch`, `bfgslinmin`, `dfplnsrch` and `dfplinmin` each register a subclass.

Each iteration searches along p = -B g from w (B the estimate of the inverse Hessian, g the
gradient), with s = w(i+1) - w(i) the weight change and d = g(i+1) - g(i) the change of gradient
(eq 3.51), then updates B:
- DFP (eq 3.50): B += s s^T / (s^T d) - (B d)(B d)^T / (d^T B d).
- BFGS, the standard inverse update (Press et al. 1992): B += (1 + d^T B d / s^T d) s s^T / s^T d
  - (B d s^T + s d^T B) / s^T d, i.e. DFP's update plus (d^T B d) u u^T with u = s / s^T d -
  B d / d^T B d (eq 3.53). Thesis slips corrected: eq 3.52 adds that term to DFP's *A(i+1)*, it
  belongs on the DFP update of B itself; eq 3.54 writes the step as B times the change of
  gradient, the step direction is -B g.
The update is skipped (B kept) unless s^T d > sqrt(eps |s|^2 |d|^2), Numerical Recipes dfpmin's
test that the curvature along s is positive beyond rounding error (`eps`, default the float64
machine epsilon); this keeps B symmetric positive definite, so p is downhill.

Start and line search: B starts as the identity (as dfpmin), so the first step is -g, the full
quasi-Newton step for B = I (`first_step = "newton"`, the default); `first_step = "eq3.17"`
shortens that first step to eq 3.17's default step, -eta g with eta = 0.01 / |g(1)|, B still the
identity. (B itself is not scaled to eta I: a badly scaled B is corrected only slowly, by DFP
especially; with lnsrch's step bound the full first step is harmless.) lnsrch limits every step to
stpmax = stpmx max(|w(1)|, n) (dfpmin's bound; stpmx = 100); linmin minimises along p and then
takes the gradient at its point (one more `grad`, charged). When a line search finds no lower
point, B is reset to the identity; when that happens with B already the identity (a
steepest-descent direction), the optimizer has converged and stops.

Flops per iteration, besides the line search's own (see `poleharness.linesearch`): p = -B g,
matvec(n, n) + n; s and d, 2n; B d, matvec(n, n); s^T d, d^T B d, |s|^2 and |d|^2, 4 dot(n); the
skip test, 4; unless skipped, the update, `dfp_update_flops(n)` or `bfgs_update_flops(n)` (the
multiplies and adds of its outer products). At the start: one f_and_grad; for lnsrch, stpmax
(|w(1)|, the max, times stpmx: dot(n) + 3); for first_step = "eq3.17", the default step
(`default_step`) and shortening p (n).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator
from typing import ClassVar

import numpy as np

from poleharness.budget import FlopCounter, dot, matvec
from poleharness.linesearch import linmin, lnsrch
from poleharness.nn.objective import Objective
from poleharness.optimizer import Optimizer, default_step
from poleharness.params import Param


def dfp_update_flops(n: int) -> int:
    """s / s^T d and B d / d^T B d (2n), the two outer products (2n^2), their difference and the
    sum with B (2n^2)."""
    return 4 * n * n + 2 * n


def bfgs_update_flops(n: int) -> int:
    """u = s / s^T d (n), c = s^T d + d^T B d (1), c u - B d (2n), the outer products
    (c u - B d) u^T and u (B d)^T (2n^2), their difference and the sum with B (2n^2)."""
    return 4 * n * n + 3 * n + 1


def dfp_update(B: np.ndarray, s: np.ndarray, Bd: np.ndarray, sd: float, dBd: float) -> None:
    """B += s s^T / s^T d - (B d)(B d)^T / d^T B d, in place (eq 3.50)."""
    B += np.outer(s / sd, s) - np.outer(Bd / dBd, Bd)


def bfgs_update(B: np.ndarray, s: np.ndarray, Bd: np.ndarray, sd: float, dBd: float) -> None:
    """The BFGS inverse update in place: with u = s / s^T d, B += (s^T d + d^T B d) u u^T
    - (B d) u^T - u (B d)^T, the standard form (1 + d^T B d / s^T d) s s^T / s^T d
    - (B d s^T + s d^T B) / s^T d."""
    u = s / sd
    B += np.outer((sd + dBd) * u - Bd, u) - np.outer(u, Bd)


UPDATES = {"dfp": (dfp_update, dfp_update_flops), "bfgs": (bfgs_update, bfgs_update_flops)}

COMMON = (
    Param("first_step", "newton", "the first step: newton (-g, B = I) or eq3.17 (-g scaled to eq 3.17's "
          "default step)", kind=str, choices=("newton", "eq3.17"),
          source="authors: Press et al. 1992 (dfpmin starts from B = I)"),
    Param("eps", float(np.finfo(np.float64).eps), "skip the update unless s.d > sqrt(eps |s|^2 |d|^2)",
          low=0.0, high=1.0,
          source="authors: Press et al. 1992 (dfpmin's curvature test, at float64's machine epsilon)"),
)
LNSRCH = (
    Param("stpmx", 100.0, "lnsrch's longest step, times max(|w(1)|, n) (dfpmin's STPMX)",
          low=0.0, low_open=True, source="authors: Press et al. 1992 (dfpmin's STPMX)"),
    Param("alf", 1e-4, "lnsrch's sufficient-decrease fraction",
          low=0.0, high=1.0, low_open=True, high_open=True, source="authors: Press et al. 1992 (lnsrch's ALF)"),
    Param("tolx", 1e-7, "lnsrch fails when the step changes no weight by this fraction",
          low=0.0, low_open=True, source="authors: Press et al. 1992 (lnsrch's TOLX)"),
)
LINMIN = (
    Param("tol", 2e-4, "linmin's fractional tolerance on the step along p (Brent)", low=0.0, low_open=True,
          source="authors: Press et al. 1992 (linmin's TOL)"),
    Param("max_iterations", 100, "linmin's limit on bracketing and on Brent iterations", kind=int, low=1,
          source="authors: Press et al. 1992 (brent's ITMAX)"),
)
#: The parameters of each line search's variants.
PARAMETERS = {"lnsrch": COMMON + LNSRCH, "linmin": COMMON + LINMIN}

#: Weights with their objective and gradient.
Point = tuple[np.ndarray, float, np.ndarray]
#: A line search as the optimizer uses it: (w, f, g, p) -> the point found.
Search = Callable[[np.ndarray, float, np.ndarray, np.ndarray], Point]


class VariableMetric(Optimizer):
    """A variable metric method: `update` ("dfp" or "bfgs") with `line_search` ("lnsrch" or
    "linmin"). `inverse_hessian` holds the current estimate B while `iterate` runs."""

    update: ClassVar[str]
    line_search: ClassVar[str]
    inverse_hessian: np.ndarray

    def iterate(self, objective: Objective, w0: np.ndarray) -> Iterator[tuple[np.ndarray, float]]:
        flops, n = objective.flops, w0.size
        w = w0
        f, g = objective.f_and_grad(w)
        yield w, f
        search = self._searcher(objective, w)
        B = self.inverse_hessian = np.eye(n)
        identity, shorten = True, self.params["first_step"] == "eq3.17"
        while True:
            flops.charge(matvec(n, n) + n)
            p = -(B @ g)
            if shorten:
                eta = default_step(g, flops)
                flops.charge(n)
                p *= eta
                shorten = False
            w_new, f_new, g_new = search(w, f, g, p)
            if not f_new < f:
                if identity:
                    return
                B[:] = np.eye(n)
                identity = True
            else:
                flops.charge(2 * n)
                s, d = w_new - w, g_new - g
                if self._update(B, s, d, flops):
                    identity = False
                w, f, g = w_new, f_new, g_new
            yield w, f

    def _searcher(self, objective: Objective, w0: np.ndarray) -> Search:
        """The configured line search, returning the start where it finds no lower point;
        lnsrch's stpmax is fixed from w0, as dfpmin does."""
        params = self.params
        if self.line_search == "linmin":
            def search(w: np.ndarray, f: float, g: np.ndarray, p: np.ndarray) -> Point:
                found = linmin(objective, w, p, f, params["tol"], params["max_iterations"])
                if not found.f < f:
                    return w, f, g
                return found.w, found.f, objective.grad(found.w)
            return search
        objective.flops.charge(dot(w0.size) + 3)
        stpmax = params["stpmx"] * max(math.sqrt(float(w0 @ w0)), w0.size)

        def search(w: np.ndarray, f: float, g: np.ndarray, p: np.ndarray) -> Point:
            found = lnsrch(objective, w, f, g, p, stpmax, params["alf"], params["tolx"])
            return found.w, found.f, found.g
        return search

    def _update(self, B: np.ndarray, s: np.ndarray, d: np.ndarray, flops: FlopCounter) -> bool:
        """Update B in place from the weight change s and gradient change d, unless the skip test
        fails; True if updated."""
        n = s.size
        flops.charge(matvec(n, n) + 4 * dot(n) + 4)
        Bd = B @ d
        sd, dBd, ss, dd = float(s @ d), float(d @ Bd), float(s @ s), float(d @ d)
        if not sd > math.sqrt(self.params["eps"] * ss * dd):
            return False
        rule, rule_flops = UPDATES[self.update]
        flops.charge(rule_flops(n))
        rule(B, s, Bd, sd, dBd)
        return True
