"""Line searches along a direction p from weights w (section 3.6.2), for any optimizer.

- `lnsrch`: a backtracking search for a *lower* point, in the manner of Numerical Recipes'
  lnsrch (Press et al. 1992): the full step first, then quadratic and then cubic backtracking
  until the sufficient-decrease (Armijo) condition f(w + lam p) <= f(w) + alf lam g.p holds.
- `linmin`: a line *minimisation* in the manner of Numerical Recipes' linmin: bracket a minimum
  (golden expansion with parabolic extrapolation, as mnbrak) and close in on it with Brent's
  method (golden section and parabolic interpolation), using function values only.

Both are written here from the published algorithms, not copied. Neither returns a point with
a higher objective than the start: lnsrch accepts only points meeting the Armijo condition (or
returns the start, flagged as failed), linmin returns the lowest point it evaluated, the start
included. A non-finite objective value counts as +inf, so it is never accepted.

Flops: every evaluation is charged by the objective itself. The searches charge their own
arithmetic before doing it: forming a trial point w + lam p is `axpy(n)`, and the scalar work
per trial or iteration is the documented constant below, counted from the formulas (each +, -,
*, /, comparison, abs, sign and sqrt is 1).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import NamedTuple

import numpy as np

from poleharness.budget import FlopCounter, axpy, dot
from poleharness.nn.objective import Objective

# --- lnsrch --------------------------------------------------------------------------------
#: Scalar flops per lnsrch trial: lam < lam_min (1), finiteness test (1), the Armijo test
#: f <= f0 + alf lam slope (lam slope, times alf, plus f0, compare: 4).
LNSRCH_TRIAL_FLOPS = 6
#: Quadratic backtrack through f0, slope and (lam, f): lam^2, slope lam, f - f0 - slope lam (2),
#: times 2, -slope lam^2 (2), divide: 8.
LNSRCH_QUADRATIC_FLOPS = 8
#: Cubic backtrack through f0, slope, (lam, f) and (lam2, f2): rhs1 and rhs2 (3 each), lam^2 and
#: lam2^2 (2), the two quotients rhs/lam^2 (2), lam - lam2 (1), a (2), b (4: two products, a sum,
#: a division), a == 0 (1), the discriminant b^2 - 3 a slope (4) and its sign (1), b <= 0 (1),
#: sqrt (1), the root (3): 28.
LNSRCH_CUBIC_FLOPS = 28
#: After each backtrack: the cap lam <= 0.5 lam (2) and the floor lam >= 0.1 lam (2).
LNSRCH_LIMIT_FLOPS = 4


class LnsrchResult(NamedTuple):
    """The point lnsrch returns, its objective and gradient, and whether the search failed
    (no point met the sufficient-decrease condition: then w, f, g are the start's)."""

    w: np.ndarray
    f: float
    g: np.ndarray
    failed: bool


def lnsrch(
    objective: Objective, w: np.ndarray, f: float, g: np.ndarray, p: np.ndarray,
    stpmax: float = math.inf, alf: float = 1e-4, tolx: float = 1e-7,
) -> LnsrchResult:
    """Backtrack along p from w (objective f, gradient g there) to a point of sufficient decrease.

    p is first shortened to length `stpmax` if longer. The full step lam = 1 is tried first; while
    f(w + lam p) > f + alf lam g.p the step is backtracked to the minimiser of a quadratic (first
    backtrack, or after a non-finite value) or a cubic (later backtracks) through the values seen,
    kept within [0.1 lam, 0.5 lam]. A direction that is not downhill (g.p >= 0), or a step that
    falls below lam_min = tolx / max_i(|p_i| / max(|w_i|, 1)) (the relative change of every weight
    below tolx), fails: the start is returned with `failed` set. On success the gradient at the
    accepted point is taken (after its value, so only the backward pass is charged).
    """
    flops, n = objective.flops, w.size
    flops.charge(dot(n) + 2)
    length = math.sqrt(float(p @ p))
    scaled = length > stpmax
    if scaled:
        flops.charge(n + 1)
        p = p * (stpmax / length)
    flops.charge(dot(n) + 1)
    slope = float(g @ p)
    if not slope < 0.0:
        return LnsrchResult(w, f, g, True)
    flops.charge(5 * n)
    lam_min = tolx / float(np.max(np.abs(p) / np.maximum(np.abs(w), 1.0)))
    lam, previous = 1.0, None  # previous: (lam2, f2) of the last finite trial
    while True:
        flops.charge(LNSRCH_TRIAL_FLOPS)
        if lam < lam_min:
            return LnsrchResult(w, f, g, True)
        flops.charge(axpy(n))
        trial = w + lam * p
        f_trial = objective.f(trial)
        if not math.isfinite(f_trial):
            f_trial = math.inf
        elif f_trial <= f + alf * lam * slope:
            return LnsrchResult(trial, f_trial, objective.grad(trial), False)
        if f_trial == math.inf:
            next_lam = 0.1 * lam
        elif previous is None:
            flops.charge(LNSRCH_QUADRATIC_FLOPS)
            next_lam = -slope * lam * lam / (2.0 * (f_trial - f - slope * lam))
        else:
            flops.charge(LNSRCH_CUBIC_FLOPS)
            next_lam = cubic_step(f, slope, lam, f_trial, *previous)
        flops.charge(LNSRCH_LIMIT_FLOPS)
        previous = None if f_trial == math.inf else (lam, f_trial)
        lam = max(min(next_lam, 0.5 * lam), 0.1 * lam)


def cubic_step(f0: float, slope: float, lam: float, f1: float, lam2: float, f2: float) -> float:
    """The minimiser of the cubic through f0 and slope at 0, f1 at lam and f2 at lam2 (lam <
    lam2); 0.5 lam (the cap) where the cubic has no minimum ahead. Plain arithmetic and math.sqrt
    only, so that compiled searches (the `predictor` learner's) compile this very function."""
    rhs1, rhs2 = f1 - f0 - slope * lam, f2 - f0 - slope * lam2
    q1, q2 = rhs1 / (lam * lam), rhs2 / (lam2 * lam2)
    a = (q1 - q2) / (lam - lam2)
    b = (lam * q2 - lam2 * q1) / (lam - lam2)
    if a == 0.0:
        return -slope / (2.0 * b) if b > 0.0 else 0.5 * lam
    disc = b * b - 3.0 * a * slope
    if disc < 0.0:
        return 0.5 * lam
    if b <= 0.0:
        return (-b + math.sqrt(disc)) / (3.0 * a)
    return -slope / (b + math.sqrt(disc))


# --- linmin --------------------------------------------------------------------------------
#: The golden ratio: mnbrak's default magnification of successive bracketing intervals.
GOLD = 1.618034
#: mnbrak never extrapolates a parabolic step further than GLIMIT times the current interval.
GLIMIT = 100.0
#: Guards mnbrak's parabolic extrapolation against division by zero.
TINY = 1e-20
#: Brent's golden-section fraction, (3 - sqrt 5) / 2.
CGOLD = 0.3819660
#: Brent's absolute tolerance on the line coordinate, for a minimum at coordinate 0.
ZEPS = 1e-10
#: Scalar flops per evaluation of the line function: the finiteness test (1).
LINE_EVALUATION_FLOPS = 1
#: Scalar flops of mnbrak's start: the downhill test (1) and the first magnified point (3).
MNBRAK_START_FLOPS = 4
#: Scalar flops per mnbrak iteration, the longest path: the bracket test fb > fc (1), r and q
#: (3 each), the extrapolated u (10: |q - r|, max, sign, times 2, two products, a difference, a
#: division, from b), ulim (3), the finiteness of u (1), the three position tests of u against
#: b, c and ulim (4 each), two value comparisons (2) and two golden steps (3 each): 41.
MNBRAK_ITERATION_FLOPS = 41
#: Scalar flops per Brent iteration, the longest path: the midpoint (2), tol1 and tol2 (4), the
#: stopping test (6), |e| > tol1 (2), the parabola (r, q, p: 9; 2(q - r), the sign of q, -p, |q|:
#: 5), its acceptance tests (12), the parabolic step and its distance to a and b (6), the step
#: towards the midpoint (2), the golden step (3), the step to u (4) and the bookkeeping
#: comparisons after the evaluation (7): 62.
BRENT_ITERATION_FLOPS = 62


class LinminResult(NamedTuple):
    """The lowest point linmin evaluated along the line (the start included) and its objective."""

    w: np.ndarray
    f: float


class _Line:
    """phi(x) = f(w + x p), charged (axpy(n) and `LINE_EVALUATION_FLOPS`), remembering the lowest
    point evaluated."""

    def __init__(self, objective: Objective, w: np.ndarray, p: np.ndarray, f: float) -> None:
        self.objective, self.w, self.p = objective, w, p
        self.best_w, self.best_f = w, f

    def __call__(self, x: float) -> float:
        self.objective.flops.charge(axpy(self.w.size) + LINE_EVALUATION_FLOPS)
        point = self.w + x * self.p
        value = self.objective.f(point)
        if not math.isfinite(value):
            return math.inf
        if value < self.best_f:
            self.best_w, self.best_f = point, value
        return value


def linmin(
    objective: Objective, w: np.ndarray, p: np.ndarray, f: float | None = None,
    tol: float = 2e-4, max_iterations: int = 100,
) -> LinminResult:
    """Minimise f(w + x p) over x with function values only: bracket a minimum starting from x = 0
    and x = 1 (`bracket`), then Brent's method to a fractional tolerance `tol` in x (`brent`;
    Numerical Recipes' linmin uses 2e-4). f is the objective at w, evaluated if not given. Each
    stage stops after `max_iterations` iterations with the best point so far.
    """
    if f is None:
        f = objective.f(w)
    line = _Line(objective, w, p, f)
    found = bracket(line, 0.0, 1.0, f, objective.flops, max_iterations)
    if found is not None:
        brent(line, found, tol, objective.flops, max_iterations)
    return LinminResult(line.best_w, line.best_f)


Bracket = tuple[float, float, float, float, float, float]


def bracket(
    phi: Callable[[float], float], a: float, b: float, fa: float, flops: FlopCounter,
    max_iterations: int = 100,
) -> Bracket | None:
    """Points (a, b, c) with phi(b) <= phi(a), phi(b) < phi(c) and b between a and c, and their
    values, in the manner of NR's mnbrak: go downhill from a to b (swapping them if phi rises),
    magnify the step by GOLD, and try the parabolic extrapolation through the three latest
    points, limited to GLIMIT times the interval. None if no bracket is found in
    `max_iterations` iterations (phi still falling). Charges its scalar work to `flops`."""
    fb = phi(b)
    flops.charge(MNBRAK_START_FLOPS)
    if fb > fa:
        a, b, fa, fb = b, a, fb, fa
    c = b + GOLD * (b - a)
    fc = phi(c)
    for _ in range(max_iterations):
        flops.charge(MNBRAK_ITERATION_FLOPS)
        if not fb > fc:
            return a, b, c, fa, fb, fc
        r, q = (b - a) * (fb - fc), (b - c) * (fb - fa)
        denominator = 2.0 * math.copysign(max(abs(q - r), TINY), q - r)
        u = b - ((b - c) * q - (b - a) * r) / denominator
        u_limit = b + GLIMIT * (c - b)
        if not math.isfinite(u):
            u = c + GOLD * (c - b)
            fu = phi(u)
        elif (b - u) * (u - c) > 0.0:  # between b and c
            fu = phi(u)
            if fu < fc:
                return b, u, c, fb, fu, fc
            if fu > fb:
                return a, b, u, fa, fb, fu
            u = c + GOLD * (c - b)
            fu = phi(u)
        elif (c - u) * (u - u_limit) > 0.0:  # between c and its limit
            fu = phi(u)
            if fu < fc:
                b, c, fb, fc = c, u, fc, fu
                u = c + GOLD * (c - b)
                fu = phi(u)
        elif (u - u_limit) * (u_limit - c) >= 0.0:  # beyond the limit
            u = u_limit
            fu = phi(u)
        else:  # the parabola points the wrong way
            u = c + GOLD * (c - b)
            fu = phi(u)
        a, b, c, fa, fb, fc = b, c, u, fb, fc, fu
    return None


def brent(
    phi: Callable[[float], float], found: Bracket, tol: float, flops: FlopCounter,
    max_iterations: int = 100,
) -> tuple[float, float]:
    """Brent's method: the minimum of phi in the bracket, to a fractional tolerance tol in x.

    Keeps the best point x and the two before it (w, v); fits a parabola through them and takes
    its minimum when it falls inside the interval and the step is less than half the step before
    last, a golden section of the larger part of the interval otherwise; never steps closer than
    tol1 = tol |x| + ZEPS to x. Returns (x, phi(x)); charges its scalar work to `flops`.
    """
    ax, bx, cx, _, fb, _ = found
    a, b = min(ax, cx), max(ax, cx)
    x = w = v = bx
    fx = fw = fv = fb
    d = e = 0.0
    for _ in range(max_iterations):
        flops.charge(BRENT_ITERATION_FLOPS)
        xm = 0.5 * (a + b)
        tol1 = tol * abs(x) + ZEPS
        tol2 = 2.0 * tol1
        if abs(x - xm) <= tol2 - 0.5 * (b - a):
            break
        golden = True
        if abs(e) > tol1:
            r = (x - w) * (fx - fv)
            q = (x - v) * (fx - fw)
            p = (x - v) * q - (x - w) * r
            q = 2.0 * (q - r)
            if q > 0.0:
                p = -p
            q = abs(q)
            e_before, e = e, d
            if math.isfinite(p) and abs(p) < abs(0.5 * q * e_before) and q * (a - x) < p < q * (b - x):
                golden = False
                d = p / q
                u = x + d
                if u - a < tol2 or b - u < tol2:
                    d = math.copysign(tol1, xm - x)
        if golden:
            e = a - x if x >= xm else b - x
            d = CGOLD * e
        u = x + d if abs(d) >= tol1 else x + math.copysign(tol1, d)
        fu = phi(u)
        if fu <= fx:
            if u >= x:
                a = x
            else:
                b = x
            v, w, x, fv, fw, fx = w, x, u, fw, fx, fu
        else:
            if u < x:
                a = u
            else:
                b = u
            if fu <= fw or w == x:
                v, w, fv, fw = w, u, fw, fu
            elif fu <= fv or v == x or v == w:
                v, fv = u, fu
    return x, fx
