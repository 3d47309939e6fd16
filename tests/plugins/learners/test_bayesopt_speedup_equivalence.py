"""The cheaper `bayesopt` equals the one before it: its own L-BFGS-B loop gives scipy's iterates bit
for bit, the distances by coordinates and the in-place screening kernel give the same bits as before,
`refit_every = 1` is the algorithm as it was before (the trials and flops of the code before
`refit_every` and its own L-BFGS-B loop), and the default `refit_every` gives its own pinned trials
and flops.

The pinned trials were computed on the development machine (OpenBLAS picks its kernels by CPU, so
another CPU may round differently and, the search being chaotic, run other trials)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import minimize
from scipy.special import ndtr

from poleharness.budget import Budget, FlopCounter
from poleharness.engine.run import execute
from poleharness.engine.setup import RunSpec
from poleharness.plugins.learners.bayesopt import (
    HYPER_BOUNDS,
    HYPER_HIGH,
    HYPER_LOW,
    HYPER_START,
    REFIT_EVERY,
    SQRT5,
    BayesOpt,
    GaussianProcess,
    distances,
    lbfgsb,
    posterior_flops,
)
from poleharness.plugins.plants.barto import Barto

from helpers.pinning import pinned_numerics

CMD = ["poleharness", "test"]
#: Seed 3, 30 trials, by the code before `refit_every` and `lbfgsb`: each trial's steps, the flops.
OLD_STEPS = [33, 27, 32, 29, 26, 33, 33, 5, 16, 21, 8, 12, 29, 44, 20, 18, 31, 39, 32, 18, 29, 56, 32, 67, 32, 12,
             28, 49, 24, 81]
OLD_FLOPS = 52_208_530
#: Seed 3, 40 trials with max_points = 12, by the same code.
OLD_SMALL_STEPS = [33, 27, 32, 29, 26, 33, 33, 5, 16, 21, 8, 12, 29, 16, 17, 29, 26, 22, 29, 48, 10, 26, 11, 25, 25,
                   10, 29, 18, 9, 39, 18, 12, 37, 29, 46, 78, 31, 44, 35, 56]
OLD_SMALL_FLOPS = 30_491_982
#: The same with the default refit_every (8): the same up to trial 13, the first proposal with 12
#: points (a fit); from trial 14 the hyperparameters are kept for 7 proposals of every 8.
NEW_SMALL_STEPS = [33, 27, 32, 29, 26, 33, 33, 5, 16, 21, 8, 12, 29, 17, 20, 23, 23, 22, 22, 4, 12, 11, 8, 21, 20,
                   17, 8, 10, 19, 15, 4, 18, 5, 11, 14, 20, 18, 25, 20, 18]
NEW_SMALL_FLOPS = 24_108_498

def run(registry, seed=3, trials=30, **params):
    spec = RunSpec(plant="barto", learner="bayesopt", budget=Budget(max_trials=trials, max_steps=90_000), seed=seed,
                   start="perturbed-barto", learner_params=params)
    return execute(spec, registry, CMD)


def small_gp(m: int = 40, n: int = 5) -> GaussianProcess:
    rng = np.random.default_rng(m)
    X = rng.uniform(-10, 10, (m, n))
    return GaussianProcess(X, np.log1p(np.abs(X).sum(axis=1)) + 0.1 * rng.normal(size=m), FlopCounter())


def scipy_lbfgsb(fun, x0, bounds, max_evals):
    result = minimize(fun, x0, jac=True, method="L-BFGS-B", bounds=bounds, options={"maxfun": max_evals})
    return result.x, result.fun


def recording(seen: list, fun):
    """`fun`, appending a copy of each point it is evaluated at to `seen`."""

    def evaluate(t):
        seen.append(t.copy())
        return fun(t)

    return evaluate


@pytest.mark.parametrize("max_evals", [1, 3, 15, 50, 1000])
def test_the_own_lbfgsb_loop_gives_scipys_iterates_bit_for_bit_on_the_likelihood(max_evals):
    gp = small_gp()
    rng = np.random.default_rng(max_evals)
    for start in [HYPER_START, HYPER_HIGH + 1.0, *(rng.uniform(HYPER_LOW, HYPER_HIGH) for _ in range(4))]:
        seen_ours, seen_scipy = [], []
        x, value = lbfgsb(recording(seen_ours, gp.neg_lml), start, HYPER_LOW, HYPER_HIGH, max_evals)
        x_ref, value_ref = scipy_lbfgsb(recording(seen_scipy, gp.neg_lml), start, HYPER_BOUNDS, max_evals)
        assert len(seen_ours) == len(seen_scipy)  # the same evaluations, at the same points
        np.testing.assert_array_equal(np.array(seen_ours), np.array(seen_scipy))
        np.testing.assert_array_equal(x, x_ref)
        assert value == value_ref


@pytest.mark.parametrize("max_evals", [2, 50])
def test_the_own_lbfgsb_loop_gives_scipys_iterates_bit_for_bit_on_expected_improvement(max_evals):
    gp = small_gp(30)
    gp.fit([HYPER_START], 50)
    best, box, n = float(gp.y.max()), 30.0, gp.X.shape[1]
    rng = np.random.default_rng(7)
    for start in [gp.X[0], np.full(n, 40.0), *rng.uniform(-box, box, (6, n))]:
        x, value = lbfgsb(lambda p: gp.neg_ei(p, best, 0.01), start, np.full(n, -box), np.full(n, box), max_evals)
        x_ref, value_ref = scipy_lbfgsb(lambda p: gp.neg_ei(p, best, 0.01), start, [(-box, box)] * n, max_evals)
        np.testing.assert_array_equal(x, x_ref)
        assert value == value_ref


def test_keeping_the_hyperparameters_factors_once_and_charges_the_posterior():
    gp = small_gp()
    theta = np.array([0.2, 1.0, -3.0])
    before = gp.flops.spent
    gp.keep(theta)
    assert gp.flops.spent - before == posterior_flops(len(gp.y))
    (_sf2, ell, *_), _factor, alpha, K_inv = gp._factor(theta)
    assert gp.ell == ell
    np.testing.assert_array_equal(gp.alpha, alpha)
    np.testing.assert_array_equal(gp.K_inv, K_inv)


@pinned_numerics
@pytest.mark.parametrize("params, steps, flops", [({}, OLD_STEPS, OLD_FLOPS),
                                                  ({"max_points": 12}, OLD_SMALL_STEPS, OLD_SMALL_FLOPS)])
def test_refit_every_1_is_the_old_algorithm(registry, params, steps, flops):
    doc = run(registry, trials=len(steps), refit_every=1, **params)
    assert [t["steps"] for t in doc["trials"]] == steps
    assert doc["metrics"]["flops"] == flops


@pinned_numerics
def test_the_default_refit_every_gives_its_pinned_trials(registry):
    assert {p.name: p.default for p in BayesOpt.parameters}["refit_every"] == REFIT_EVERY == 8
    doc = run(registry, trials=len(NEW_SMALL_STEPS), max_points=12)
    assert doc["learner"]["params"]["refit_every"] == REFIT_EVERY
    assert [t["steps"] for t in doc["trials"]] == NEW_SMALL_STEPS
    assert doc["metrics"]["flops"] == NEW_SMALL_FLOPS


@pinned_numerics
def test_below_max_points_the_default_is_the_old_algorithm(registry):
    doc = run(registry)  # at most 30 points, below the default max_points (100)
    assert [t["steps"] for t in doc["trials"]] == OLD_STEPS
    assert doc["metrics"]["flops"] == OLD_FLOPS


def test_fits_happen_on_every_proposal_below_max_points_then_on_every_refit_every_th():
    search = BayesOpt(Barto(), np.random.default_rng(0), FlopCounter(), None, refit_every=3, max_points=9,
                      ei_samples=20, ei_starts=1, ei_best_starts=1, max_evals=5)
    fits = []
    fit = GaussianProcess.fit
    GaussianProcess.fit = lambda self, *a: fits.append(len(search._y)) or fit(self, *a)
    try:
        for _ in range(16):
            search.tell(search.propose(), 10)
    finally:
        GaussianProcess.fit = fit
    first = len(search._initial)  # 6 points told when the GP first proposes
    assert fits == [first, first + 1, first + 2, 9, 12, 15]  # 6, 7, 8 points: fits; from 9: every 3rd


@pytest.mark.parametrize("n", range(1, 10))
def test_distances_by_coordinates_equal_numpys_sum_over_the_differences_bit_for_bit(n):
    """In at most SEQUENTIAL_SUM_MAX dimensions `distances` adds the squares in order, which must be
    NumPy's order for a sum over a short last axis (beyond, it uses NumPy's sum itself)."""
    rng = np.random.default_rng(n)
    Xq = rng.uniform(-30, 30, (250, n)) * rng.uniform(0, 1, (250, 1)) ** 3
    X = rng.normal(size=(90, n)) * rng.uniform(0.01, 40.0, n)
    d = Xq[:, None, :] - X[None, :, :]
    np.testing.assert_array_equal(distances(Xq, X), np.sqrt((d * d).sum(axis=2)))
    np.testing.assert_array_equal(distances(Xq, X, block=7), np.sqrt((d * d).sum(axis=2)))


def test_the_screening_ei_in_place_equals_the_expression_it_replaced_bit_for_bit():
    gp = small_gp(60)
    gp.fit([HYPER_START], 50)
    Xq = np.random.default_rng(2).uniform(-30, 30, (333, gp.X.shape[1]))
    best, xi = float(gp.y.max()), 0.01
    r = distances(Xq, gp.X)
    u = SQRT5 * r / gp.ell  # as expected_improvement wrote it before
    e = np.exp(-u)
    k = gp.sf2 * (1.0 + u + u * u / 3.0) * e
    beta = k @ gp.K_inv
    s = np.sqrt(np.maximum(gp.sf2 - (k * beta).sum(axis=1), 1e-12 * gp.sf2))
    gain = k @ gp.alpha - best - xi
    z = gain / s
    ei = gain * ndtr(z) + s * (np.exp(-0.5 * z * z) / math.sqrt(2 * math.pi))
    np.testing.assert_array_equal(gp.expected_improvement(Xq, best, xi), ei)


def test_below_max_points_the_default_runs_as_refit_every_1_on_any_machine(registry):
    """Machine-independent form of the pinned test above: the same trials and flops, computed here."""
    default, every = run(registry, trials=20), run(registry, trials=20, refit_every=1)
    assert [t["steps"] for t in default["trials"]] == [t["steps"] for t in every["trials"]]
    assert default["metrics"]["flops"] == every["metrics"]["flops"]
