"""The local optimization methods of section 3.8: delta-bar-delta, RProp and quickprop."""

from __future__ import annotations

from importlib.metadata import entry_points

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from poleharness.budget import FlopCounter, dot
from poleharness.errors import HarnessError
from poleharness.nn.objective import Objective
from poleharness.optimizer import Optimizer
from poleharness.plugins.optimizers import deltabardelta, qp, rprop
from poleharness.plugins.optimizers.deltabardelta import DeltaBarDelta
from poleharness.plugins.optimizers.qp import Quickprop
from poleharness.plugins.optimizers.rprop import RProp
from poleharness.registry.manager import Registry

from helpers.optimizer_problems import PROBLEMS
from helpers.optimizer_problems import problem as problem_

OPTIMIZERS = {
    "deltabardelta": DeltaBarDelta,
    "rprop": RProp,
    "qp": Quickprop,
    "qp-printed": lambda: Quickprop(gradient_term="printed"),
}
#: Flops each optimizer charges at the start beyond f_and_grad and eq 3.17's step (dot(n) + 2).
SETUP_FLOPS = {"deltabardelta": 1, "rprop": 2, "qp": 1, "qp-printed": 1}
#: Flops each optimizer charges per iteration beyond f_and_grad, as their docstrings document.
ITERATION_FLOPS = {
    "deltabardelta": lambda n: 9 * n + 2, "rprop": lambda n: 8 * n,
    "qp": lambda n: 17 * n, "qp-printed": lambda n: 17 * n,
}




def make(name: str) -> Optimizer:
    return OPTIMIZERS[name]()


def test_registered_through_the_entry_points():
    points = [p for p in entry_points(group="poleharness") if p.name in ("deltabardelta", "rprop", "qp")]
    registry = Registry.load(strict=True, points=points)
    found = [registry.get("optimizers", n) for n in ("deltabardelta", "rprop", "qp")]
    assert found == [DeltaBarDelta, RProp, Quickprop]
    assert "Correction of eq 3.61" in qp.__doc__ and "iRprop-" in rprop.__doc__


@pytest.mark.parametrize("name", OPTIMIZERS)
@pytest.mark.parametrize("problem", PROBLEMS)
@settings(max_examples=10)
@given(budget=st.integers(1_000, 200_000))
def test_stays_within_the_flop_budget(name, problem, budget):
    obj, w0 = problem_(problem, budget)
    result = make(name).minimize(obj, w0)
    assert obj.flops.spent <= budget
    assert result.stop_reason in ("flops", "converged")
    assert [c["flops"] for c in result.curve] == sorted(c["flops"] for c in result.curve)


@pytest.mark.parametrize("name", OPTIMIZERS)
def test_reduces_the_objective(name):
    obj, w0 = problem_("xor", 1e5)
    result = make(name).minimize(obj, w0)
    assert result.f < 1e-3 * result.curve[0]["objective"]


@pytest.mark.parametrize("name", OPTIMIZERS)
def test_on_sin_beats_momentum_at_a_million_flops(name):
    """Section 3.9: on the sine task the local methods train well past gdmom (0.026 here)."""
    obj, w0 = problem_("sin", 1e6)
    result = make(name).minimize(obj, w0)
    assert result.curve[-1]["training_error"] < 0.01 < 0.03 * result.curve[0]["training_error"]


def expected_spent(name: str, obj: Objective, iterations: int) -> int:
    n = obj.n_weights
    evaluation = obj.f_flops() + obj.grad_flops()
    start = evaluation + dot(n) + 2 + SETUP_FLOPS[name]
    return start + iterations * (ITERATION_FLOPS[name](n) + evaluation)


@pytest.mark.parametrize("name", OPTIMIZERS)
@pytest.mark.parametrize("problem", PROBLEMS)
def test_flop_accounting_is_exact(name, problem):
    obj, w0 = problem_(problem)
    result = make(name).minimize(obj, w0, max_iterations=7)
    assert result.stop_reason == "iterations" and result.iterations == 7
    assert obj.flops.spent == expected_spent(name, obj, 7)
    assert [c["flops"] for c in result.curve] == [expected_spent(name, obj, i) for i in range(8)]


@pytest.mark.parametrize("name", OPTIMIZERS)
def test_a_tiny_budget_stops_before_it_would_be_exceeded(name):
    obj, _ = problem_("sin", None)
    exact = expected_spent(name, obj, 3)
    obj, w0 = problem_("sin", exact)
    result = make(name).minimize(obj, w0)
    assert (result.iterations, result.stop_reason, obj.flops.spent) == (3, "flops", exact)
    obj, w0 = problem_("sin", exact - 1)
    result = make(name).minimize(obj, w0)
    # the third iteration's own arithmetic was paid for; its evaluation was refused
    evaluation = obj.f_flops() + obj.grad_flops()
    assert (result.iterations, obj.flops.spent) == (2, exact - evaluation)


