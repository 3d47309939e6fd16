"""Policy-search runs in the trial loop: fixed regulators, NaN forces, stopping, records."""

from __future__ import annotations

import math

import numpy as np
import pytest

from poleharness.budget import Budget
from poleharness.learner import REGULATOR_PARAMS, PolicySearchLearner
from poleharness.params import Param
from poleharness.registry import Entry
from poleharness.regulator import Regulator
from poleharness.results import validate
from poleharness.run import RunSpec, execute
from poleharness.plugins.plants.barto import Barto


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


def test_mlp_regulator_matches_its_network(with_fixed):
    reg = Regulator("mlp", hidden=3)
    params = np.random.default_rng(0).normal(size=reg.n_params)
    state = np.array([0.01, -0.2, 0.3, 0.1])
    assert reg.act(params, state) == pytest.approx(float(reg.network.forward(params, state[None, :]).o[0, 0]), rel=1e-12)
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
    assert len(doc["trials"][0]["policy"]) == reg.n_params and doc["metrics"]["flops"] == doc["metrics"]["total_steps"] * reg.flops_per_step


def test_flop_budget_caps_policy_trials(with_fixed):
    doc = run(with_fixed, budget=Budget(5, 100_000, max_flops=4000))
    assert doc["stop_reason"] == "flops" and doc["metrics"]["flops"] <= 4000
    assert doc["trials"][0]["steps"] == 500
