"""The `partial` regulator (thesis section 8.1.2, incomplete state information): linear in the
current and previous theta and x, no velocities; and the task file that compares learners on it."""

from __future__ import annotations

import math

import numpy as np
import pytest

from poleharness.bench.suite import load
from poleharness.budget import Budget, FlopCounter
from poleharness.engine.run import execute
from poleharness.engine.setup import RunSpec
from poleharness.engine.trajectory import trajectory
from poleharness.errors import HarnessError
from poleharness.learner import REGULATOR_PARAMS, PolicySearchLearner
from poleharness.params import Param
from poleharness.plugins.plants.barto import Barto
from poleharness.regulator import Fixed, Regulator, positions
from poleharness.results import validate

from helpers.paths import ROOT
from helpers.plant_shapes import add, shapes_registry

START = np.array([math.radians(1.0), 0.0, 0.0, 0.0])  # perturbed-barto
#: The table B.4 gains with each velocity replaced by its backward difference over dt = 0.02 s:
#: k_theta theta + k_theta_dot (theta - theta_prev)/dt + k_x x + k_x_dot (x - x_prev)/dt.
DIFFERENCED = np.array([-19.0 - 7.0 / 0.02, 1.0 + 2.0 / 0.02, 7.0 / 0.02, -2.0 / 0.02, 0.0])


class Given(PolicySearchLearner):
    """Proposes the parameters p0..p4 every trial (a test double)."""

    name = "given"
    description = "test double"
    parameters = REGULATOR_PARAMS + tuple(Param(f"p{i}", 0.0, f"parameter {i}") for i in range(5))

    def propose(self) -> np.ndarray:
        return np.array([self.params[f"p{i}"] for i in range(5)])

    def tell(self, params, steps) -> None:
        """Learns nothing."""


@pytest.fixture(scope="module")
def shapes():
    return add(shapes_registry(), "learners", Given)


def given(params) -> dict:
    return {"regulator": "partial", **{f"p{i}": float(v) for i, v in enumerate(params)}}


def test_it_sees_theta_and_x_now_and_a_step_ago():
    reg = Regulator.for_plant("partial", 5, Barto.state_names)
    assert (reg.observed, reg.n_inputs, reg.n_params) == ((0, 2), 4, 5)
    state, previous = np.array([0.01, -0.2, 0.3, 0.1]), np.array([0.02, 5.0, 0.25, -7.0])
    params = np.array([2.0, 3.0, 5.0, 7.0, 0.5])
    assert reg.act(params, state, previous) == 0.5 + 2.0 * 0.01 + 3.0 * 0.3 + 5.0 * 0.02 + 7.0 * 0.25
    velocities = state.copy(), previous.copy()
    velocities[0][[1, 3]] = velocities[1][[1, 3]] = 1e6
    assert reg.act(params, *velocities) == reg.act(params, state, previous)  # blind to velocities


def test_the_first_step_takes_the_start_state_as_the_previous_one():
    reg = Regulator.for_plant("partial", 5, Barto.state_names)
    params = np.array([2.0, 3.0, 5.0, 7.0, 0.5])
    assert reg.act(params, START) == reg.act(params, START, START) == 0.5 + 2.0 * START[0] + 0.0 + 5.0 * START[0] + 0.0
    fixed = Fixed(reg, params, FlopCounter())
    fixed.start_trial(START)
    first = fixed.act(START)
    after = np.array([0.02, 0.1, 0.3, 0.2])
    assert (first, fixed.act(after)) == (reg.act(params, START, START), reg.act(params, after, START))
    fixed.start_trial(START)  # a new trial forgets the last one's state
    assert fixed.act(START) == first


def test_the_difference_regulator_sees_no_motion_at_the_first_step(shapes):
    """theta - theta_prev as the only input: 0 N at the first step (the start state is its own
    previous), then the step's change in theta."""
    spec = RunSpec("barto", "given", Budget(1, 50), seed=0, learner_params=given([100.0, 0, -100.0, 0, 0]))
    s, rows = trajectory(spec, shapes, 3)
    assert rows[0].u == 0.0
    assert rows[1].u == 100.0 * rows[0].state[0] - 100.0 * START[0]
    assert rows[2].u == 100.0 * rows[1].state[0] - 100.0 * rows[0].state[0]


def test_compiled_trial_equals_the_step_by_step_recurrence():
    plant, reg = Barto(), Regulator.for_plant("partial", 5, Barto.state_names)
    params = DIFFERENCED + np.array([3.0, -4.0, 1.0, 2.0, 0.1])
    s, previous, steps = START, START, 0
    while steps < 3000 and not plant.failed(s):
        s, previous, steps = plant.step(s, reg.act(params, s, previous)), s, steps + 1
    assert reg.trial(plant, params, START, 3000) == (steps, bool(plant.failed(s)))