@pytest.mark.parametrize("name", OPTIMIZERS)
def test_first_iteration_is_a_plain_default_step(name):
    """Delta-bar-delta and quickprop start with a gradient step of eq 3.17's size; RProp with
    a step of that size per weight against the gradient's sign."""
    obj, w0 = problem_("sin", None)
    steps = make(name).iterate(obj, w0.copy())
    next(steps)
    w1, _ = next(steps)
    g0 = obj.grad(w0)
    eta = 0.01 / np.linalg.norm(g0)
    expected = w0 - eta * (np.sign(g0) if name == "rprop" else g0)
    np.testing.assert_allclose(w1, expected, rtol=0, atol=1e-15)


# --- the parameters ------------------------------------------------------------------------

def test_parameters_are_validated():
    with pytest.raises(HarnessError, match="eta_min"):
        RProp(eta_min=0.5, eta_max=0.1)
    with pytest.raises(HarnessError, match="phi"):
        DeltaBarDelta(phi=1.0)
    with pytest.raises(HarnessError, match="gradient_term"):
        Quickprop(gradient_term="sideways")
    assert dict(Quickprop().params) == {"mu": 1.75, "eta": 1.0, "gradient_term": "fahlman"}
    assert dict(RProp().params) == {"eta_plus": 1.2, "eta_minus": 0.5, "eta_max": 1.0, "eta_min": 1e-7}
    assert dict(DeltaBarDelta().params) == {"phi": 0.1, "theta": 0.7, "kappa": 1.0}


# --- the algorithm-specific properties -----------------------------------------------------

def vectors(n: int, low: float = -10.0, high: float = 10.0):
    values = st.one_of(st.just(0.0), st.floats(low, high), st.floats(-1e-6, 1e-6))
    return arrays(np.float64, n, elements=values)


def record(monkeypatch, module, name: str) -> list:
    """Record every (arguments, result) of `module.name` during a run."""
    calls = []
    original = getattr(module, name)

    def spy(*args, **kwargs):
        out = original(*args, **kwargs)
        calls.append((args, out))
        return out

    monkeypatch.setattr(module, name, spy)
    return calls


def check_rprop_update(g, g_prev, eta_before, params, dw, eta, stored):
    """Eqs 3.58-3.59 hold for one update from (g, g_prev, eta_before) to (dw, eta, stored)."""
    eta_plus, eta_minus, eta_max, eta_min = params
    assert np.all((eta_min <= eta) & (eta <= eta_max))
    assert np.all((dw == eta) | (dw == -eta) | (dw == 0))
    changed = np.sign(g) * np.sign(g_prev) < 0
    assert np.all(dw[changed] == 0) and np.all(stored[changed] == 0)
    assert np.all(eta[changed] == np.maximum(eta_minus * eta_before[changed], eta_min))
    kept = ~changed & (g != 0)
    assert np.all(dw[kept] == -np.sign(g[kept]) * eta[kept])
    agreed = np.sign(g) * np.sign(g_prev) > 0
    assert np.all(eta[agreed] == np.minimum(eta_plus * eta_before[agreed], eta_max))


@given(g=vectors(6), g_prev=vectors(6), eta=arrays(np.float64, 6, elements=st.floats(1e-7, 1.0)))
def test_rprop_update_keeps_eta_in_bounds_and_steps_by_eta(g, g_prev, eta):
    params = (1.2, 0.5, 1.0, 1e-7)
    check_rprop_update(g, g_prev, eta, params, *rprop.update(g, g_prev, eta, *params, FlopCounter()))


def test_rprop_in_a_run_hits_both_bounds_and_steps_exactly(monkeypatch):
    calls = record(monkeypatch, rprop, "update")
    obj, w0 = problem_("sin", 4e5)
    params = (1.2, 0.5, 0.05, 1e-3)
    RProp(eta_max=params[2], eta_min=params[3]).minimize(obj, w0)
    assert len(calls) > 100
    for (g, g_prev, eta_before, *_), out in calls:
        check_rprop_update(g, g_prev, eta_before, params, *out)
    etas = np.array([eta for _, (_, eta, _) in calls])
    assert np.any(etas == 0.05) and np.any(etas == 1e-3)


def test_rprop_sign_change_zeroes_the_stored_gradient_and_the_next_step_proceeds():
    params = (1.2, 0.5, 1.0, 1e-7)
    eta = np.array([0.1])
    dw, eta, stored = rprop.update(np.array([-2.0]), np.array([3.0]), eta, *params, FlopCounter())
    assert (dw[0], eta[0], stored[0]) == (0.0, 0.05, 0.0)
    dw, eta, stored = rprop.update(np.array([-1.0]), stored, eta, *params, FlopCounter())
    assert (dw[0], eta[0], stored[0]) == (0.05, 0.05, -1.0)


