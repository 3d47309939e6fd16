"""Policy-search runs in the trial loop: fixed regulators, NaN forces, stopping, records."""

from __future__ import annotations

import math

import numpy as np
import pytest

from poleharness.budget import Budget
from poleharness.engine.run import execute
from poleharness.engine.setup import RunSpec
from poleharness.learner import REGULATOR_PARAMS, PolicySearchLearner
from poleharness.params import Param
from poleharness.plugins.plants.barto import Barto
from poleharness.registry.entries import Entry
from poleharness.regulator import Regulator
from poleharness.results import validate


class Fixed(PolicySearchLearner):
    """Proposes the same parameters every trial (a test double)."""

    name = "fixed"
    description = "test double"
    parameters = REGULATOR_PARAMS + (Param("gain", -19.0, "theta gain"), Param("scale", 1.0, "all gains times this"))
    told: list

    def propose(self) -> np.ndarray:
        if self.regulator.kind == "mlp":
            return np.full(self.n_params, self.params["scale"])
        return self.params["scale"] * np.array([self.params["gain"], -7.0, 1.0, 2.0, 0.0])

    def tell(self, params, steps) -> None:
        self.told = getattr(self, "told", []) + [steps]


@pytest.fixture
def with_fixed(registry):
    plugin = registry.entry("learners", "linear").plugin
    registry.entries["learners"]["fixed"] = Entry("learners", "fixed", Fixed, plugin)
    yield registry
    del registry.entries["learners"]["fixed"]


def run(registry, **kw):
    budget = kw.pop("budget", Budget(5, 1000))
    return execute(RunSpec("barto", "fixed", budget, **kw), registry, ["test"])


def test_policy_trials_record_their_parameters_and_stop_at_success(with_fixed):
    doc = run(with_fixed)
    validate(doc)
    assert doc["start"]["name"] == "perturbed-barto"
    assert doc["stop_reason"] == "success" and doc["metrics"]["trials_to_success"] == 1
    assert doc["trials"][0]["policy"] == [-19.0, -7.0, 1.0, 2.0, 0.0]
    assert doc["metrics"]["flops"] == 1000 * 8


def test_keep_going_uses_every_trial(with_fixed):
    doc = run(with_fixed, stop_on_success=False)
    assert doc["stop_reason"] == "max_trials" and doc["metrics"]["trials"] == 5
    assert doc["metrics"]["trials_to_success"] == 1 and doc["budget"]["stop_on_success"] is False


@pytest.mark.parametrize("scale", [1e300, 1e306, -1e306])
def test_a_regulator_whose_force_overflows_collapses_at_that_step(with_fixed, scale):
    doc = run(with_fixed, learner_params={"scale": scale}, budget=Budget(2, 1000))
    assert [t["ended"] for t in doc["trials"]] == ["collapse", "collapse"]
    assert all(1 <= t["steps"] <= 3 for t in doc["trials"])
    validate(doc)


def test_mlp_regulator_equals_its_network(with_fixed):
    reg = Regulator("mlp", hidden=3)
    params = np.random.default_rng(0).normal(size=reg.n_params)
    state = np.array([0.01, -0.2, 0.3, 0.1])
    assert reg.act(params, state) == pytest.approx(float(reg.network.forward(params, state[None, :]).o[0, 0]),
                                                   rel=1e-12)
    plant = Barto()
    steps, collapsed = reg.trial(plant, params, np.array([math.radians(1), 0, 0, 0]), 500)
    s, expected = np.array([math.radians(1), 0, 0, 0]), 0
    while expected < 500:
        s = plant.step(s, reg.act(params, s))
        expected += 1
        if plant.failed(s):
            break
    assert (steps, collapsed) == (expected, plant.failed(s))
    doc = run(with_fixed, learner_params={"regulator": "mlp", "hidden": 3, "scale": 0.1}, budget=Budget(1, 300))
    assert len(doc["trials"][0]["policy"]) == reg.n_params
    assert doc["metrics"]["flops"] == doc["metrics"]["total_steps"] * reg.flops_per_step


def test_flop_budget_caps_policy_trials(with_fixed):
    doc = run(with_fixed, budget=Budget(5, 100_000, max_flops=4000))
    assert doc["stop_reason"] == "flops" and doc["metrics"]["flops"] <= 4000
    assert doc["trials"][0]["steps"] == 500


# --- The regulator step by step (thesis section 8.2) and trajectory ---

from hypothesis import given  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from poleharness.engine.trajectory import trajectory  # noqa: E402

from helpers.plant_shapes import add  # noqa: E402


class Drawn(PolicySearchLearner):
    """Proposes regulators drawn from N(0, scale^2) with its own generator (a test double)."""

    name = "drawn"
    description = "test double"
    parameters = REGULATOR_PARAMS + (Param("scale", 10.0, "standard deviation of the draws"),)

    def propose(self) -> np.ndarray:
        return self.rng.normal(0.0, self.params["scale"], self.n_params)

    def tell(self, params, steps) -> None:
        self.flops.charge(1)


