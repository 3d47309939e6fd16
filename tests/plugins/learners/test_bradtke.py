"""bradtke-pi and bradtke-opt (section 4.2, eqs 4.15-4.19): the quadratic Q, the QR form of RLS,
eq 4.17, and bradtke-pi converging to the discounted optimum of scipy's Riccati solution."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from poleharness.budget import Budget
from poleharness.engine.run import execute
from poleharness.engine.setup import RunSpec
from poleharness.errors import HarnessError
from poleharness.plugins.learners.bradtke import QuadraticRls, features, greedy_gain, n_features, quadratic_matrix
from poleharness.plugins.plants.lqr import Lqr

CMD = ["poleharness", "test"]
U_STAR = Lqr().optimal_gain().ravel()


def relative_error(policy) -> float:
    return float(np.linalg.norm(np.array(policy) - U_STAR) / np.linalg.norm(U_STAR))


@settings(max_examples=50)
@given(st.lists(st.floats(-3, 3), min_size=5, max_size=5), st.lists(st.floats(-3, 3), min_size=15, max_size=15))
def test_theta_dot_phi_is_the_quadratic_form_of_eq_4_19(z, theta):
    z, theta = np.array(z), np.array(theta)
    H = quadratic_matrix(theta, 5)
    assert np.allclose(H, H.T)
    assert theta @ features(z[:4], z[4]) == pytest.approx(z @ H @ z, abs=1e-9)


def test_eq_4_17_is_the_minimiser_over_u_and_refuses_a_concave_q():
    rng = np.random.default_rng(1)
    M = rng.standard_normal((5, 5))
    H = M @ M.T + np.eye(5)
    theta = H[np.triu_indices(5)] * np.where(np.eye(5, dtype=bool)[np.triu_indices(5)], 1.0, 2.0)
    U = greedy_gain(theta, 4)
    x = rng.standard_normal(4)
    def q(u):
        return np.append(x, u) @ H @ np.append(x, u)
    assert q(U @ x) < min(q(U @ x + 1e-3), q(U @ x - 1e-3))
    concave = theta.copy()
    concave[-1] = -1.0  # H22 < 0: no minimum over u
    assert greedy_gain(concave, 4) is None


def test_rls_recovers_an_exact_linear_relation():
    rng = np.random.default_rng(2)
    p = n_features(4)
    truth = rng.standard_normal(p) * 100
    rls = QuadraticRls(4, 1e20)
    for _ in range(60):
        psi = rng.standard_normal(p) * 1e-3
        assert rls.update(psi, truth @ psi)
    assert np.allclose(rls.theta, truth, rtol=1e-8)
    assert not rls.update(np.full(p, np.nan), 1.0) and rls.seen == 60


def test_bradtke_pi_converges_to_the_discounted_optimum_on_10_seeds(registry):
    """U within relative error 1e-3 of scipy's U* (the discounted Riccati solution) on seeds 0-9."""
    for seed in range(10):
        doc = execute(RunSpec(plant="lqr", learner="bradtke-pi", budget=Budget(10, 100), seed=seed,
                              stop_on_success=False), registry, CMD)
        policies = [t["policy"] for t in doc["trials"]]
        assert len(policies) == 10 and all(t["ended"] == "max_steps" for t in doc["trials"])
        assert relative_error(policies[-1]) < 1e-3, seed
        assert relative_error(policies[0]) < relative_error([-19.0, -7.0, 1.0, 2.0])  # improved from table B.4


def test_bradtke_opt_near_the_optimum_stays_near_it(registry):
    doc = execute(RunSpec(plant="lqr", learner="bradtke-opt", budget=Budget(5, 100), seed=3, stop_on_success=False,
                          learner_params={"initial": "optimal", "perturbation": 0.05}), registry, CMD)
    assert all(t["ended"] == "max_steps" for t in doc["trials"])
    assert relative_error(doc["trials"][-1]["policy"]) < 1e-2


def test_initial_optimal_needs_a_plant_that_knows_its_optimum(registry):
    with pytest.raises(HarnessError, match="initial=optimal needs a plant that knows its U"):
        execute(RunSpec(plant="barto", learner="bradtke-pi", budget=Budget(1, 10),
                        learner_params={"initial": "optimal"}),
                registry, CMD)


def test_on_a_goal_plant_trials_end_at_the_goal(registry):
    doc = execute(RunSpec(plant="lqr", learner="bradtke-pi", budget=Budget(3, 1000), plant_params={"goal_radius": 0.05},
                          learner_params={"noise": 0.01}), registry, CMD)
    assert doc["trials"][0]["ended"] == "goal" and doc["stop_reason"] == "success"
