"""Learner `powell`: Powell's conjugate-direction method in the regulator's parameter space
(section 6.3.2), in the manner of Numerical Recipes' powell (Press et al. 1992, section 10.5),
written here from the published algorithm.

The objective is f(p) = 1/duration with the duration in steps (eq 6.2), minimised. The start is
drawn from N(0, sigma0^2) per parameter, sigma0 = 1 (section 6.4); the first directions are the
unit vectors. Each iteration minimises f along every direction in turn from the point reached,
then tries the extrapolated point 2p - p_start; unless NR's test rejects it, the line
minimisation along the iteration's net displacement p - p_start follows, and that displacement
(as far as the minimisation went) replaces the direction of the largest decrease. A line
minimisation that does not move leaves the directions as they are (NR's would insert a zero
direction and lose a dimension for good).

Line minimisation without gradients (section 3.6.2): `poleharness.linesearch.linmin`, golden-section
bracketing from steps 0 and 1 with parabolic extrapolation (NR's mnbrak) and then Brent's method
to a fractional tolerance `line_tol` (2e-4, NR linmin's), each stage at most `line_iterations`
iterations; it returns the lowest point evaluated, the start included, so f never rises.
linmin calls its objective in a loop; to drive it by ask/tell it is replayed from its start with
the values told so far until it asks for one more, which becomes the next trial. linmin is a
deterministic function of those values, so each replay repeats the one before exactly (the
replays cost O(k^2) scalar work for k evaluations on a line, nothing in trials), and only each
replay's new flops are charged.

Convergence (what the thesis calls "converged to a local optimum", section 6.4; it ends the run
as a failure) is NR's test on an iteration's relative decrease:
2 (f_start - f_end) <= ftol (|f_start| + |f_end|) + 1e-25. A flat objective converges after one
iteration. A trial point with a non-finite coordinate (a far bracket step overflowing) is never
proposed: its f counts as +inf, without a trial (so the search stays finite even when pulled to the
edge of the floating-point range; `sigma0` is at most 1e300 for the same reason).

Flops, besides the trials and linmin's own count (`poleharness.linesearch`): the start's draw
(2 per parameter), 1 per coordinate for the finiteness test of every trial point, 2 per line
minimisation for the largest-decrease bookkeeping, 8 for the convergence test, 3n + 1 for the
extrapolated point and its test, 13 for NR's test of the new direction, 2n for the new direction.
"""

from __future__ import annotations

from collections.abc import Callable, Generator

import numpy as np

from poleharness import hookimpl
from poleharness.budget import FlopCounter
from poleharness.learner import REGULATOR_PARAMS, GeneratorSearch
from poleharness.linesearch import LinminResult, linmin
from poleharness.params import Param
from poleharness.preset import FOLLOWS_THESIS

#: NR powell's guard of the convergence test against a zero objective.
TINY = 1e-25


class _Unknown(Exception):
    """A replayed line search asked for a value not told yet; `point` is where."""

    def __init__(self, point: np.ndarray) -> None:
        super().__init__()
        self.point = point


class _Told:
    """The objective a replayed line search sees: the values told so far, in order, then `_Unknown`;
    its flops are counted apart, so that only a replay's new work is charged."""

    def __init__(self, values: list[float]) -> None:
        self._values = iter(values)
        self.flops = FlopCounter()

    def f(self, point: np.ndarray) -> float:
        value = next(self._values, None)
        if value is None:
            raise _Unknown(point)
        return value


class Powell(GeneratorSearch):
    """Powell's conjugate directions with golden bracketing and Brent line minimisation, from N(0, 1)
    (sections 6.3.2 and 6.4, NR powell)."""

    name = "powell"
    presets = FOLLOWS_THESIS
    description = __doc__
    parameters = REGULATOR_PARAMS + (
        Param("sigma0", 1.0, "standard deviation of the N(0, sigma0^2) start (section 6.4); at most 1e300, so the "
              "start is finite", low=0.0, low_open=True, high=1e300,
              source="thesis: section 6.4 (a unit-variance zero-mean Gaussian start)"),
        Param("ftol", 1e-6, "converged when an iteration's relative decrease "
              "2(f_start - f_end)/(|f_start| + |f_end|) is at most ftol (NR powell's test)", low=0.0,
              source="harness: a convergence tolerance (NR powell's test; the thesis gives none)"),
        Param("line_tol", 2e-4, "Brent's fractional tolerance on the line coordinate (NR linmin's)",
              low=0.0, low_open=True, source="authors: Press et al. 1992 (NR linmin's TOL)"),
        Param("line_iterations", 100, "bracketing iterations, and Brent iterations, per line minimisation at most",
              kind=int, low=1, source="authors: Press et al. 1992 (NR brent's ITMAX)"),
    )

    def _algorithm(self) -> Generator[np.ndarray, float, None]:
        n, ftol = self.n_params, self.params["ftol"]
        self.flops.charge(2 * n)
        p = self.params["sigma0"] * self.rng.standard_normal(n)
        fret = yield from self._evaluate(p)
        directions = np.eye(n)
        while True:
            fp, start = fret, p
            ibig, biggest = 0, 0.0
            for i in range(n):
                before = fret
                p, fret = yield from self._line_minimum(p, directions[i], fret)
                self.flops.charge(2)
                if before - fret > biggest:
                    ibig, biggest = i, before - fret
            self.flops.charge(8)
            if 2.0 * (fp - fret) <= ftol * (abs(fp) + abs(fret)) + TINY:
                return
            self.flops.charge(3 * n + 1)
            displacement = p - start
            fptt = yield from self._evaluate(p + displacement)
            if not fptt < fp:
                continue
            self.flops.charge(13)
            if 2.0 * (fp - 2.0 * fret + fptt) * (fp - fret - biggest) ** 2 - biggest * (fp - fptt) ** 2 < 0.0:
                q, fret = yield from self._line_minimum(p, displacement, fret)
                self.flops.charge(2 * n)
                if np.any(q != p):
                    directions[ibig] = directions[-1]
                    directions[-1] = q - p
                p = q

    def _line_minimum(self, p: np.ndarray, direction: np.ndarray,
                      f: float) -> Generator[np.ndarray, float, tuple[np.ndarray, float]]:
        """The lowest point of f along p + x direction found by linmin, and its f (f at p given)."""
        result = yield from self._replayed(
            lambda objective: linmin(objective, p, direction, f, self.params["line_tol"],
                                     self.params["line_iterations"]))
        return result.w, result.f

    def _replayed(self, search: Callable[[_Told], LinminResult]) -> Generator[np.ndarray, float, LinminResult]:
        """Run `search(objective)`, a deterministic function of the objective's values, as a generator:
        replay it with the values told so far until it asks for a new one, evaluate that, repeat."""
        told: list[float] = []
        charged = 0
        while True:
            objective = _Told(told)
            try:
                with np.errstate(over="ignore", invalid="ignore"):  # far steps may overflow: guarded
                    result = search(objective)
            except _Unknown as unknown:
                self.flops.charge(objective.flops.spent - charged)
                charged = objective.flops.spent
                told.append((yield from self._evaluate(unknown.point)))
            else:
                self.flops.charge(objective.flops.spent - charged)
                return result


@hookimpl
def register_learners(register) -> None:
    register(Powell)
