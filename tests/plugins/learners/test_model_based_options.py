"""model-based's options: the gp and network dynamics models (dynamics_models), policy search
inside the model (model_search), the force limit, and the `policy` parameter's errors."""

from __future__ import annotations

import numpy as np
import pytest

from poleharness.budget import Budget, FlopCounter
from poleharness.engine.run import execute
from poleharness.engine.setup import RunSpec, setup
from poleharness.nn.network import Network
from poleharness.plugins.learners import dynamics_models as dm
from poleharness.plugins.learners.model_search import compiled_rollout, search_in_model
from poleharness.plugins.plants.lqr import barto_linearisation

CMD = ["poleharness", "test"]


def transitions(rng, step, rows=300, scale=0.1):
    """Random states and forces and the next states under `step(x, u)`."""
    x = rng.normal(0.0, scale, (rows, 4))
    u = rng.normal(0.0, 1.0, rows)
    return x, u, np.array([step(xi, ui) for xi, ui in zip(x, u, strict=True)])


def fd_linearisation(model, eps=1e-4):
    """Central differences of `predict` at x = 0, u = 0: (A, B)."""
    cols = []
    for j in range(5):
        z = np.zeros(5)
        z[j] = eps
        cols.append((model.predict(z[:4], z[4]) - model.predict(-z[:4], -z[4])) / (2 * eps))
    J = np.column_stack(cols)
    return J[:, :4], J[:, 4:]


@pytest.fixture(scope="module")
def barto_ab():
    return barto_linearisation()


def test_gp_fits_a_noisy_linear_system_to_its_noise(barto_ab):
    A, B = barto_ab
    rng = np.random.default_rng(1)
    noise = 1e-4
    x, u, nxt = transitions(rng, lambda x, u: A @ x + B[:, 0] * u, rows=100)
    nxt = nxt + rng.normal(0.0, noise, nxt.shape)
    model = dm.fit_gp(x, u, nxt, 1e10, 100, 50, FlopCounter())
    xt, ut, want = transitions(np.random.default_rng(2), lambda x, u: A @ x + B[:, 0] * u, rows=50)
    got = np.array([model.predict(a, b) for a, b in zip(xt, ut, strict=True)])
    assert np.sqrt(np.mean((got - want) ** 2)) < 2 * noise  # the mean is no worse than the noise


def test_gp_learns_what_the_affine_mean_misses_and_its_linearisation_is_exact():
    """x' = x + 0.1 sin(5 x) + 0.05 u: the affine fit over x ~ N(0, 0.3) flattens the slope at 0
    (1.5 of the sine's at 0), the GP recovers it; its gradient is the FD derivative of predict."""
    def step(x, u):
        return x + 0.1 * np.sin(5 * x) + 0.05 * u
    x, u, nxt = transitions(np.random.default_rng(3), step, rows=150, scale=0.3)
    flops = FlopCounter()
    model = dm.fit_gp(x, u, nxt, 1e10, 150, 50, flops)
    A_true = np.eye(4) * 1.5
    A_lin, _ = model.mean.linearisation()
    A_gp, B_gp = model.linearisation()
    assert np.abs(A_gp - A_true).max() < 0.5 * np.abs(A_lin - A_true).max()
    fa, fb = fd_linearisation(model)
    assert np.allclose(A_gp, fa, atol=1e-6) and np.allclose(B_gp, fb, atol=1e-6)
    assert flops.spent >= 4 * dm.gp_evaluation_flops(150, 5)  # at least one likelihood evaluation per output


def test_gp_of_an_exactly_affine_plant_equals_the_affine_model(barto_ab):
    A, B = barto_ab
    x, u, nxt = transitions(np.random.default_rng(4), lambda x, u: A @ x + B[:, 0] * u + 0.01)
    model = dm.fit_gp(x, u, nxt, 1e10, 200, 50, FlopCounter())
    assert not model.weights.any()
    assert np.allclose(model.mean.A, A, atol=1e-10) and np.allclose(model.mean.c, 0.01, atol=1e-10)