@pytest.mark.parametrize("seed", range(4))
def test_compiled_trials_equal_step_by_step_near_balance(shapes, seed):
    """Regulators near a balancing one, from random starts (seeds 0 and 1 balance all 5000 steps,
    2 and 3 collapse within tens): compiled (`barto`) and step by step (`stepped-barto`, `Fixed`)
    alike, step for step and flop for flop."""
    params = DIFFERENCED * np.random.default_rng(seed).uniform(0.8, 1.1, 5)
    spec = dict(budget=Budget(4, 5000), seed=seed, start="random", learner_params=given(params), stop_on_success=False)
    fast, slow = (execute(RunSpec(plant, "given", **spec), shapes, ["test"]) for plant in ("barto", "stepped-barto"))
    assert [(t["steps"], t["ended"], t["flops"]) for t in fast["trials"]] == [
        (t["steps"], t["ended"], t["flops"]) for t in slow["trials"]]
    assert {t["ended"] for t in fast["trials"]} == ({"max_steps"} if seed < 2 else {"collapse"})


def test_velocities_by_differences_balance_for_half_an_hour():
    """The partial regulator can do the task: table B.4's gains with differenced velocities."""
    partial = Regulator.for_plant("partial", 5, Barto.state_names)
    assert partial.trial(Barto(), DIFFERENCED, START, 90_000) == (90_000, False)


def test_flops_per_step_are_eight_a_length_4_dot_product_and_the_bias(shapes):
    reg = Regulator.for_plant("partial", 5, Barto.state_names)
    assert reg.flops_per_step == (2 * 4 - 1) + 1 == 8
    for plant in ("barto", "stepped-barto"):  # compiled and step by step
        doc = execute(RunSpec(plant, "given", Budget(3, 400), seed=1, learner_params=given(DIFFERENCED)), shapes,
                      ["test"])
        assert doc["metrics"]["flops"] == doc["metrics"]["total_steps"] * 8 == 400 * 8


def test_a_zero_partial_regulators_trials_equal_the_zero_linear_ones(shapes):
    runs = [execute(RunSpec("barto", "given", Budget(2, 1000), seed=0, learner_params={"regulator": kind}), shapes,
                    ["test"])
            for kind in ("partial", "linear")]
    assert [t["ended"] for t in runs[0]["trials"]] == ["collapse", "collapse"]
    assert [t["steps"] for t in runs[0]["trials"]] == [t["steps"] for t in runs[1]["trials"]]


LEARNERS = ["random-search", "powell", "simplex", "simplex-sa", "predictor", "predictor-eb", "cma-es", "bayesopt"]


@pytest.mark.parametrize("learner", LEARNERS)
def test_every_policy_search_learner_searches_it(registry, learner):
    doc = execute(RunSpec("barto", learner, Budget(4, 300), seed=2, learner_params={"regulator": "partial"}),
                  registry, ["test"])
    validate(doc)
    assert doc["learner"]["params"]["regulator"] == "partial" and doc["stop_reason"] != "error"
    assert doc["metrics"]["trials"] >= 1 and all(len(t["policy"]) == 5 for t in doc["trials"])
    assert doc["metrics"]["flops"] >= doc["metrics"]["total_steps"] * 8


def test_a_plant_with_only_velocities_has_nothing_for_it_to_see():
    assert positions(("theta", "theta_dot", "x", "x_dot")) == (0, 2)
    with pytest.raises(HarnessError, match=r"regulator 'partial' sees the state variables that are not velocities "
                                           r"\(names not ending in _dot\), and this plant has none: a_dot, b_dot"):
        Regulator.for_plant("partial", 5, ("a_dot", "b_dot"))


def test_the_task_file_runs_its_learners_on_seeds_apart_from_the_comparisons():
    jobs = load(ROOT / "tasks/control/partial-state.toml")
    assert {j.entry_label for j in jobs} == {"predictor", "simplex-sa block 10", "simplex-sa block 20", "cma-es"}
    assert all(j.spec.learner_params["regulator"] == "partial" and j.spec.start == "perturbed-barto" for j in jobs)
    assert all((j.spec.budget.max_trials, j.spec.budget.max_steps) == (5000, 90_000) for j in jobs)
    for label in {j.entry_label for j in jobs}:  # 100 seeds and 100 held out; the slower predictor 30 and 30
        n = 30 if label == "predictor" else 100
        assert sorted(j.spec.seed for j in jobs if j.entry_label == label) == [*range(1000, 1000 + n),
                                                                                *range(6000, 6000 + n)]
    reported = {j.spec.seed for j in load(ROOT / "tasks/control/policy-search-comparison.toml")}
    assert reported == {*range(2000, 2100), *range(5000, 5100)} and not reported & {j.spec.seed for j in jobs}


def test_first_seed_in_a_task_file(tmp_path, cli):
    suite = tmp_path / "s.toml"
    suite.write_text('kind = "control"\nplant = "barto"\nlearner = "linear"\nseeds = 2\nfirst_seed = 7\n')
    assert [j.spec.seed for j in load(suite)] == [7, 8]
    suite.write_text('kind = "control"\nplant = "barto"\nlearner = "linear"\nfirst_seed = -1\n')
    r = cli("bench", str(suite), "--out", str(tmp_path / "o"), "--jobs", "1")
    assert r.code == 2 and r.err == f"error: {suite}: bad value -1 for key 'first_seed': must be >= 0\n", r.err
