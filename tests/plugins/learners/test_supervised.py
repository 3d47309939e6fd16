"""The `supervised` learner (section 4.1.1): a clone of table B.4's regulator balances `barto`
100,000 steps from `perturbed-barto`; its flops; other teachers; bad names; a diverged clone."""

from __future__ import annotations

import numpy as np
import pytest

from poleharness.budget import Budget, FlopCounter
from poleharness.engine.run import execute
from poleharness.engine.setup import RunSpec, setup
from poleharness.plugins.learners.supervised import Supervised
from poleharness.plugins.plants.barto import Barto
from poleharness.registry.manager import Registry

CMD = ["poleharness", "test"]


@pytest.fixture(scope="module")
def reg() -> Registry:
    return Registry.load(strict=False, warn=lambda m: None)


def clone(reg, **params) -> Supervised:
    return Supervised(Barto(), np.random.default_rng(0), FlopCounter(), reg, **params)


@pytest.fixture(scope="module")
def default_clone(reg) -> Supervised:
    return clone(reg)


def test_clone_of_table_b4_balances_barto_100000_steps_from_perturbed_barto(reg):
    spec = RunSpec("barto", "supervised", Budget(max_trials=1, max_steps=100_000), seed=0, start="perturbed-barto")
    doc = execute(spec, reg, CMD)
    assert doc["stop_reason"] == "success" and doc["metrics"]["trials_to_success"] == 1
    assert doc["trials"][0]["steps"] == 100_000
    teacher = execute(RunSpec("barto", "linear", spec.budget, start="perturbed-barto"), reg, CMD)
    assert teacher["trials"][0]["steps"] == 100_000  # the teacher balances as long
    # flops: the cloning (teacher's 8 per step + training), then one 4-5-1 forward pass per step (55)
    learner = setup(spec, reg).learner  # the run's own learner, made again from its seed
    assert learner.flops_per_step == 55 and learner.teacher_flops == 10 * 200 * 8  # 10 trials, 200 steps, 8 each
    assert 0 < learner.training_flops <= 5e7
    assert doc["metrics"]["flops"] == learner.clone_flops + 100_000 * 55


def test_clone_imitates_the_teacher_near_the_upright(default_clone):
    learner = default_clone
    assert learner.teacher_balance == [200] * 10  # every teacher trial lasted its 200 recorded steps
    states = np.random.default_rng(1).uniform(-0.05, 0.05, (200, 4))
    gains = np.array([-19.0, -7.0, 1.0, 2.0])
    clone_u = np.array([learner.act(s) for s in states])
    assert np.max(np.abs(clone_u - states @ gains)) < 0.05 * np.max(np.abs(states @ gains))
    assert learner.training_error < 1e-4


def test_a_policy_search_teacher_and_another_optimizer(reg):
    learner = clone(reg, teacher="random-search", optimizer="scg", teacher_trials=2, teacher_steps=50,
                    train_flops=1e6)
    assert len(learner.teacher_balance) == 2 and all(1 <= b <= 50 for b in learner.teacher_balance)
    assert np.all(np.isfinite(learner.weights))


@pytest.mark.parametrize("param, value, message", [
    ("teacher", "lineer",
     "parameter 'teacher' of learner 'supervised': unknown learner 'lineer' (did you mean 'linear'"),
    ("optimizer", "bfgz", "parameter 'optimizer' of learner 'supervised': unknown optimizer 'bfgz'"),
    ("teacher", "supervised", "parameter 'teacher' of learner 'supervised': a clone cannot be its own teacher"),
])
def test_unknown_teacher_or_optimizer_is_one_line_exit_2(cli, param, value, message):
    r = cli("run", "--learner", "supervised", "--plant", "barto", "--param", f"{param}={value}")
    assert r.code == 2
    assert r.err.strip().startswith(f"error: {message}") and "\n" not in r.err.strip()
    assert "Traceback" not in r.err


def test_the_cloning_stays_within_the_run_s_flop_budget(reg):
    # too small for the teacher's trials: no clone (the teacher's steps so far are charged), and the
    # run stops on flops before a step
    doc = execute(RunSpec("barto", "supervised", Budget(max_trials=3, max_steps=1000, max_flops=1000)), reg, CMD)
    assert doc["stop_reason"] == "flops" and 992 <= doc["metrics"]["flops"] <= 1000  # 8 flops a teacher step
    assert [(t["steps"], t["ended"]) for t in doc["trials"]] == [(0, "flops")]
    # enough for the teacher, not for the whole training: it trains up to the budget (the first
    # trial's start has all but the last evaluation's worth spent)
    spec = RunSpec("barto", "supervised", Budget(max_trials=3, max_steps=1000, max_flops=1e6))
    doc = execute(spec, reg, CMD)
    learner = setup(spec, reg).learner
    assert learner.teacher_flops == 16_000 and 1e6 - 2e5 < learner.clone_flops <= 1e6
    assert doc["metrics"]["flops"] <= 1e6 and doc["trials"][0]["flops"] >= learner.clone_flops


def test_a_clone_with_non_finite_weights_collapses_and_the_run_goes_on(reg, monkeypatch):
    original = Supervised.__init__

    def diverged(self, *args, **kwargs):
        original(self, *args, **kwargs)
        self.w2[0, 0] = np.nan

    monkeypatch.setattr(Supervised, "__init__", diverged)
    doc = execute(RunSpec("barto", "supervised", Budget(max_trials=3, max_steps=1000), start="perturbed-barto"),
                  reg, CMD)
    assert doc["stop_reason"] == "max_trials"
    assert [(t["steps"], t["ended"]) for t in doc["trials"]] == [(1, "collapse")] * 3
