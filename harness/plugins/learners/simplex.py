"""Learner `simplex`: Nelder and Mead's downhill simplex in the regulator's parameter space
(section 6.3.3), in the manner of Numerical Recipes' amoeba (Press et al. 1992, section 10.4),
written here from the published algorithm.

The objective is f(p) = 1/duration with the duration in steps (eq 6.2), minimised. The initial
simplex is the thesis's (section 6.3.3, `initial_simplex`): the origin and the tips of the unit
vectors, scaled by 2 and translated by -1 so that it sits over the origin; its n + 1 vertices
are the first n + 1 trials. Each iteration reflects the worst vertex through the centroid of
the others, then expands (by 2) after a new best or contracts (by 1/2) after a reflection no
better than the second worst, and shrinks every vertex halfway towards the best when the
contraction fails too: amoeba's moves, each replacing the worst vertex only by a lower point.

Convergence (what the thesis calls "converged to a local optimum", section 6.4; it ends the run
as a failure) is amoeba's test: the relative spread of the vertex values,
2|f_hi - f_lo| / (|f_hi| + |f_lo| + 1e-10) < `ftol` (NR's ftol; the thesis gives none). Added
here, since a simplex can shrink onto a point or flatten without its values converging (and
amoeba would then loop on coincident vertices): a move that would leave the simplex numerically
degenerate — the smallest singular value of its edge matrix (rows v_i - v_0) at most
`xtol` * max(1, largest |coordinate|) — is not made, and the search has converged. So the
simplex held is never degenerate. A trial point with a non-finite coordinate (a far extrapolation
overflowing) is never proposed: its f counts as +inf without a trial.

The moves take an optional thermal fluctuation of the values (zero here) so that `simplex-sa`
(section 6.3.4, NR's amebsa) shares them. The search is a generator driven by the core's
`poleharness.learner.GeneratorSearch` (as `powell` is); `initial_simplex` serves the learners that
start from the simplex's points (predictor, bayesopt).

Flops, besides the trials: per iteration the ranking of the n + 1 values (3 comparisons each)
and the spread test (8); per move the trial point (3n + 3) and its acceptance (1, and 2n to
update the vertex sum); per shrink 2n(n + 1) for the midpoints and n^2 for the vertex sum; per
degeneracy test n^2 for the edges, 2n(n + 1) for the scale, 3 for the test and 8n^3/3 for the
singular values (Golub and Van Loan's count, singular values only); 1 per coordinate for the
finiteness test of every trial point.
"""

from __future__ import annotations

import math
from collections.abc import Generator
from typing import Any

import numpy as np

from poleharness import hookimpl
from poleharness.learner import REGULATOR_PARAMS, GeneratorSearch
from poleharness.params import Param
from poleharness.preset import FOLLOWS_THESIS

#: amoeba's guard of the relative spread against two zero values.
TINY = 1e-10


def initial_simplex(n: int) -> np.ndarray:
    """The thesis's initial simplex in n dimensions (section 6.3.3), shape (n + 1, n): the tips of
    the unit vectors and the origin, scaled by 2 and translated by -1, i.e. rows 2 e_i - 1
    (i = 0 .. n-1) and then the vector of -1s (the origin's image)."""
    return np.vstack([2.0 * np.eye(n), np.zeros((1, n))]) - 1.0


def collapsed(vertices: np.ndarray, xtol: float) -> bool:
    """Whether a simplex (rows its n + 1 vertices) is numerically degenerate: the smallest
    singular value of its edge matrix at most xtol * max(1, largest |coordinate|)."""
    edges = vertices[1:] - vertices[0]
    smallest = np.linalg.svd(edges, compute_uv=False)[-1]
    return not smallest > xtol * max(1.0, float(np.abs(vertices).max()))


def collapse_test_flops(n: int) -> int:
    """Flops of `collapsed` in n dimensions (see the module docstring)."""
    return n * n + 2 * n * (n + 1) + 3 + (8 * n**3 + 2) // 3


class _Collapsed(Exception):
    """A move would have left the simplex numerically degenerate."""


