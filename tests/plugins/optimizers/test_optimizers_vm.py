"""The line searches (poleharness.linesearch: lnsrch, linmin) and the variable metric optimizers
bfgslnsrch, bfgslinmin, dfplnsrch, dfplinmin (section 3.7.3)."""

from __future__ import annotations

import itertools
import math
from importlib.metadata import entry_points

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from poleharness import linesearch
from poleharness.budget import FlopCounter, axpy, dot, matvec
from poleharness.errors import HarnessError
from poleharness.linesearch import bracket, brent, linmin, lnsrch
from poleharness.nn.objective import Objective
from poleharness.plugins.optimizers.bfgslinmin import BfgsLinmin
from poleharness.plugins.optimizers.bfgslnsrch import BfgsLnsrch
from poleharness.plugins.optimizers.dfplinmin import DfpLinmin
from poleharness.plugins.optimizers.dfplnsrch import DfpLnsrch
from poleharness.plugins.optimizers.gdmom import Momentum
from poleharness.plugins.optimizers.variable_metric import bfgs_update, bfgs_update_flops, dfp_update, dfp_update_flops
from poleharness.registry.manager import Registry

from helpers.optimizer_problems import PROBLEMS, Quadratic, problem

OPTIMIZERS = {"bfgslnsrch": BfgsLnsrch, "bfgslinmin": BfgsLinmin, "dfplnsrch": DfpLnsrch, "dfplinmin": DfpLinmin}
LNSRCH_OPTIMIZERS = ("bfgslnsrch", "dfplnsrch")

def lnsrch_setup_flops(n: int, scaled: bool) -> int:
    """Flops before lnsrch's first trial: |p| (dot, sqrt) and its test against stpmax (1); if
    scaled, stpmax / |p| (1) and the product with p (n); the slope g.p (dot) and its sign (1);
    lam_min = tolx / max_i(|p_i| / max(|w_i|, 1)) (abs twice, max, divide: 4n; the max over
    i: n - 1; the division: 1)."""
    return dot(n) + 2 + (n + 1 if scaled else 0) + dot(n) + 1 + 5 * n


def lnsrch_flops(obj: Objective, trials: int, failed: bool, scaled: bool = False) -> int:
    """What a descending lnsrch with `trials` finite evaluations charges, by the documented counts."""
    n = obj.n_weights
    backtracks = trials if failed else trials - 1
    interpolation = 0
    if backtracks:
        interpolation = linesearch.LNSRCH_QUADRATIC_FLOPS + (backtracks - 1) * linesearch.LNSRCH_CUBIC_FLOPS
    return (
        lnsrch_setup_flops(n, scaled)
        + (trials + failed) * linesearch.LNSRCH_TRIAL_FLOPS + trials * (axpy(n) + obj.f_flops())
        + interpolation + backtracks * linesearch.LNSRCH_LIMIT_FLOPS
        + (0 if failed else obj.grad_flops())
    )


def step_and_update_flops(name: str, n: int) -> int:
    """An iteration's own arithmetic around its line search: p = -B g (matvec(n, n) + n), s and d
    (2n), B d, the four dots and the skip test (matvec(n, n) + 4 dot(n) + 4), the update."""
    update = bfgs_update_flops(n) if name.startswith("bfgs") else dfp_update_flops(n)
    return matvec(n, n) + n + 2 * n + matvec(n, n) + 4 * dot(n) + 4 + update


# --- registration and parameters ----------------------------------------------------------------

def test_registered_through_the_entry_points():
    points = [p for p in entry_points(group="poleharness") if p.name in OPTIMIZERS]
    registry = Registry.load(strict=True, points=points)
    assert {name: registry.get("optimizers", name) for name in OPTIMIZERS} == OPTIMIZERS
    for name, cls in OPTIMIZERS.items():
        assert cls.name == name and cls.description.startswith(("BFGS with", "DFP with"))


