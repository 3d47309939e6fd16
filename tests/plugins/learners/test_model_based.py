"""model-based: least-squares models of all transitions, LQR on the model, exploring when no
regulator can be derived; compiled and step-by-step trials agree."""

from __future__ import annotations

import numpy as np
import pytest

from poleharness.budget import Budget
from poleharness.engine.run import execute
from poleharness.engine.setup import RunSpec, setup
from poleharness.plugins.plants.barto import Barto, cartpole_step
from poleharness.results import validate

from helpers.registries import added

CMD = ["poleharness", "test"]


class PlainBarto(Barto):
    """barto with a plain-Python step: every trial runs step by step."""

    name = "plain-barto"
    step_one = cartpole_step.py_func
    step_rows = None


#: `run`'s budget unless a test gives its own.
RUN_BUDGET = Budget(20, 90_000)


def run(registry, budget=RUN_BUDGET, **kw):
    doc = execute(RunSpec(learner="model-based", budget=budget, **{"plant": "barto", **kw}), registry, CMD)
    validate(doc)
    return doc


@pytest.mark.parametrize("friction", ["thesis", "florian"])
def test_balances_1800_s_within_five_trials_on_tuning_seeds(registry, friction):
    """Seeds 10000-10004 (not the reported 0-29): the first trial explores, then LQR on the model."""
    for seed in range(10000, 10005):
        doc = run(registry, seed=seed, plant_params={"friction": friction})
        assert doc["stop_reason"] == "success" and doc["metrics"]["trials_to_success"] <= 5, seed
        assert "policy" not in doc["trials"][0] and all("policy" in t for t in doc["trials"][1:])
        assert doc["trials"][-1]["steps"] == 90_000


def test_compiled_trials_equal_step_by_step(registry):
    spec = dict(budget=Budget(6, 3000), seed=10007, stop_on_success=False)
    with added(registry, ("plants", PlainBarto)):
        fast, slow = run(registry, **spec), run(registry, plant="plain-barto", **spec)
    def key(d):
        return [(t["steps"], t["ended"], t["flops"], t.get("policy")) for t in d["trials"]]
    assert key(fast) == key(slow)
    assert [t["ended"] for t in fast["trials"]][-1] == "max_steps"


def test_an_ill_conditioned_fit_explores_again_and_says_why(registry):
    doc = run(registry, budget=Budget(4, 1000), seed=10001, learner_params={"max_condition": 1.0})
    assert all("policy" not in t for t in doc["trials"]) and doc["stop_reason"] == "max_trials"
    s = setup(RunSpec(plant="barto", learner="model-based", budget=Budget(2, 100),
                      learner_params={"max_condition": 1.0}),
              registry)
    learner = s.learner
    learner.start_trial(np.zeros(4))
    for _ in range(30):
        learner.act(np.zeros(4))
        learner.learn(0.0, np.zeros(4), False)  # every state the same: a rank-deficient design
    learner.start_trial(np.zeros(4))
    assert learner.U is None and learner.reasons[-1].startswith("ill-conditioned fit: condition number")


def test_too_few_transitions_explore_again(registry):
    doc = run(registry, budget=Budget(3, 1000), seed=10002, learner_params={"min_transitions": 10**6})
    assert all("policy" not in t for t in doc["trials"])


def test_on_lqr_the_fit_recovers_the_plant_and_regulates_it(registry):
    s = setup(RunSpec(plant="lqr", learner="model-based", budget=Budget(1, 100)), registry)
    plant, learner = s.plant, s.learner
    learner.start_trial(np.full(4, 0.05))
    x = np.full(4, 0.05)
    for _ in range(40):
        u = learner.act(x)
        x = plant.step(x, u)
        learner.learn(0.0, x, False)
    learner.start_trial(x)
    A, B, c = learner.model.A, learner.model.B, learner.model.c
    assert np.allclose(A, plant.A, atol=1e-9) and np.allclose(B, plant.B, atol=1e-9) and np.allclose(c, 0, atol=1e-9)
    doc = execute(RunSpec(plant="lqr", learner="model-based", budget=Budget(5, 2000), seed=3), registry, CMD)
    assert doc["stop_reason"] == "success" and "return" in doc["trials"][0]