class Simplex(GeneratorSearch):
    """Nelder-Mead downhill simplex from the thesis's initial simplex (section 6.3.3, NR amoeba)."""

    name = "simplex"
    presets = FOLLOWS_THESIS
    description = __doc__
    parameters = REGULATOR_PARAMS + (
        Param("ftol", 1e-6, "converged when the relative spread of the vertex values "
              "2|f_hi - f_lo|/(|f_hi| + |f_lo|) falls below ftol (NR amoeba's test)", low=0.0,
              source="harness: a convergence tolerance (NR amoeba's test; the thesis gives none)"),
        Param("xtol", 1e-10, "converged rather than degenerate: a move is not made when the smallest "
              "singular value of the edge matrix would be <= xtol * max(1, largest |coordinate|)",
              low=0.0, low_open=True,
              source="harness: a numerical tolerance telling a converged simplex from a degenerate one"),
    )

    def __init__(self, plant, rng, flops, registry=None, **overrides: Any) -> None:
        super().__init__(plant, rng, flops, registry, **overrides)
        self._p = initial_simplex(self.n_params)
        self._y = np.full(self.n_params + 1, math.inf)
        self._psum = self._p.sum(axis=0)

    @property
    def vertices(self) -> np.ndarray:
        """The simplex held, one vertex a row (a copy)."""
        return self._p.copy()

    def _temperature(self) -> float:
        """The temperature of the next iteration's thermal fluctuations: none for the plain simplex."""
        return 0.0

    def _fluctuation(self, t: float, size: int) -> np.ndarray:
        """`size` positive, logarithmically distributed fluctuations t * (-log u), u uniform on
        (0, 1] — standard exponential variates scaled by t (NR amebsa); zeros, drawing nothing,
        at t = 0. Charges 3 each (the draw, the scaling, the sum it enters)."""
        if t == 0.0:
            return np.zeros(size)
        self.flops.charge(3 * size)
        return t * self.rng.standard_exponential(size)

    def _algorithm(self) -> Generator[np.ndarray, float, None]:
        n, ftol = self.n_params, self.params["ftol"]
        for i in range(n + 1):
            self._y[i] = yield from self._evaluate(self._p[i])
        try:
            while True:
                t = self._temperature()
                self.flops.charge(3 * (n + 1) + 8)
                shown = self._y + self._fluctuation(t, n + 1)
                order = np.argsort(shown, kind="stable")
                ilo, ihi = order[0], order[-1]
                ylo, yhi, ynhi = float(shown[ilo]), float(shown[ihi]), float(shown[order[-2]])
                if 2.0 * abs(yhi - ylo) < ftol * (abs(yhi) + abs(ylo) + TINY):
                    return
                ytry, yhi = yield from self._try(ihi, -1.0, yhi, t)
                if ytry <= ylo:
                    yield from self._try(ihi, 2.0, yhi, t)
                elif ytry >= ynhi:
                    ysave = yhi
                    ytry, yhi = yield from self._try(ihi, 0.5, yhi, t)
                    if ytry >= ysave:
                        yield from self._shrink(ilo)
        except _Collapsed:
            return

    def _check(self, vertices: np.ndarray) -> None:
        """Raise `_Collapsed` if `vertices` would be a degenerate simplex."""
        self.flops.charge(collapse_test_flops(self.n_params))
        if collapsed(vertices, self.params["xtol"]):
            raise _Collapsed

    def _try(self, ihi: int, fac: float, yhi: float, t: float) -> Generator[np.ndarray, float, tuple[float, float]]:
        """amoeba's amotry (amebsa's amotsa at t > 0): the point (1 - fac) c + fac p_hi on the line
        through the worst vertex p_hi and the centroid c of the others (fac -1 reflects, 2 expands
        a reflection just made, 1/2 contracts) replaces p_hi if its value minus a fluctuation is
        below `yhi`, the worst vertex's (fluctuated) value. Returns (that value, the new yhi)."""
        n = self.n_params
        self.flops.charge(3 * n + 4)
        fac1 = (1.0 - fac) / n
        fac2 = fac1 - fac
        with np.errstate(over="ignore", invalid="ignore"):  # a far expansion may overflow: guarded
            ptry = fac1 * self._psum - fac2 * self._p[ihi]
        if np.all(np.isfinite(ptry)):
            replaced = self._p.copy()
            replaced[ihi] = ptry
            self._check(replaced)
        ytry = yield from self._evaluate(ptry)
        yflu = ytry - self._fluctuation(t, 1)[0]
        if yflu < yhi:
            self.flops.charge(2 * n)
            self._y[ihi] = ytry
            self._psum += ptry - self._p[ihi]
            self._p[ihi] = ptry
            yhi = yflu
        return yflu, yhi

    def _shrink(self, ilo: int) -> Generator[np.ndarray, float, None]:
        """Every vertex halfway towards the best, p_lo, then each moved vertex evaluated."""
        n = self.n_params
        self.flops.charge(2 * n * (n + 1) + n * n)
        shrunk = 0.5 * (self._p + self._p[ilo])
        self._check(shrunk)
        self._p = shrunk
        self._psum = shrunk.sum(axis=0)
        for i in range(n + 1):
            if i != ilo:
                self._y[i] = yield from self._evaluate(shrunk[i])


@hookimpl
def register_learners(register) -> None:
    register(Simplex)