def test_parameters_are_validated():
    assert dict(BfgsLnsrch().params) == {
        "first_step": "newton", "eps": float(np.finfo(np.float64).eps), "stpmx": 100.0, "alf": 1e-4, "tolx": 1e-7}
    assert dict(DfpLinmin().params) == {
        "first_step": "newton", "eps": float(np.finfo(np.float64).eps), "tol": 2e-4, "max_iterations": 100}
    with pytest.raises(HarnessError, match="first_step"):
        BfgsLnsrch(first_step="sideways")
    with pytest.raises(HarnessError, match="tol"):
        BfgsLnsrch(tol=1e-3)  # linmin's parameter, not lnsrch's
    with pytest.raises(HarnessError, match="alf"):
        DfpLnsrch(alf=1.0)


# --- the line searches --------------------------------------------------------------------------

directions = st.tuples(
    st.integers(0, 20),  # seed of w and of the random direction
    st.sampled_from(["random", "descent", "ascent"]),
    st.floats(-6.0, 3.0),  # log10 of the scale of the direction
)


def a_direction(kind: str, scale: float, seed: int, g: np.ndarray) -> np.ndarray:
    if kind == "random":
        return 10.0**scale * np.random.default_rng(seed + 100).normal(size=g.size)
    return (-1.0 if kind == "descent" else 1.0) * 10.0**scale * g


@settings(max_examples=200)
@given(direction=directions)
def test_lnsrch_never_returns_a_higher_point(direction):
    seed, kind, scale = direction
    obj, w = problem("sin", seed=seed)
    f, g = obj.f_and_grad(w)
    p = a_direction(kind, scale, seed, g)
    before = obj.flops.spent, obj.evaluations["f"]
    found = lnsrch(obj, w, f, g, p)
    spent, trials = obj.flops.spent - before[0], obj.evaluations["f"] - before[1]
    assert found.f <= f
    if float(g @ p) >= 0:  # not downhill: fails at once, returning the start
        assert found.failed and trials == 0 and spent == 2 * dot(w.size) + 3
    elif found.failed:  # no point of sufficient decrease before the step became negligible
        assert spent == lnsrch_flops(obj, trials, failed=True)
    else:
        assert found.f < f and spent == lnsrch_flops(obj, trials, failed=False)
    if found.failed:
        assert found.w is w and found.f == f and found.g is g
    assert found.f == obj.f(found.w)
    np.testing.assert_array_equal(found.g, obj.grad(found.w))


@settings(max_examples=200)
@given(direction=directions)
def test_linmin_never_returns_a_higher_point(direction):
    seed, kind, scale = direction
    obj, w = problem("sin", seed=seed)
    f, g = obj.f_and_grad(w)
    p = a_direction(kind, scale, seed, g)
    before = obj.flops.spent, obj.evaluations["f"]
    found = linmin(obj, w, p, f)
    # each evaluation w + x p costs axpy(n), its finiteness test and f; the rest is whole
    # mnbrak and Brent iterations (at least one of each when a bracket was found)
    n, evaluations = obj.n_weights, obj.evaluations["f"] - before[1]
    rest = obj.flops.spent - before[0] - evaluations * (axpy(n) + 1 + obj.f_flops())
    rest -= linesearch.MNBRAK_START_FLOPS
    assert any(
        rest == m * linesearch.MNBRAK_ITERATION_FLOPS + b * linesearch.BRENT_ITERATION_FLOPS
        for m, b in itertools.product(range(1, evaluations + 1), range(evaluations + 2))
    )
    assert found.f <= f and found.f == obj.f(found.w)


def test_lnsrch_takes_the_full_step_when_it_decreases_enough():
    obj, w = problem("sin")
    f, g = obj.f_and_grad(w)
    before = obj.flops.spent
    found = lnsrch(obj, w, f, g, -1e-3 * g)
    assert not found.failed
    np.testing.assert_array_equal(found.w, w - 1e-3 * g)
    assert obj.flops.spent - before == lnsrch_flops(obj, 1, failed=False)