def test_network_fits_a_linear_system(registry, barto_ab):
    A, B = barto_ab
    x, u, nxt = transitions(np.random.default_rng(5), lambda x, u: A @ x + B[:, 0] * u)
    net = Network(5, 3, 4, "tanh", "linear", "full")
    w0 = net.initial_weights(np.random.default_rng(6))
    model = dm.fit_network(x, u, nxt, net, w0, registry.get("optimizers", "scg")(), 2000, 300, 0.0, FlopCounter())
    xt, ut, want = transitions(np.random.default_rng(7), lambda x, u: A @ x + B[:, 0] * u, rows=50)
    got = np.array([model.predict(a, b) for a, b in zip(xt, ut, strict=True)])
    assert np.abs(got - want).max() < 1e-4 * np.abs(want - xt).max()  # of the change of state
    NA, NB = model.linearisation()
    assert np.abs(NA - A).max() < 1e-4 and np.abs(NB - B).max() < 1e-4
    fa, fb = fd_linearisation(model)
    assert np.allclose(NA, fa, atol=1e-7) and np.allclose(NB, fb, atol=1e-7)
    # the compiled step is the network's forward pass
    z = (np.append(xt[0], ut[0]) - model.z_mean) / model.z_sd
    assert np.allclose(model.predict(xt[0], ut[0]),
                       xt[0] + model.t_mean + model.t_sd * net.forward(model.w, z[None, :]).o[0], rtol=0, atol=1e-14)


def test_subset_is_evenly_spaced_and_keeps_the_newest():
    assert list(dm.subset(5, 10)) == [0, 1, 2, 3, 4]
    picked = dm.subset(1000, 11)
    assert len(picked) == 11 and picked[-1] == 999 and picked[0] == 0 and set(np.diff(picked)) <= {99, 100}


def test_policy_search_in_the_model_returns_a_regulator_that_stabilises_it(registry, barto_ab):
    A, B = barto_ab
    model = dm.LinearModel(A, B, np.zeros(4))
    s = setup(RunSpec(plant="barto", learner="cma-es", budget=Budget(1, 10), seed=10003), registry)
    bounds = s.plant.bounds
    flops = FlopCounter()
    x0 = np.array([np.radians(1.0), 0.0, 0.0, 0.0])
    found = search_in_model(s.learner, model, x0, bounds, 3000, 2000, 0.0, flops)
    assert found.reached and found.steps == 3000 and 1 <= found.evaluations <= 2000
    k = found.params[:4]
    assert np.abs(np.linalg.eigvals(A + np.outer(B[:, 0], k))).max() < 1.0
    step, p = model.kernel
    assert compiled_rollout(step, p, k, float(found.params[4]), x0, bounds, 3000, 0.0) == 3000
    assert flops.spent >= 3000 * (s.learner.regulator.flops_per_step + model.step_flops)


def run(registry, **params):
    return execute(RunSpec(plant="barto", learner="model-based", budget=Budget(4, 3000), seed=10011,
                           stop_on_success=False, learner_params=params), registry, CMD)


@pytest.mark.parametrize("params", [{"policy": "search:cma-es"},
                                    {"model": "gp", "gp_points": 60}, {"model": "network", "net_iterations": 50}])
def test_options_are_deterministic_by_seed_and_regulate(registry, params):
    one, two = run(registry, **params), run(registry, **params)
    def key(d):
        return [(t["steps"], t["flops"], t.get("policy")) for t in d["trials"]]
    assert key(one) == key(two)
    assert "policy" not in one["trials"][0] and "policy" in one["trials"][-1]
    assert one["trials"][-1]["ended"] == "max_steps"


def test_force_limit_clips_every_command(registry):
    s = setup(RunSpec(plant="barto", learner="model-based", budget=Budget(1, 10), seed=1,
                      learner_params={"force_limit": 0.5, "explore_sd": 100.0}), registry)
    s.learner.start_trial(np.zeros(4))
    forces = [s.learner.act(np.zeros(4)) for _ in range(50)]
    assert max(map(abs, forces)) == 0.5


@pytest.mark.parametrize("policy,says", [
    ("search:cma-ess",
     "error: parameter 'policy' of learner 'model-based': unknown learner 'cma-ess' (did you mean 'cma-es'"),
    ("lqrr",
     "error: parameter 'policy' of learner 'model-based': 'lqrr' is neither 'lqr' nor 'search:NAME' with NAME a "
             "policy-search learner (did you mean 'lqr'"),
    ("search:watkins-q",
     "error: parameter 'policy' of learner 'model-based': learner 'watkins-q' is not a policy-search "
                         "learner; choose search:"),
])
def test_a_bad_policy_is_one_line_exit_2(cli, policy, says):
    r = cli("run", "--learner", "model-based", "--plant", "barto", "--param", f"policy={policy}")
    assert r.code == 2 and "Traceback" not in r.err
    assert r.err.strip().startswith(says) and "\n" not in r.err.strip()
