"""The modern policy-search baselines `cma-es` and `bayesopt`: determinism, finiteness, budgets,
their ask/tell structure (population, initial simplex, capped fit) and runs on barto."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import approx_fprime

from poleharness.budget import Budget, FlopCounter
from poleharness.engine.run import execute
from poleharness.engine.setup import RunSpec
from poleharness.plugins.learners.bayesopt import HYPER_START, BayesOpt, GaussianProcess
from poleharness.plugins.learners.cma_es import CmaEs, ask_flops, tell_flops
from poleharness.plugins.learners.simplex import initial_simplex
from poleharness.plugins.plants.barto import Barto
from poleharness.registry.entries import Entry

CMD = ["poleharness", "test"]
CLASSES = (CmaEs, BayesOpt)
TARGET = np.array([-19.0, -7.0, 1.0, 2.0, 0.0])  # table B.4's gains, zero bias
#: bayesopt with a small fit and a cheap EI search, for the tests that drive it for many trials.
LIGHT = {"max_points": 12, "ei_samples": 50, "ei_starts": 1, "ei_best_starts": 1, "fit_restarts": 0, "max_evals": 15}


@pytest.fixture(scope="module")
def reg(registry):
    """The registry with both learners (until their entry points exist)."""
    plugin = registry.entry("learners", "linear").plugin
    added = [cls.name for cls in CLASSES if cls.name not in registry.entries["learners"]]
    for cls in CLASSES:
        if cls.name in added:
            registry.entries["learners"][cls.name] = Entry("learners", cls.name, cls, plugin)
    yield registry
    for name in added:
        del registry.entries["learners"][name]


#: `run`'s budget unless a test gives its own.
RUN_BUDGET = Budget(max_trials=40, max_steps=2000)


def run(reg, learner, seed=0, budget=RUN_BUDGET, **params):
    return execute(RunSpec(plant="barto", learner=learner, budget=budget, seed=seed, learner_params=params), reg, CMD)


def synthetic_steps(p: np.ndarray) -> int:
    """A smooth stand-in for a trial: longest near TARGET, never more than 1000 steps."""
    return max(0, int(1000 * math.exp(-float(np.sum((p - TARGET) ** 2)) / 400.0)))


def learner(cls, seed=0, flops=None, **params):
    return cls(Barto(), np.random.default_rng(seed), flops or FlopCounter(), None, **params)


def untimed(doc):
    doc = dict(doc, metrics={k: v for k, v in doc["metrics"].items() if k != "wall_s"})
    del doc["started_at"]
    return doc


@pytest.mark.parametrize("name", ["cma-es", "bayesopt"])
def test_a_fixed_seed_gives_the_same_document_and_another_seed_differs(reg, name):
    budget = Budget(max_trials=20, max_steps=2000)
    first, again, other = (run(reg, name, seed=seed, budget=budget) for seed in (3, 3, 4))
    assert untimed(first) == untimed(again)
    assert [t["policy"] for t in first["trials"]] != [t["policy"] for t in other["trials"]]


@settings(max_examples=8)
@given(st.integers(0, 2**32 - 1), st.sampled_from(CLASSES))
def test_proposals_are_finite_on_a_synthetic_objective(seed, cls):
    search = learner(cls, seed, **(LIGHT if cls is BayesOpt else {}))
    for _ in range(30):
        p = search.propose()
        assert p.shape == (5,) and np.all(np.isfinite(p))
        search.tell(p, synthetic_steps(p))


@settings(max_examples=4)
@given(st.integers(0, 2**32 - 1), st.sampled_from(["cma-es", "bayesopt"]))
def test_proposals_are_finite_and_budgets_respected_on_barto(reg, seed, name):
    doc = run(reg, name, seed=seed, budget=Budget(max_trials=25, max_steps=3000))
    assert 1 <= len(doc["trials"]) <= 25
    assert all(np.all(np.isfinite(t["policy"])) and t["steps"] <= 3000 for t in doc["trials"])
    assert doc["stop_reason"] in ("success", "max_trials", "converged")


@pytest.mark.parametrize("name", ["cma-es", "bayesopt"])
def test_a_flop_budget_is_never_exceeded(reg, name):
    doc = run(reg, name, budget=Budget(max_trials=5000, max_steps=2000, max_flops=5e4))
    assert doc["stop_reason"] == "flops"
    assert doc["metrics"]["flops"] <= 5e4


def test_cma_es_charges_its_documented_flops_per_generation():
    flops = FlopCounter()
    search = learner(CmaEs, flops=flops)
    lam, mu = search.es.popsize, search.es.sp.weights.mu
    assert (lam, mu) == (8, 4)  # pycma's default for n = 5: 4 + floor(3 ln 5), lam // 2
    for _ in range(2 * lam):
        p = search.propose()
        search.tell(p, synthetic_steps(p))
    assert flops.spent == 2 * (ask_flops(5, lam) + tell_flops(5, lam, mu) + lam)
    assert tell_flops(5, lam, mu) == 9 * 125 + 23 * 25 + 17 * 5 + 8 * 3 + 4


def test_cma_es_proposes_a_whole_population_before_it_updates():
    search = learner(CmaEs, popsize=6)
    for generation in range(3):
        mean = search.es.mean.copy()
        population = []
        for _ in range(6):
            assert search.es.countiter == generation
            np.testing.assert_array_equal(search.es.mean, mean)
            p = search.propose()
            population.append(p)
            search.tell(p, synthetic_steps(p))
        assert search.es.countiter == generation + 1
        assert len({tuple(p) for p in population}) == 6


def test_cma_es_converges_when_pycma_stops():
    search = learner(CmaEs, popsize=4)
    while not search.converged:  # a flat objective: pycma stops on tolflatfitness (or tolfun)
        search.tell(search.propose(), 7)
    assert set(search.termination) & {"tolflatfitness", "tolfun", "tolfunhist"}
    assert search.es.countiter < 10


def test_bayesopt_starts_from_the_initial_simplex():
    search = learner(BayesOpt)
    first = []
    for _ in range(6):
        first.append(search.propose())
        assert search.gp is None
        search.tell(first[-1], synthetic_steps(first[-1]))
    np.testing.assert_array_equal(np.array(first), initial_simplex(5))
    assert np.all(np.abs(search.propose()) <= 30.0) and search.gp is not None


def test_bayesopt_fits_at_most_max_points_the_best_and_the_most_recent():
    search = learner(BayesOpt, **dict(LIGHT, max_points=8))
    told, steps = [], []
    for trial in range(30):
        p = search.propose()
        if search.gp is not None:
            fitted = {tuple(x) for x in search.gp.X}
            assert len(search.gp.X) == min(trial, 8)
            best = np.argsort(-np.array(steps), kind="stable")[:4]
            assert {told[i] for i in best} <= fitted and told[-1] in fitted
        told.append(tuple(p))
        steps.append(synthetic_steps(p) + trial)  # distinct durations, so "best" is unambiguous
        search.tell(p, steps[-1])


def test_gaussian_process_gradients_match_finite_differences():
    rng = np.random.default_rng(0)
    X = rng.uniform(-5, 5, (25, 5))
    gp = GaussianProcess(X, np.log(rng.integers(5, 1000, 25).astype(float)), FlopCounter())
    for theta in (HYPER_START, np.array([1.0, 0.5, -5.0])):
        _value, grad = gp.neg_lml(theta)
        np.testing.assert_allclose(grad, approx_fprime(theta, lambda t: gp.neg_lml(t)[0], 1e-6), rtol=1e-4)
    gp.fit([HYPER_START], 50)
    best = float(gp.y.max())
    for x in (X[3] + 0.3, X[7] - 0.2):
        value, grad = gp.neg_ei(x, best, 0.01)
        assert value == pytest.approx(-gp.expected_improvement(x[None, :], best, 0.01)[0])
        np.testing.assert_allclose(grad, approx_fprime(x, lambda t: gp.neg_ei(t, best, 0.01)[0], 1e-7),
                                   rtol=1e-3, atol=1e-9)


@pytest.mark.parametrize("name, seed, within", [("cma-es", 0, 300), ("bayesopt", 4, 300)])
def test_balances_half_an_hour_on_barto_within_a_few_hundred_trials(reg, name, seed, within):
    doc = run(reg, name, seed=seed, budget=Budget(max_trials=within, max_steps=90_000))
    assert doc["stop_reason"] == "success"
    assert doc["trials"][-1]["steps"] == 90_000 and doc["metrics"]["trials_to_success"] <= within