def test_lnsrch_backtracks_and_limits_the_step_to_stpmax():
    obj, w = problem("sin")
    f, g = obj.f_and_grad(w)
    p = -100.0 * g
    before = obj.flops.spent, obj.evaluations["f"]
    found = lnsrch(obj, w, f, g, p, stpmax=100.0)
    trials = obj.evaluations["f"] - before[1]
    assert not found.failed and trials >= 3  # the full step, a quadratic and a cubic backtrack at least
    assert np.linalg.norm(found.w - w) <= 100.0 * 0.5**(trials - 1)
    assert found.f <= f + 1e-4 * float(g @ (found.w - w))  # the Armijo condition
    assert obj.flops.spent - before[0] == lnsrch_flops(obj, trials, failed=False, scaled=True)


def test_lnsrch_fails_when_the_step_would_not_change_the_weights():
    obj, w = problem("sin")
    f, g = obj.f_and_grad(w)
    found = lnsrch(obj, w, f, g, -1e-12 * g)
    assert found.failed and found.w is w and obj.evaluations["f"] == 0


def test_linmin_finds_the_minimum_along_the_line():
    obj, w = problem("sin")
    f, g = obj.f_and_grad(w)
    found = linmin(obj, w, -g, f)
    # the directional derivative at the line minimum is small next to the one at the start
    assert abs(obj.grad(found.w) @ g) < 1e-2 * abs(g @ g)
    x = np.linspace(0.0, 2.0 * np.linalg.norm(found.w - w) / np.linalg.norm(g), 201)
    assert found.f <= min(obj.f(w - xi * g) for xi in x) + 1e-9


@pytest.mark.parametrize("start", [(0.0, 1.0), (10.0, 9.0), (-50.0, -49.5)])
def test_bracket_and_brent_on_a_parabola(start):
    flops = FlopCounter()

    def phi(x):
        return (x - 3.0) ** 2 + 1.0

    a, b = start
    found = bracket(phi, a, b, phi(a), flops)
    ax, bx, cx, fa, fb, fc = found
    assert min(ax, cx) < bx < max(ax, cx) and fb <= fa and fb < fc
    x, fx = brent(phi, found, 1e-6, flops)
    assert abs(x - 3.0) < 1e-5 and fx == phi(x)


# --- the update rules ---------------------------------------------------------------------------

@st.composite
def update_cases(draw):
    n = draw(st.integers(2, 6))
    rng = np.random.default_rng(draw(st.integers(0, 10_000)))
    m = rng.normal(size=(n, n))
    B = m @ m.T + 0.1 * np.eye(n)
    s, d = rng.normal(size=n), rng.normal(size=n)
    if s @ d < 0.1 * np.linalg.norm(s) * np.linalg.norm(d):  # give d a positive component along s
        d = d - (s @ d) / (s @ s) * s + np.linalg.norm(d) / np.linalg.norm(s) * s
    return B, s, d


@given(case=update_cases())
def test_updates_meet_the_secant_condition_and_equal_the_textbook_forms(case):
    B, s, d = case
    Bd = B @ d
    sd, dBd = float(s @ d), float(d @ Bd)
    dfp, bfgs = B.copy(), B.copy()
    dfp_update(dfp, s, Bd, sd, dBd)
    bfgs_update(bfgs, s, Bd, sd, dBd)
    scale = np.linalg.norm(B) + np.linalg.norm(np.outer(s, s)) / sd + np.linalg.norm(Bd) ** 2 / dBd
    for new in (dfp, bfgs):
        np.testing.assert_allclose(new @ d, s, atol=1e-9 * scale * np.linalg.norm(d))  # B(i+1) d = s
        np.testing.assert_allclose(new, new.T, atol=1e-12 * scale)
        assert np.linalg.eigvalsh(0.5 * (new + new.T)).min() > 0
    # eq 3.50, and BFGS as DFP plus (d^T B d) u u^T (eq 3.53, added to B's own DFP update)
    np.testing.assert_allclose(dfp, B + np.outer(s, s) / sd - np.outer(Bd, Bd) / dBd, atol=1e-10 * scale)
    u = s / sd - Bd / dBd
    np.testing.assert_allclose(bfgs, dfp + dBd * np.outer(u, u), atol=1e-10 * scale)


