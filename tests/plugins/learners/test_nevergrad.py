"""The `nevergrad` learner (NGOpt, ask/tell): a pure function of its seed, the process's global
generators untouched, its budget and flop charges as documented."""

from __future__ import annotations

import random
import sys

import numpy as np
import pytest

from poleharness.budget import Budget
from poleharness.engine.run import execute
from poleharness.engine.setup import RunSpec, setup
from poleharness.errors import HarnessError

LINEAR_FLOPS_PER_STEP = 8  # the linear regulator's per-step charge (4 products, 4 sums)


def _run(registry, seed, trials=6, **params):
    spec = RunSpec(plant="barto", learner="nevergrad", budget=Budget(trials, 2000), seed=seed,
                   start="perturbed-barto", learner_params={"budget": trials, **params})
    return execute(spec, registry, ["test"])


def test_a_run_is_a_pure_function_of_its_seed_and_leaves_global_generators_alone(registry):
    np.random.seed(123)
    random.seed(456)
    legacy, python = np.random.get_state(), random.getstate()
    first = _run(registry, seed=7)
    assert np.random.get_state()[1].tolist() == legacy[1].tolist() and random.getstate() == python
    second = _run(registry, seed=7)
    other = _run(registry, seed=8)
    trials = [(t["policy"], t["steps"], t["ended"]) for t in first["trials"]]
    assert trials == [(t["policy"], t["steps"], t["ended"]) for t in second["trials"]]
    assert trials[0][0] == [0.0] * 5  # NGOpt's small-budget choice begins at the parametrization's init, p = 0
    assert [p for p, _, _ in trials] != [t["policy"] for t in other["trials"]]
    assert len(trials) == 6 and all(len(p) == 5 and np.all(np.isfinite(p)) for p, _, _ in trials)
    assert len({tuple(p) for p, _, _ in trials}) == 6  # a search, not one point repeated
    # flops: the regulator's per step, plus the learner's own n per proposal and 1 per tell
    steps = sum(s for _, s, _ in trials)
    assert first["metrics"]["flops"] == LINEAR_FLOPS_PER_STEP * steps + 6 * (5 + 1)
    assert first["learner"]["params"] == {"regulator": "linear", "hidden": 5, "budget": 6, "sigma": 10.0,
                                          "optimizer": "NGOpt", "max_abs": 1e6}


def test_the_budget_is_what_ngopt_plans_for_and_ends_the_run(registry):
    doc = _run(registry, seed=1, trials=10, budget=4)
    assert doc["stop_reason"] == "converged" and len(doc["trials"]) == 4
    s = setup(RunSpec(plant="barto", learner="nevergrad", budget=Budget(5000, 90_000)), registry)
    s.learner.propose()
    assert s.learner.algorithm == "CMA"  # nevergrad 1.0.12's choice for 5 parameters and 5000 trials
    s = setup(RunSpec(plant="barto", learner="nevergrad", budget=Budget(5, 100),
                      learner_params={"optimizer": "TwoPointsDE"}), registry)
    assert s.learner.algorithm == "TwoPointsDE"


def test_bad_optimizer_and_missing_nevergrad_are_one_line(registry, monkeypatch):
    with pytest.raises(HarnessError, match=r"unknown nevergrad optimizer 'CMAA' \(did you mean 'CMA'"):
        setup(RunSpec(plant="barto", learner="nevergrad", budget=Budget(5, 100), learner_params={"optimizer": "CMAA"}),
              registry)
    monkeypatch.setitem(sys.modules, "nevergrad", None)
    with pytest.raises(HarnessError, match=r"needs the nevergrad package: pip install 'poleharness\[nevergrad\]'"):
        setup(RunSpec(plant="barto", learner="nevergrad", budget=Budget(5, 100)), registry)
