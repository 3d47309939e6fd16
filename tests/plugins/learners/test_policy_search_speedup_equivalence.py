"""The cheaper arithmetic of `bayesopt` and `predictor-eb` gives the same numbers bit for bit: each new
computation against the one it replaced on small cases, and whole runs of the policy-search comparison
against the shipped reference (results/control/policy-search-summary.csv)."""

from __future__ import annotations

import csv

import numpy as np
import pytest
from scipy.linalg import cho_factor, cho_solve, solve_triangular

from poleharness.budget import Budget, FlopCounter
from poleharness.engine.run import execute
from poleharness.engine.setup import RunSpec
from poleharness.nn.derivatives import jacobian
from poleharness.nn.network import Network
from poleharness.plugins.learners import bayesopt
from poleharness.plugins.learners.bayesopt import HYPER_START, GaussianProcess, distances, lml_flops
from poleharness.plugins.learners.predictor_eb import ErrorBarQuality

from helpers.paths import ROOT
from helpers.pinning import pinned_numerics

SUMMARY = ROOT / "results" / "control" / "policy-search-summary.csv"


def reference_jacobian(net: Network, w: np.ndarray, x: np.ndarray) -> np.ndarray:
    """The Jacobian as `jacobian` formed it before (concatenated blocks with the bias inputs)."""
    p, i, h, o = x.shape[0], net.n_in, net.n_hidden, net.n_out
    fwd = net.forward(w, x)
    _, w2, _ = net.unpack(w)
    d1 = net.sigma_prime(fwd.z)
    x1 = np.concatenate([x, np.ones((p, 1))], axis=1)
    z1 = np.concatenate([fwd.z, np.ones((p, 1))], axis=1)
    ja = np.zeros((p, o, net.n_weights))
    for k in range(o):
        g1 = (w2[k, :-1] * d1)[:, :, None] * x1[:, None, :]
        g2 = np.zeros((p, o, h + 1))
        g2[:, k, :] = z1
        parts = [g1.reshape(p, -1), g2.reshape(p, -1)]
        if net.full:
            g3 = np.zeros((p, o, i))
            g3[:, k, :] = x
            parts.append(g3.reshape(p, -1))
        ja[:, k, :] = np.concatenate(parts, axis=1)
    if net.output == "linear":
        return ja
    soft = fwd.o[:, :, None] * (np.eye(o)[None, :, :] - fwd.o[:, None, :])
    return np.einsum("pkj,pjw->pkw", soft, ja)


@pytest.mark.parametrize("activation", ["tanh", "logsig"])
@pytest.mark.parametrize("output, n_out", [("linear", 1), ("linear", 3), ("softmax", 3)])
@pytest.mark.parametrize("connectivity", ["layered", "full"])
def test_the_jacobian_written_in_place_equals_the_concatenated_one_bit_for_bit(activation, output, n_out, connectivity):
    rng = np.random.default_rng(3)
    net = Network(4, 6, n_out, activation, output, connectivity)
    w, x = rng.normal(size=net.n_weights), rng.normal(size=(7, 4)) * 3
    np.testing.assert_array_equal(jacobian(net, w, x, FlopCounter()), reference_jacobian(net, w, x))


def eb_quality(seed: int = 0) -> ErrorBarQuality:
    rng = np.random.default_rng(seed)
    net = Network(5, 5, 1, "logsig")
    return ErrorBarQuality(net, net.initial_weights(rng), FlopCounter(), 1e-5, rng.normal(size=(36, 5)) * 5, 1e-2, 1e-2)


def test_the_error_bar_quality_equals_the_vstack_and_checked_solve_it_replaced_bit_for_bit():
    quality = eb_quality()
    rng = np.random.default_rng(1)
    for p in (rng.normal(size=5) * 4, np.array([-0.0, 0.0, 1e6, -3.0, 2.5])):
        q, dq = 1.7, rng.normal(size=5)
        f, g = quality._penalised(p, q, dq)
        # before: the points stacked with diag(h), L z = g^T by scipy's checked solve_triangular
        h = quality.fd_step * (1.0 + np.abs(p))
        x = np.vstack([p, p + np.diag(h), p - np.diag(h)])
        jac = jacobian(quality.net, quality.w, x, FlopCounter())[:, 0, :]
        z = solve_triangular(quality.factor, jac.T, lower=True)
        s2 = np.einsum("ij,ij->j", z, z)
        scale = np.exp(-0.5 * quality.alpha_eb * s2[0])
        assert f == -q * scale
        np.testing.assert_array_equal(g, scale * (0.5 * quality.alpha_eb * q * (s2[1:6] - s2[6:]) / (2.0 * h) - dq))