@given(g=vectors(6), g_prev=vectors(6), dw_prev=vectors(6, -1.0, 1.0), mu=st.floats(0.5, 3.0))
def test_quickprop_term_never_grows_beyond_mu_times_the_previous_change(g, g_prev, dw_prev, mu):
    dw_qp = qp.quickprop_step(g, g_prev, dw_prev, mu, FlopCounter())
    assert np.all(np.abs(dw_qp) <= mu * np.abs(dw_prev))
    assert np.all(dw_qp[g == g_prev] == 0)
    maximum = (g - g_prev) * dw_prev < 0  # the parabola's curvature is negative
    assert np.all(dw_qp[maximum] == mu * dw_prev[maximum])


@given(w=st.floats(-5, 5), dw_prev=st.floats(-2, 2).filter(lambda d: abs(d) > 1e-3),
       a=st.floats(0.1, 10), c=st.floats(-1, 1))
def test_quickprop_term_jumps_to_the_minimum_of_a_parabola(w, dw_prev, a, c):
    """For f = a (w - c)^2, eq 3.60 lands on c whenever that is within mu |dw(i-1)|."""
    g, g_prev = np.array([2 * a * (w - c)]), np.array([2 * a * (w - dw_prev - c)])
    dw_qp = qp.quickprop_step(g, g_prev, np.array([dw_prev]), 1.75, FlopCounter())[0]
    if abs(w - c) <= 1.74 * abs(dw_prev):
        assert dw_qp == pytest.approx(c - w, rel=1e-6, abs=1e-9)
    elif abs(w - c) >= 1.76 * abs(dw_prev):
        assert dw_qp == pytest.approx(1.75 * abs(dw_prev) * np.sign(c - w))


@pytest.mark.parametrize("gradient_term", qp.GRADIENT_TERMS)
def test_quickprop_in_a_run_limits_growth_and_moves_stuck_weights(monkeypatch, gradient_term):
    calls = record(monkeypatch, qp, "quickprop_step")
    obj, w0 = problem_("sin", 4e5)
    Quickprop(gradient_term=gradient_term).minimize(obj, w0)
    assert len(calls) > 100
    for (_g, _g_prev, dw_prev, mu, _), dw_qp in calls:
        assert np.all(np.abs(dw_qp) <= mu * np.abs(dw_prev))
    g, g_prev, dw_prev = np.array([0.5, 0.5, 1.0]), np.array([0.5, 0.2, -2.0]), np.array([0.0, -0.1, 0.1])
    dw = qp.update(g, g_prev, dw_prev, 0.01, 1.75, gradient_term, FlopCounter())
    assert dw[0] == -0.01 * 0.5  # previous change zero: the plain gradient step
    # a maximum (curvature 0.3 / -0.1 < 0): 1.75 dw(i-1), plus the gradient where the slope still
    # points along dw(i-1) (Fahlman) -- the printed test g(i) g(i-1) < 0 does not fire here
    assert dw[1] == 1.75 * -0.1 - (0.01 * 0.5 if gradient_term == "fahlman" else 0)
    # a minimum crossed (the slope changed sign): the parabola's step back, plus the gradient
    # term only under the printed test
    assert dw[2] == pytest.approx(0.1 * 1.0 / -3.0 - (0.01 * 1.0 if gradient_term == "printed" else 0))


@given(g=vectors(6), delta_bar=vectors(6), eta=arrays(np.float64, 6, elements=st.floats(1e-12, 10.0)),
       phi=st.floats(0, 0.99), theta=st.floats(0, 0.99), kappa=st.floats(0, 1))
def test_delta_bar_delta_rates_stay_positive(g, delta_bar, eta, phi, theta, kappa):
    new_eta, new_bar, change = deltabardelta.update(g, delta_bar, eta, kappa, phi, theta, FlopCounter())
    assert np.all(new_eta > 0)
    agree, disagree = delta_bar * g > 0, delta_bar * g < 0
    np.testing.assert_array_equal(new_eta[agree], eta[agree] + kappa)
    np.testing.assert_allclose(new_eta[disagree], (1 - phi) * eta[disagree], rtol=1e-12)
    np.testing.assert_array_equal(new_eta[~agree & ~disagree], eta[~agree & ~disagree])
    np.testing.assert_allclose(new_bar, (1 - theta) * g + theta * delta_bar, rtol=1e-12, atol=1e-300)
    np.testing.assert_array_equal(change, new_eta * g)


def test_delta_bar_delta_rates_stay_positive_in_a_run(monkeypatch):
    calls = record(monkeypatch, deltabardelta, "update")
    obj, w0 = problem_("sin", 4e5)
    DeltaBarDelta().minimize(obj, w0)
    assert len(calls) > 100
    etas = np.array([out[0] for _, out in calls])
    assert np.all(etas > 0)
    assert np.any(np.diff(etas, axis=0) < 0) and np.any(np.diff(etas, axis=0) > 0)  # both rules fired
