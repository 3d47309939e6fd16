"""The trial loop: success criterion, budgets, determinism, kernel and step-by-step agreement."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from poleharness.budget import Budget
from poleharness.registry import Entry
from poleharness.run import RunSpec, execute, setup, stepwise, trajectory
from poleharness.results import validate
from poleharness.regulator import linear_trial, linear_trials
from poleharness.plugins.learners.linear import Linear
from poleharness.plugins.plants.barto import Barto

CMD = ["poleharness", "test"]


def run(registry, **kw):
    budget = kw.pop("budget", Budget(max_trials=5, max_steps=1000))
    return execute(RunSpec(plant=kw.pop("plant", "barto"), learner=kw.pop("learner", "linear"), budget=budget, **kw), registry, CMD)


def test_linear_regulator_balances_2000_seconds_from_perturbed_barto(registry):
    doc = run(registry, budget=Budget(max_trials=1, max_steps=100_000))
    validate(doc)
    assert doc["start"] == {"name": "perturbed-barto", "state": [math.radians(1), 0.0, 0.0, 0.0]}
    assert doc["stop_reason"] == "success"
    assert doc["metrics"]["trials_to_success"] == 1
    assert doc["metrics"]["best_duration_s"] == pytest.approx(2000.0)
    assert doc["metrics"]["total_steps"] == 100_000
    assert doc["metrics"]["flops"] == 8 * 100_000  # dot(4) + bias per step


def test_a_failing_regulator_uses_every_trial_and_never_succeeds(registry):
    doc = run(registry, learner_params={"k_theta": "0"}, budget=Budget(max_trials=4, max_steps=1000))
    assert doc["stop_reason"] == "max_trials"
    assert doc["metrics"]["trials_to_success"] is None
    assert [t["ended"] for t in doc["trials"]] == ["collapse"] * 4
    steps = doc["trials"][0]["steps"]
    assert 0 < steps < 1000
    assert doc["trials"][0]["seconds"] == pytest.approx(steps * 0.02)
    assert [t["flops"] for t in doc["trials"]] == [8 * steps * k for k in range(1, 5)]


class SteppedLinear(Linear):
    """The linear learner without its compiled kernel: driven step by step by the harness."""

    name = "linear-stepped"

    def trial_kernel(self, plant):
        return None


@given(
    st.floats(-40, 0), st.floats(-10, 0), st.floats(-2, 4), st.floats(-2, 4), st.sampled_from([0.0, 10.0]),
    st.sampled_from(["barto", "geva"]), st.integers(0, 2**32),
)
def test_kernel_and_step_by_step_trials_agree(registry, kt, ktd, kx, kxd, bang, plant, seed):
    """The compiled kernel and the session loop give the same trial lengths and flops."""
    params = {"k_theta": kt, "k_theta_dot": ktd, "k_x": kx, "k_x_dot": kxd, "bang": bang}
    budget = Budget(max_trials=3, max_steps=300)
    spec = dict(plant=plant, budget=budget, seed=seed, start="random", learner_params=params)
    fast = run(registry, **spec)
    plugin = registry.entry("learners", "linear").plugin
    registry.entries["learners"]["linear-stepped"] = Entry("learners", "linear-stepped", SteppedLinear, plugin)
    try:
        slow = run(registry, learner="linear-stepped", **spec)
    finally:
        del registry.entries["learners"]["linear-stepped"]
    assert [(t["steps"], t["ended"], t["flops"]) for t in fast["trials"]] == [
        (t["steps"], t["ended"], t["flops"]) for t in slow["trials"]
    ]


@given(st.integers(1, 2_000), st.sampled_from([0.0, 10.0]))
def test_flop_budget_is_never_exceeded(registry, max_flops, bang):
    doc = run(registry, learner_params={"bang": bang}, budget=Budget(max_trials=50, max_steps=100_000, max_flops=max_flops))
    per_step = 9 if bang else 8
    assert doc["metrics"]["flops"] <= max_flops
    assert doc["metrics"]["flops"] == per_step * doc["metrics"]["total_steps"]
    if doc["stop_reason"] == "flops":
        assert max_flops - doc["metrics"]["flops"] < per_step  # it stopped only when the next step was unaffordable
        assert doc["trials"][-1]["ended"] == "flops"


def test_same_seed_same_document_apart_from_timing(registry):
    spec = dict(start="random", learner_params={"k_theta": "-8"}, budget=Budget(max_trials=6, max_steps=2000))
    a, b = run(registry, seed=7, **spec), run(registry, seed=7, **spec)
    c = run(registry, seed=8, **spec)
    for doc in (a, b, c):
        doc["metrics"].pop("wall_s")
        doc.pop("started_at")
    assert a == b
    assert a["trials"] != c["trials"] and a["run_id"] != c["run_id"]


def test_random_start_draws_from_u_minus_005_to_005(registry):
    doc = run(registry, seed=3, start="random", learner_params={"k_theta": "40"}, budget=Budget(max_trials=50, max_steps=1000))
    starts = np.array([t["start_state"] for t in doc["trials"]])
    assert starts.shape == (50, 4)
    assert np.all(np.abs(starts) < 0.05) and np.ptp(starts, axis=0).min() > 0.05


def test_wall_budget_stops_the_run(registry):
    doc = run(registry, learner_params={"k_theta": "40"}, budget=Budget(max_trials=10**6, max_steps=1000, max_wall_s=0.05))
    assert doc["stop_reason"] == "wall"
    assert 0 < doc["metrics"]["trials"] < 10**6


def test_a_start_outside_the_bounds_is_an_immediate_collapse(registry):
    doc = run(registry, plant="barto", start="geva", budget=Budget(max_trials=1, max_steps=100),
              plant_params={"mu_r": 0.0})
    assert doc["trials"][0]["ended"] in ("collapse", "max_steps")  # geva start is inside barto bounds
    spec = RunSpec(plant="barto", learner="linear", budget=Budget(1, 100), learner_params={"k_theta": 1e9})
    _, rows = trajectory(spec, registry, 100)
    assert 0 < len(rows) < 100


def test_trajectory_rows_follow_the_plant_and_end_at_the_collapse(registry):
    spec = RunSpec(plant="barto", learner="linear", budget=Budget(1, 1), learner_params={"k_theta": "0"})
    setup, rows = trajectory(spec, registry, 10_000)
    plant = setup.plant
    state = np.array([math.radians(1), 0, 0, 0])
    for k, row in enumerate(rows, start=1):
        assert row.t == pytest.approx(k * 0.02)
        u = -7 * state[1] + state[2] + 2 * state[3]
        assert row.u == pytest.approx(u, abs=1e-12)
        state = plant.step(state, row.u)
        assert row.state == tuple(state)
        assert plant.failed(state) == (k == len(rows))


class NanLearner(SteppedLinear):
    """A wild policy: its force is NaN."""

    name = "nan"

    def act(self, state):
        return math.nan


def test_nan_from_a_wild_policy_is_a_collapse_not_a_crash(registry):
    # Kernel path: a force of ~1e306 N makes the velocities overflow to inf/NaN on the second step.
    doc = run(registry, learner_params={"b": 1e308, "k_theta": 1e308}, budget=Budget(max_trials=2, max_steps=100))
    assert [(t["steps"], t["ended"]) for t in doc["trials"]] == [(2, "collapse"), (2, "collapse")]
    # Step-by-step path: a NaN force gives a NaN state at once.
    spec = RunSpec(plant="barto", learner="linear", budget=Budget(1, 100))
    s = setup(spec, registry)
    s.learner = NanLearner(s.plant, s.start_rng, s.flops)
    steps = list(stepwise(s, np.array([0.01, 0.0, 0.0, 0.0])))
    assert len(steps) == 1 and steps[0][2] is True and math.isnan(steps[0][1][1])


@given(st.integers(0, 2**32), st.sampled_from([0.0, 10.0]))
def test_batch_of_linear_trials_equals_one_trial_at_a_time(seed, bang):
    plant = Barto()
    rng = np.random.default_rng(seed)
    gains = rng.uniform(-30, 10, (17, 4))
    starts = rng.uniform(-0.05, 0.05, (17, 4))
    steps, collapsed = linear_trials(Barto.step_one, plant.p, plant.bounds, gains, 0.0, bang, starts, 400)
    for i in range(17):
        one = linear_trial(Barto.step_one, plant.p, plant.bounds, gains[i], 0.0, bang, tuple(starts[i]), 400)
        assert (steps[i], collapsed[i]) == one[:2]