def test_a_non_finite_point_still_raises_scipys_error():
    with pytest.raises(ValueError, match="must not contain infs or NaNs"):
        eb_quality().variances(np.array([[np.nan, 0.0, 0.0, 0.0, 0.0]]))


@pytest.mark.parametrize("rows, n", [(1, 5), (250, 5), (100, 1), (37, 31)])
def test_distances_by_blocks_equal_the_whole_array_at_once_bit_for_bit(rows, n):
    rng = np.random.default_rng(rows)
    Xq, X = rng.uniform(-30, 30, (rows, n)), rng.uniform(-30, 30, (60, n))
    d = Xq[:, None, :] - X[None, :, :]
    np.testing.assert_array_equal(distances(Xq, X), np.sqrt((d * d).sum(axis=2)))
    np.testing.assert_array_equal(distances(Xq, X, block=7), np.sqrt((d * d).sum(axis=2)))


def small_gp(m: int = 30, n: int = 5, flops: FlopCounter | None = None) -> GaussianProcess:
    rng = np.random.default_rng(m)
    X = rng.uniform(-10, 10, (m, n))
    return GaussianProcess(X, np.log1p(np.abs(X).sum(axis=1)), flops or FlopCounter())


def test_the_unwrapped_lapack_calls_equal_cho_factor_and_cho_solve_bit_for_bit():
    gp = small_gp()
    theta = np.array([0.3, 1.5, -4.0])
    (sf2, _ell, sn2, one_u, u2, e, sf2_R), (c, _lower), alpha, K_inv = gp._factor(theta)
    sf2_, ell_, sn2_ = np.exp(theta)
    u = bayesopt.SQRT5 * gp.r / ell_
    R = (1.0 + u + u * u / 3.0) * np.exp(-u)  # the kernel as written before
    np.testing.assert_array_equal(sf2_R, sf2_ * R)
    factor = cho_factor(sf2_ * R + sn2_ * np.eye(len(gp.y)), lower=True, check_finite=False)
    np.testing.assert_array_equal(c, factor[0])
    np.testing.assert_array_equal(alpha, cho_solve(factor, gp.y, check_finite=False))
    np.testing.assert_array_equal(K_inv, cho_solve(factor, np.eye(len(gp.y)), check_finite=False))
    np.testing.assert_array_equal(sf2 * u2 * one_u * e, sf2_ * (u * u / 3.0) * (1.0 + u) * np.exp(-u))


def test_the_posterior_is_the_kept_factorisation_and_is_charged_only_with_the_likelihoods():
    flops = FlopCounter()
    gp = small_gp(flops=flops)
    calls = []
    neg_lml = gp.neg_lml
    gp.neg_lml = lambda theta: calls.append(1) or neg_lml(theta)
    before = flops.spent
    gp.fit([HYPER_START], 50)
    assert flops.spent - before == len(calls) * lml_flops(len(gp.y))  # no second factorisation charged
    (_sf2, ell, *_), _factor, alpha, K_inv = gp._factor(gp.theta)
    assert gp.ell == ell
    np.testing.assert_array_equal(gp.alpha, alpha)
    np.testing.assert_array_equal(gp.K_inv, K_inv)


def shipped(learner: str, seed: int) -> dict[str, str]:
    with SUMMARY.open(newline="") as f:
        rows = [r for r in csv.DictReader(f) if r["learner"] == learner and r["seed"] == str(seed)]
    assert len(rows) == 1
    return rows[0]


@pinned_numerics
@pytest.mark.parametrize("learner, seed",
                         [("bayesopt", 2024), ("bayesopt", 2025), ("predictor-eb", 2018), ("predictor-eb", 2002)])
def test_the_comparison_runs_give_the_shipped_trials_and_flops(registry, learner, seed):
    """The policy-search comparison's runs (same spec as tasks/control/policy-search-comparison.toml)
    reach success at the shipped trial with the shipped total of steps, charging the shipped flops
    (bayesopt seed 2025 passes max_points, where refit_every applies)."""
    spec = RunSpec(plant="barto", learner=learner, budget=Budget(max_trials=5000, max_steps=90_000), seed=seed,
                   start="perturbed-barto")
    doc, ref = execute(spec, registry, ["poleharness", "test"]), shipped(learner, seed)
    assert doc["stop_reason"] == ref["stop_reason"] == "success"
    assert doc["metrics"]["trials_to_success"] == int(ref["trials_to_success"])
    assert sum(t["steps"] for t in doc["trials"]) == int(ref["total_steps"])
    assert doc["metrics"]["flops"] == int(ref["flops"])