@pytest.fixture(scope="module")
def shapes():
    from helpers.plant_shapes import shapes_registry

    return add(shapes_registry(), "learners", Drawn, Fixed)


@given(st.integers(0, 2**32),
       st.sampled_from([("linear", 5, 10.0), ("linear", 5, 30.0), ("mlp", 1, 1.0), ("mlp", 3, 2.0),
                                               ("partial", 5, 10.0), ("partial", 5, 300.0)]),
       st.one_of(st.none(), st.integers(1, 20_000)), st.sampled_from(["perturbed-barto", "random"]))
def test_compiled_regulator_trials_equal_step_by_step(shapes, seed, regulator, max_flops, start):
    """`Regulator.act` through the session gives the compiled trial's steps, endings and flops
    for random regulators (the same plant, the same arithmetic, the same flop charge)."""
    kind, hidden, scale = regulator
    spec = dict(budget=Budget(8, 400, max_flops=max_flops), seed=seed, start=start,
                learner_params={"regulator": kind, "hidden": hidden, "scale": scale})
    fast = execute(RunSpec("barto", "drawn", **spec), shapes, ["test"])
    slow = execute(RunSpec("stepped-barto", "drawn", **spec), shapes, ["test"])
    assert [(t["steps"], t["ended"], t["flops"], t["policy"]) for t in fast["trials"]] == [
        (t["steps"], t["ended"], t["flops"], t["policy"]) for t in slow["trials"]]
    assert (fast["stop_reason"], fast["metrics"]["flops"]) == (slow["stop_reason"], slow["metrics"]["flops"])


def test_act_equals_one_step_of_the_compiled_trial():
    plant, reg = Barto(), Regulator("linear")
    params = np.array([-19.0, -7.0, 1.0, 2.0, 0.5])
    state = np.array([0.01, -0.2, 0.3, 0.1])
    assert reg.act(params, state) == 0.5 + -19.0 * 0.01 + 7.0 * 0.2 + 0.3 + 2.0 * 0.1  # the order of linear_force
    fixed = Regulator("mlp", hidden=2)
    p = np.random.default_rng(1).normal(size=fixed.n_params)
    s, steps = (math.radians(1), 0.0, 0.0, 0.0), 0
    while steps < 300 and not plant.failed(s):
        s, steps = tuple(plant.step(np.array(s), fixed.act(p, np.array(s)))), steps + 1
    assert fixed.trial(plant, p, np.array([math.radians(1), 0, 0, 0]), 300) == (steps, bool(plant.failed(s)))


@pytest.mark.parametrize("learner", ["cma-es", "random-search", "simplex", "powell", "predictor", "drawn"])
def test_trajectory_records_the_first_proposed_regulator_step_by_step(shapes, learner):
    """`trajectory` with a policy-search learner: one trial of its first proposal, the trial a
    run of the same seed runs first."""
    budget = Budget(1, 2000)
    s, rows = trajectory(RunSpec("barto", learner, budget, seed=3), shapes, 2000)
    doc = execute(RunSpec("barto", learner, budget, seed=3), shapes, ["test"])
    first = doc["trials"][0]
    assert len(rows) == first["steps"] > 0 and s.start_name == "perturbed-barto"
    params = np.array(first["policy"])
    state = np.array(doc["start"]["state"])
    for row in rows:
        assert row.u == s.learner.regulator.act(params, state)
        state = np.array(row.state)


def test_trajectory_cli_with_a_policy_search_learner(cli, tmp_path):
    out = tmp_path / "traj.csv"
    r = cli("trajectory", "--plant", "barto", "--learner", "cma-es", "--steps", "500", "--out", str(out), "--json")
    assert r.code == 0, r.err
    info = r.json()
    lines = out.read_text().splitlines()
    assert lines[0] == "t,theta,theta_dot,x,x_dot,u" and len(lines) - 1 == info["rows"] > 0
    assert "first proposed regulator" in " ".join(cli("trajectory", "--help").out.split())


@pytest.mark.parametrize("plant", ["live-barto", "py-barto"])
def test_policy_search_on_a_plant_without_a_compiled_step(shapes, plant):
    doc = execute(RunSpec(plant, "fixed", Budget(2, 1000)), shapes, ["test"])
    assert doc["stop_reason"] == "success" and doc["trials"][0]["steps"] == 1000
    assert doc["metrics"]["flops"] == 1000 * 8


class Misshapen(Fixed):
    name = "misshapen"

    def propose(self) -> np.ndarray:
        return np.zeros(3)


def test_a_proposal_of_the_wrong_shape_is_the_learners_error(shapes):
    add(shapes, "learners", Misshapen)
    doc = execute(RunSpec("barto", "misshapen", Budget(2, 100)), shapes, ["test"])
    validate(doc)
    assert doc["stop_reason"] == "error" and doc["trials"] == [
        {"trial": 1, "steps": 0, "seconds": 0.0, "flops": 0, "ended": "error", "start_state": doc["start"]["state"]}]
    assert doc["error"]["kind"] == "learner" and doc["error"]["entry"] == "misshapen"
    assert doc["error"]["message"] == "propose() returned shape (3,), not (5,)"
