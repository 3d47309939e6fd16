"""Goal-reaching trials and per-step rewards: outcomes goal / collapse / timeout, returns, and the
compiled and step-by-step paths agreeing on them."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numba import njit

from poleharness.budget import Budget
from poleharness.engine.run import execute
from poleharness.engine.setup import RunSpec
from poleharness.plant import never_goal, survival_reward
from poleharness.plugins.learners.linear import Linear
from poleharness.plugins.plants.barto import Barto, cartpole_step
from poleharness.results import validate

from helpers.registries import added

CMD = ["poleharness", "test"]


@njit(cache=True)
def _near_upright(state, p):
    """Goal: |theta| < 0.2 degree and |theta_dot| < 0.01 rad/s."""
    return abs(state[0]) < 0.0035 and abs(state[1]) < 0.01


@njit(cache=True)
def _angle_cost(state, u, following, collapsed, p):
    return -(following[0] * following[0]) - 0.001 * u * u


class GoalPole(Barto):
    """Barto's cart-pole with a goal (nearly upright and still) and a quadratic reward."""

    name = "goal-pole"
    goal_one = _near_upright
    reward_one = _angle_cost


class SlowGoalPole(GoalPole):
    """The same plant with a plain-Python step: every trial runs step by step."""

    name = "slow-goal-pole"
    step_one = cartpole_step.py_func
    step_rows = None


class RewardPole(Barto):
    """A survival plant (no goal) that reports its own reward."""

    name = "reward-pole"
    reward_one = _angle_cost


class SteppedLinear(Linear):
    name = "linear-stepped"

    def trial_kernel(self, plant):
        return None


@pytest.fixture(scope="module")
def goals(registry):
    with added(registry, ("plants", GoalPole), ("plants", SlowGoalPole), ("plants", RewardPole),
               ("learners", SteppedLinear)) as r:
        yield r


#: `run`'s budget unless a test gives its own.
RUN_BUDGET = Budget(max_trials=3, max_steps=500)


def run(registry, plant, learner="linear", budget=RUN_BUDGET, **kw):
    doc = execute(RunSpec(plant=plant, learner=learner, budget=budget, **kw), registry, CMD)
    validate(doc)
    return doc


def outline(doc):
    return [(t["steps"], t["ended"], t["flops"], t.get("return")) for t in doc["trials"]]


def test_a_survival_plant_declares_no_goal_and_the_default_reward():
    plant = Barto()
    assert not plant.has_goal and not plant.rewards
    assert plant.goal_fn is never_goal and plant.reward_fn is survival_reward
    assert plant.reward((0.0,) * 4, 1.0, (0.0,) * 4, True) == -1.0
    assert plant.reward((0.0,) * 4, 1.0, (0.0,) * 4, False) == 0.0


def test_a_survival_plants_document_has_no_return_and_lasting_max_steps_is_success(registry):
    doc = run(registry, "barto", budget=Budget(max_trials=2, max_steps=300))
    assert [t["ended"] for t in doc["trials"]] == ["max_steps"]
    assert doc["stop_reason"] == "success" and doc["metrics"]["trials_to_success"] == 1
    assert "return" not in doc["trials"][0] and "best_return" not in doc["metrics"]


def test_reaching_the_goal_ends_the_trial_as_a_success(goals):
    # table B.4's regulator brings the pole from 1 degree to nearly upright within a few seconds
    doc = run(goals, "goal-pole")
    trial = doc["trials"][0]
    assert trial["ended"] == "goal" and 0 < trial["steps"] < 500
    assert doc["stop_reason"] == "success" and doc["metrics"]["trials_to_success"] == 1
    assert trial["return"] < 0 and doc["metrics"]["best_return"] == trial["return"]


def test_lasting_max_steps_on_a_goal_plant_is_a_timeout_a_failure(goals):
    doc = run(goals, "goal-pole", budget=Budget(max_trials=3, max_steps=20))  # too short to settle
    assert [t["ended"] for t in doc["trials"]] == ["timeout"] * 3
    assert [t["steps"] for t in doc["trials"]] == [20] * 3
    assert doc["stop_reason"] == "max_trials" and doc["metrics"]["trials_to_success"] is None


