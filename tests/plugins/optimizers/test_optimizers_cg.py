"""The conjugate-gradient optimizers: hscgrbp (eqs 3.24, 3.26, 3.34), scg (Møller 1993, eqs
3.35-3.49) and scgrbp (scg with RBackprop's exact H p, section 3.7.2)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from poleharness.budget import axpy, dot
from poleharness.errors import HarnessError
from poleharness.plugins.optimizers.hscgrbp import HestenesStiefelRBackprop
from poleharness.plugins.optimizers.scg import ScaledConjugateGradient
from poleharness.plugins.optimizers.scgrbp import ScaledConjugateGradientRBackprop
from poleharness.registry.manager import Registry

from helpers.optimizer_problems import PROBLEMS, Quadratic, problem

OPTIMIZERS = (HestenesStiefelRBackprop, ScaledConjugateGradient, ScaledConjugateGradientRBackprop)
SCALED = (ScaledConjugateGradient, ScaledConjugateGradientRBackprop)

def test_registered_by_name():
    registry = Registry.load(strict=False, warn=lambda message: None)
    for cls in OPTIMIZERS:
        assert registry.get("optimizers", cls.name) is cls


@pytest.mark.parametrize("cls", OPTIMIZERS, ids=lambda c: c.name)
@settings(max_examples=15)
@given(budget=st.integers(1_000, 200_000), name=st.sampled_from(sorted(PROBLEMS)), seed=st.integers(0, 50))
def test_stays_within_the_flop_budget(cls, budget, name, seed):
    obj, w0 = problem(name, budget, seed)
    result = cls().minimize(obj, w0)
    assert obj.flops.spent <= budget
    assert result.stop_reason in ("flops", "converged")
    if result.curve:
        assert result.curve[-1]["flops"] <= budget


@pytest.mark.parametrize("cls", SCALED, ids=lambda c: c.name)
def test_scaled_methods_reduce_the_objective(cls):
    for name, factor in (("sin", 0.01), ("xor", 1e-6)):
        obj, w0 = problem(name, 1e6)
        curve = cls().minimize(obj, w0).curve
        assert curve[-1]["objective"] < factor * curve[0]["objective"], name


def test_hscgrbp_reduces_the_objective():
    # No acceptance test guards eq 3.34's step, so on sin a near-flat direction can throw the
    # weights uphill late in the run (the weakness scg's scaling repairs): check the best point.
    obj, w0 = problem("sin", 1e6)
    curve = HestenesStiefelRBackprop().minimize(obj, w0).curve
    assert min(c["objective"] for c in curve) < 0.15 * curve[0]["objective"]
    obj, w0 = problem("xor", 1e6)
    curve = HestenesStiefelRBackprop().minimize(obj, w0).curve
    assert curve[-1]["objective"] < 1e-6 * curve[0]["objective"]


def first_iteration_spent(cls, name: str = "sin", **params) -> int:
    obj, w0 = problem(name)
    result = cls(**params).minimize(obj, w0, max_iterations=1)
    assert result.iterations == 1 and result.stop_reason == "iterations"
    return obj.flops.spent


def test_hscgrbp_flop_accounting_is_exact():
    obj, w0 = problem("sin")
    n, F, G, R = obj.n_weights, obj.f_flops(), obj.grad_flops(), obj.hvp_flops()
    g = obj.grad(w0)
    assert (-g) @ obj.hvp(w0, -g) > 0  # eq 3.34's step, not the fallback
    expected = (
        F + G + n                          # f and g at w0, v = -g
        + R + 2 * dot(n) + 1 + 2           # Hv, v^T H v, v^T g, sign test, r
        + axpy(n) + F + G                  # the step, f and g there
        + n + dot(n) + 1 + dot(n) + 1 + axpy(n)  # y, v^T y, zero test, beta, eq 3.24
    )
    assert first_iteration_spent(HestenesStiefelRBackprop) == expected


@pytest.mark.parametrize("cls", SCALED, ids=lambda c: c.name)
def test_scg_flop_accounting_is_exact(cls):
    obj, w0 = problem("sin")
    n, F, G, R = obj.n_weights, obj.f_flops(), obj.grad_flops(), obj.hvp_flops()
    f0, g = obj.f_and_grad(w0)
    p, lam = -g, cls.parameters[0].default
    pp = float(p @ p)
    delta = float(p @ obj.hvp(w0, p)) + lam * pp
    alpha = pp / delta
    comparison = 2 * delta * (f0 - obj.f(w0 + alpha * p)) / pp**2
    assert delta > 0 and comparison >= 0  # this first step: no sign fix, accepted
    curvature = R if cls is ScaledConjugateGradientRBackprop else 2 + axpy(n) + F + G + 2 * n
    scale = 1 if comparison >= 0.75 else 4 if comparison < 0.25 else 0
    expected = (
        F + G + n                                # f and g at w0, r = p = -g
        + 2 * dot(n) + 1 + curvature + dot(n)    # |p|^2, mu, zero test, s ~ H p, delta = p^T s
        + 3 + 1                                  # eq 3.36's scaling, sign test
        + 1 + axpy(n) + F                        # alpha, trial point, f there
        + 5 + 1                                  # Delta (eq 3.46), acceptance test
        + G + n + 2 * dot(n) + 2 + axpy(n)       # g there, r, Møller's beta, new p
        + 2 + scale                              # lambda update
    )
    assert first_iteration_spent(cls) == expected


@pytest.mark.parametrize("cls", SCALED, ids=lambda c: c.name)
@settings(max_examples=12)
@given(
    name=st.sampled_from(sorted(PROBLEMS)), seed=st.integers(0, 10_000),
    lambda_update=st.sampled_from(["moller", "thesis"]),
)
def test_scaled_methods_never_increase_the_objective(cls, name, seed, lambda_update):
    obj, w0 = problem(name, 1e5, seed)
    values = [c["objective"] for c in cls(lambda_update=lambda_update).minimize(obj, w0).curve]
    assert all(b <= a for a, b in zip(values, values[1:], strict=False))


@settings(max_examples=20)
@given(n=st.integers(2, 12), seed=st.integers(0, 10_000))
def test_hscgrbp_minimises_a_quadratic_in_at_most_n_iterations(n, seed):
    rng = np.random.default_rng(seed)
    q, _ = np.linalg.qr(rng.normal(size=(n, n)))
    H = q @ np.diag(np.geomspace(1.0, 100.0, n)) @ q.T  # distinct eigenvalues: n steps are needed
    c = rng.normal(size=n)
    quadratic = Quadratic(H, c)
    w0 = rng.normal(size=n)
    f_min = -0.5 * c @ np.linalg.solve(H, c)
    result = HestenesStiefelRBackprop().minimize(quadratic, w0, max_iterations=n)
    assert result.iterations == n
    assert result.f - f_min <= 1e-9 * (quadratic.f(w0) - f_min)


def test_hscgrbp_restarts_along_minus_g_without_a_minimum_along_v():
    quadratic = Quadratic(np.diag([-2.0, 1.0]), np.array([1.0, 1.0]))
    w0 = np.zeros(2)
    g = quadratic.grad(w0)
    assert (-g) @ quadratic.hvp(w0, -g) < 0  # a cap along v = -g: eq 3.34 would climb
    result = HestenesStiefelRBackprop().minimize(quadratic, w0, max_iterations=1)
    np.testing.assert_allclose(result.w, w0 - 0.01 * g / np.linalg.norm(g))  # eq 3.17's step
    assert result.f < quadratic.f(w0)


@settings(max_examples=10)
@given(name=st.sampled_from(sorted(PROBLEMS)), seed=st.integers(0, 10_000))
def test_exact_hp_matches_mollers_estimate_on_the_first_iteration(name, seed):
    obj, w0 = problem(name, seed=seed)
    g = obj.grad(w0)
    p = -g  # the first direction
    pp = float(p @ p)
    estimate = ScaledConjugateGradient().hessian_times(obj, w0, g, p, pp)
    exact = ScaledConjugateGradientRBackprop().hessian_times(obj, w0, g, p, pp)
    # Moller's estimate is a one-sided difference, first order in its step: at some random weights
    # (seed 2309 on sin: 3.3e-3) the third derivative makes it a few parts in a thousand off.
    assert np.linalg.norm(estimate - exact) <= 1e-2 * np.linalg.norm(exact)
    assert p @ estimate == pytest.approx(p @ exact, rel=1e-2)


def test_scg_and_scgrbp_reach_similar_errors_on_sin():
    # The thesis (fig 3.20) finds scg ~ scgrbp. Single runs drift apart (different flops per
    # iteration, a chaotic path), so compare the geometric mean over seeds, each within 10x.
    ratios = []
    for seed in range(6):
        finals = []
        for cls in SCALED:
            obj, w0 = problem("sin", 1e6, seed)
            finals.append(cls().minimize(obj, w0).curve[-1]["training_error"])
        ratios.append(finals[0] / finals[1])
    assert all(0.1 < r < 10 for r in ratios)
    assert 0.5 < math.exp(np.mean(np.log(ratios))) < 2


def test_parameters():
    assert ScaledConjugateGradient().params["sigma"] == 1e-4
    assert ScaledConjugateGradient().params["lambda1"] == 1e-6
    with pytest.raises(HarnessError):
        ScaledConjugateGradient(sigma=1e-3)  # 0 < sigma <= 1e-4 (eq 3.49)
    with pytest.raises(HarnessError):
        ScaledConjugateGradient(lambda_update="fletcher")
    with pytest.raises(HarnessError):  # RBackprop eliminates sigma (section 3.7.2)
        ScaledConjugateGradientRBackprop(sigma=1e-5)
    assert ScaledConjugateGradient(restart="3").params["restart"] == 3
    assert HestenesStiefelRBackprop().params["restart"] is None  # n_w


def test_restart_parameter_takes_effect():
    curves = []
    for restart in (None, 1):
        obj, w0 = problem("sin", 1e5)
        curves.append([c["objective"] for c in ScaledConjugateGradient(restart=restart).minimize(obj, w0).curve])
    assert curves[0] != curves[1]