def test_update_is_skipped_without_positive_curvature():
    n = 4
    B, s = np.eye(n), np.ones(n)
    for d in (-s, np.array([1.0, -1.0, 1.0, -1.0])):  # s.d < 0, s.d = 0
        flops = FlopCounter()
        assert not BfgsLnsrch()._update(B, s, d, flops)
        np.testing.assert_array_equal(B, np.eye(n))
        assert flops.spent == matvec(n, n) + 4 * dot(n) + 4
    flops = FlopCounter()
    assert DfpLnsrch()._update(B, s, 2 * s, flops)
    assert flops.spent == matvec(n, n) + 4 * dot(n) + 4 + dfp_update_flops(n)
    assert bfgs_update_flops(n) == 4 * n * n + 3 * n + 1


# --- the optimizers -----------------------------------------------------------------------------

@pytest.mark.parametrize("name", OPTIMIZERS)
@pytest.mark.parametrize("task", PROBLEMS)
@settings(max_examples=15)
@given(budget=st.integers(1_000, 200_000))
def test_stays_within_the_flop_budget(name, task, budget):
    obj, w0 = problem(task, budget)
    result = OPTIMIZERS[name]().minimize(obj, w0)
    assert obj.flops.spent <= budget
    assert result.stop_reason in ("flops", "converged")


@pytest.mark.parametrize("name", OPTIMIZERS)
@pytest.mark.parametrize("task", PROBLEMS)
@settings(max_examples=5)
@given(seed=st.integers(0, 1000))
def test_yielded_objective_never_increases(name, task, seed):
    obj, w0 = problem(task, 1e5, seed)
    curve = [c["objective"] for c in OPTIMIZERS[name]().minimize(obj, w0).curve]
    assert len(curve) > 1 and all(b <= a for a, b in itertools.pairwise(curve))


@pytest.mark.parametrize("name", OPTIMIZERS)
def test_reduces_the_objective(name):
    obj, w0 = problem("xor", 2e5)
    result = OPTIMIZERS[name]().minimize(obj, w0)
    assert result.f < 0.25 * result.curve[0]["objective"]
    obj, w0 = problem("sin", 2e5)
    result = OPTIMIZERS[name]().minimize(obj, w0)
    assert result.f < 0.1 * result.curve[0]["objective"]


@pytest.mark.parametrize("name", OPTIMIZERS)
def test_converges_on_a_quadratic(name):
    """With B from the identity, variable metric methods minimise a quadratic in about n steps."""
    n = 6
    rng = np.random.default_rng(1)
    m = rng.normal(size=(n, n))
    H = m @ m.T + np.eye(n)
    quadratic = Quadratic(H, rng.normal(size=n))
    w_star = -np.linalg.solve(H, quadratic.c)
    optimizer = OPTIMIZERS[name](tol=1e-8) if "linmin" in name else OPTIMIZERS[name]()
    w, _ = list(itertools.islice(optimizer.iterate(quadratic, np.zeros(n)), 3 * n + 1))[-1]
    np.testing.assert_allclose(w, w_star, atol=1e-6)


@pytest.mark.parametrize("name", OPTIMIZERS)
def test_the_inverse_hessian_stays_symmetric_positive_definite(name):
    obj, w0 = problem("sin")
    optimizer = OPTIMIZERS[name]()
    updated = 0
    for _, _ in itertools.islice(optimizer.iterate(obj, w0), 1, 150):
        B = optimizer.inverse_hessian
        np.testing.assert_allclose(B, B.T, rtol=0, atol=1e-10 * np.abs(B).max())
        assert np.linalg.eigvalsh(0.5 * (B + B.T)).min() > 0
        updated += not np.array_equal(B, np.eye(obj.n_weights))
    assert updated > 100