def test_a_start_at_the_goal_is_a_success_of_no_steps(goals):
    doc = run(goals, "goal-pole", start="barto")  # all zeros: already upright and still
    assert [(t["steps"], t["ended"], t["return"]) for t in doc["trials"]] == [(0, "goal", 0.0)]
    slow = run(goals, "slow-goal-pole", start="barto")
    assert outline(slow) == outline(doc)


def test_a_collapse_on_a_goal_plant_is_a_collapse_with_its_return(goals):
    doc = run(goals, "goal-pole", learner_params={"k_theta": 0.0})
    assert [t["ended"] for t in doc["trials"]] == ["collapse"] * 3
    assert all(math.isfinite(t["return"]) and t["return"] < 0 for t in doc["trials"])


def test_the_return_is_the_sum_of_the_plants_rewards_and_learners_receive_them(goals):
    seen = []

    class Recording(SteppedLinear):
        name = "recording"

        def learn(self, reward, next_state, failed):
            seen.append(reward)

    with added(goals, ("learners", Recording)):
        doc = run(goals, "reward-pole", learner="recording", budget=Budget(max_trials=1, max_steps=50))
    assert doc["trials"][0]["ended"] == "max_steps"  # no goal: a survival plant's success
    assert len(seen) == 50 and all(r < 0 for r in seen)
    assert doc["trials"][0]["return"] == sum(seen)  # summed in the same order, to the last bit


@settings(max_examples=15)
@given(st.floats(-40, -5), st.floats(-10, 0), st.floats(-1, 3), st.floats(-1, 3), st.integers(0, 2**32),
       st.sampled_from(["goal-pole", "reward-pole"]))
def test_online_kernel_fallback_equals_step_by_step(goals, kt, ktd, kx, kxd, seed, plant):
    """`linear`'s kernel knows no goals, so on these plants it runs step by step like the
    kernel-less learner; both agree with the plain-Python plant."""
    params = {"k_theta": kt, "k_theta_dot": ktd, "k_x": kx, "k_x_dot": kxd}
    spec = dict(budget=Budget(max_trials=3, max_steps=300), seed=seed, start="random", learner_params=params)
    fast = run(goals, plant, **spec)
    assert outline(fast) == outline(run(goals, plant, learner="linear-stepped", **spec))
    if plant == "goal-pole":
        assert outline(fast) == outline(run(goals, "slow-goal-pole", **spec))


@settings(max_examples=5)
@given(st.integers(0, 2**32))
def test_compiled_goal_trials_of_policy_search_equal_step_by_step(goals, seed):
    """random-search's linear regulator runs compiled (`linear_goal_trial`) on goal-pole and
    step by step on its plain-Python twin: the same steps, outcomes, flops and returns."""
    spec = dict(learner="random-search", budget=Budget(max_trials=12, max_steps=400), seed=seed,
                stop_on_success=False)
    fast, slow = run(goals, "goal-pole", **spec), run(goals, "slow-goal-pole", **spec)
    assert outline(fast) == outline(slow)
    assert {t["ended"] for t in fast["trials"]} <= {"goal", "collapse", "timeout"}


def test_online_learner_with_a_goal_aware_kernel_is_used_on_a_goal_plant(goals):
    """A kernel declaring `goals` is run on a goal plant; its (steps, collapsed, goal, return)
    becomes the trial."""
    from poleharness.learner import TrialKernel

    calls = []

    class Aware(Linear):
        name = "aware"

        def trial_kernel(self, plant):
            def run_trial(state, max_steps):
                calls.append(max_steps)
                return 7, False, True, -2.5
            return TrialKernel(run_trial, self.flops_per_step, goals=True)

    with added(goals, ("learners", Aware)):
        doc = run(goals, "goal-pole", learner="aware")
    assert calls == [500]
    assert outline(doc) == [(7, "goal", 56, -2.5)]