@pytest.mark.parametrize("name", LNSRCH_OPTIMIZERS)
def test_flop_accounting_of_an_iteration_is_exact(name):
    """One iteration: the start's f_and_grad, stpmax (dot(n) + 3), lnsrch, and the step and
    update's own arithmetic."""
    obj, w0 = problem("sin")
    result = OPTIMIZERS[name]().minimize(obj, w0, max_iterations=1)
    n, trials = obj.n_weights, obj.evaluations["f"]
    start = obj.f_flops() + obj.grad_flops()
    expected = start + dot(n) + 3 + lnsrch_flops(obj, trials, failed=False) + step_and_update_flops(name, n)
    assert result.iterations == 1 and obj.flops.spent == expected
    assert [c["flops"] for c in result.curve] == [start, expected]


@pytest.mark.parametrize("name", ("bfgslinmin", "dfplinmin"))
def test_linmin_variants_charge_the_line_minimisation_and_one_more_gradient(name):
    obj, w0 = problem("sin")
    result = OPTIMIZERS[name]().minimize(obj, w0, max_iterations=1)
    assert obj.evaluations["grad"] == 1 and obj.evaluations["f_and_grad"] == 1
    replica, _ = problem("sin")  # the same line minimisation and gradient, measured alone
    f0, g0 = replica.f_and_grad(w0)
    found = linmin(replica, w0, -g0, f0)
    replica.grad(found.w)
    expected = replica.flops.spent + step_and_update_flops(name, obj.n_weights)
    assert result.iterations == 1 and obj.flops.spent == expected


@pytest.mark.parametrize("name", OPTIMIZERS)
def test_a_tiny_budget_pays_for_the_first_evaluation_only(name):
    obj, _ = problem("sin")
    exact = obj.f_flops() + obj.grad_flops()
    obj, w0 = problem("sin", exact)
    result = OPTIMIZERS[name]().minimize(obj, w0)
    assert (result.iterations, result.stop_reason, obj.flops.spent) == (0, "flops", exact)


@pytest.mark.parametrize("name", OPTIMIZERS)
def test_first_step_eq317_is_the_default_step(name):
    obj, w0 = problem("sin")
    steps = OPTIMIZERS[name](first_step="eq3.17").iterate(obj, w0.copy())
    next(steps)
    w1, _ = next(steps)
    if "lnsrch" in name:  # the shortened step meets the sufficient-decrease test at once
        np.testing.assert_allclose(np.linalg.norm(w1 - w0), 0.01, rtol=1e-12)
    g0 = obj.grad(w0)
    np.testing.assert_allclose((w1 - w0) / np.linalg.norm(w1 - w0), -g0 / np.linalg.norm(g0), atol=1e-12)


def test_stops_converged_when_steepest_descent_finds_nothing_lower():
    obj, w0 = problem("xor", 2e5)
    result = BfgsLnsrch().minimize(obj, w0)
    assert result.stop_reason == "converged" and result.f < 1e-12


# --- the thesis's findings on sin at 1e6 flops (section 3.9.4, figure 3.21) ----------------------

def final_error(optimizer, seed: int = 0) -> float:
    obj, w0 = problem("sin", 1e6, seed)
    return optimizer.minimize(obj, w0).curve[-1]["training_error"]


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_bfgs_with_lnsrch_beats_bfgs_with_linmin(seed):
    assert final_error(BfgsLnsrch(), seed) < final_error(BfgsLinmin(), seed)


def test_variable_metric_methods_beat_momentum_by_orders_of_magnitude():
    momentum = final_error(Momentum())
    for cls in OPTIMIZERS.values():
        assert final_error(cls()) < 1e-2 * momentum
    assert not math.isnan(momentum)


class Walled:
    """f(w) = |w|^2 / 2 inside the unit ball and NaN outside it, like a network that overflows."""

    def __init__(self) -> None:
        self.flops = FlopCounter()

    def f(self, w):
        return 0.5 * float(w @ w) if w @ w <= 1.0 else math.nan

    def grad(self, w):
        return w.copy()


def test_line_searches_back_away_from_non_finite_values():
    objective, w = Walled(), np.array([0.5, 0.0])
    f, g = objective.f(w), objective.grad(w)
    found = lnsrch(objective, w, f, g, -100.0 * g)
    assert not found.failed and found.f < f and math.isfinite(found.f)
    found = linmin(objective, w, -100.0 * g, f)
    assert found.f < 1e-6
