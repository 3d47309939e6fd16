"""The `ase-ace` learner: update order by hand, kernel and step-by-step agreement, determinism,
flops, trace bounds, bad parameters, and a bounded learning run on `barto`."""

from __future__ import annotations

import math
from unittest import mock

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from poleharness.budget import Budget, FlopCounter
from poleharness.decoder import Decoder
from poleharness.engine.run import execute
from poleharness.engine.setup import RunSpec
from poleharness.errors import HarnessError
from poleharness.plugins.learners import ase_ace
from poleharness.plugins.learners.ase_ace import AseAce
from poleharness.plugins.plants.barto import Barto
from poleharness.registry.manager import Registry
from poleharness.results import validate

from helpers.ase_ace_doubles import Recorded, Stepped
from helpers.registries import registry_with

CMD = ["poleharness", "test"]
#: A bounded decoder narrower than the plant's bounds: |theta| < 6 deg, |x| < 1 m.
NARROW = Decoder("narrow", "test: 2 x 2 boxes inside |theta| < 6 deg, |x| < 1 m", ((0.0,), (), (0.0,), ()),
                 low=(-math.radians(6), -math.inf, -1.0, -math.inf), high=(math.radians(6), math.inf, 1.0, math.inf))


@pytest.fixture(scope="module")
def reg() -> Registry:
    registry = registry_with(AseAce, Recorded, Stepped)
    registry.add("decoders", NARROW, registry.entry("learners", "linear").plugin)
    return registry


#: `run`'s budget unless a test gives its own.
RUN_BUDGET = Budget(max_trials=5, max_steps=1000)


def run(reg, learner="ase-ace", budget=RUN_BUDGET, **kw):
    return execute(RunSpec(plant="barto", learner=learner, budget=budget, **kw), reg, CMD)


def recorded_run(reg, learner, **kw):
    Recorded.made.clear()
    doc = run(reg, learner, **kw)
    (made,) = Recorded.made
    return doc, made


def make(reg, seed=0, **params) -> AseAce:
    return AseAce(Barto(), np.random.default_rng(seed), FlopCounter(), reg, **params)


def test_one_step_then_a_collapse_follow_the_update_order(reg):
    """Eqs 2.11-2.18 by hand: traces take the action before the step, r_hat uses p = 0 at the
    collapse, every weight is updated, then the traces decay or reset."""
    learner = make(reg, seed=3)
    z = np.random.default_rng(3).standard_normal(2)  # its noise: the first draws of its generator
    start = np.zeros(4)
    b = learner.box(start)
    y = learner.act(start) / 10.0
    assert y == (1.0 if 0.01 * z[0] >= 0 else -1.0)
    assert learner.e[b] == pytest.approx(0.1 * y) and learner.xbar[b] == pytest.approx(0.2)
    nxt = np.array([0.02, 0.0, 0.0, 0.0])  # theta 1.15 deg: the next box up
    b2 = learner.box(nxt)
    assert b2 != b
    learner.learn(0.0, nxt, False)  # p(t) = p(t-1) = 0: r_hat = 0, only the traces decay
    assert not learner.w.any() and not learner.v.any()
    assert learner.e[b] == pytest.approx(0.09 * y) and learner.xbar[b] == pytest.approx(0.16)
    y2 = learner.act(nxt) / 10.0
    e, xbar = learner.e.copy(), learner.xbar.copy()
    assert e[b2] == pytest.approx(0.1 * y2) and xbar[b2] == pytest.approx(0.2)
    learner.learn(-1.0, np.array([0.3, 0.0, 0.0, 0.0]), True)  # r_hat = -1 + 0.95 * 0 - v[b2] = -1
    np.testing.assert_allclose(learner.w, 1000.0 * -1.0 * e)
    np.testing.assert_allclose(learner.v, 0.5 * -1.0 * xbar)
    assert not learner.e.any() and not learner.xbar.any()


def test_without_ace_reset_only_the_ase_traces_reset(reg):
    learner = make(reg, reset_ace_traces=False)
    learner.act(np.zeros(4))
    xbar = learner.xbar.copy()
    learner.learn(-1.0, np.array([0.3, 0.0, 0.0, 0.0]), True)
    assert not learner.e.any()
    np.testing.assert_allclose(learner.xbar, 0.8 * xbar)


def test_a_state_in_no_box_is_learned_as_a_collapse(reg):
    """With a decoder narrower than the plant, leaving its boxes is a collapse to the learner."""
    learner = make(reg, decoder="narrow")
    learner.act(np.zeros(4))
    e = learner.e.copy()
    out_of_boxes = np.array([math.radians(8), 0.0, 0.0, 0.0])  # inside the plant's 12 degrees
    assert learner.box(out_of_boxes) == -1 and not learner.plant.failed(out_of_boxes)
    learner.learn(0.0, out_of_boxes, False)
    np.testing.assert_allclose(learner.w, -1000.0 * e)
    assert not learner.e.any() and not learner.xbar.any()
    assert learner.act(out_of_boxes) in (-10.0, 10.0)  # x = 0: y = f(noise), no trace moves
    assert not learner.e.any() and not learner.xbar.any()


CASES = [
    dict(seed=0),
    dict(seed=1, learner_params={"decoder": "1296", "reset_ace_traces": False}),
    dict(seed=2, learner_params={"decoder": "750", "initial_weights": "random", "noise": 0.5}),
    dict(seed=3, learner_params={"decoder": "narrow"}),
    dict(seed=4, budget=Budget(max_trials=50, max_steps=100_000, max_flops=3_000_000)),
]


@pytest.mark.parametrize("case", CASES, ids=["barto162", "1296-no-ace-reset", "750-random", "narrow", "flops"])
def test_kernel_equals_step_by_step_trials_and_weights(reg, case):
    case = dict(case)
    case.setdefault("budget", Budget(max_trials=8, max_steps=400))
    with mock.patch.object(ase_ace, "NOISE_BLOCK", 37):  # cross many noise blocks inside trials
        fast, kernel = recorded_run(reg, "ase-ace-recorded", **case)
        slow, stepped = recorded_run(reg, "ase-ace-stepped", **case)
    assert fast["trials"] == slow["trials"]
    assert fast["stop_reason"] == slow["stop_reason"] == ("flops" if case["budget"].max_flops else "max_trials")
    assert fast["metrics"]["total_steps"] > 100
    for name in ("w", "v", "e", "xbar"):
        np.testing.assert_array_equal(getattr(kernel, name), getattr(stepped, name))
    assert kernel.w.any() and kernel.v.any()


def test_a_flop_budget_stops_the_run_inside_a_trial(reg):
    doc = run(reg, budget=Budget(max_trials=50, max_steps=100_000, max_flops=3_000_000))
    assert doc["stop_reason"] == "flops"
    assert doc["metrics"]["flops"] <= 3_000_000 < doc["metrics"]["flops"] + 1327


def strip_timing(doc):
    return dict(doc, started_at=None, metrics=dict(doc["metrics"], wall_s=None))


def test_deterministic_for_a_fixed_seed(reg):
    params = {"initial_weights": "random"}
    budget = Budget(max_trials=30, max_steps=5000)
    a, b = (run(reg, budget=budget, seed=7, learner_params=params) for _ in range(2))
    validate(a)
    assert strip_timing(a) == strip_timing(b)
    other = run(reg, budget=budget, seed=8, learner_params=params)
    assert other["trials"] != a["trials"]


# 6 n + 12 + sum_j (2 + E_j): barto162 11 edges, 1296 20 edges, 750 17 edges
@pytest.mark.parametrize("decoder, per_step", [("barto162", 8 * 162 + 12 + 8 + 11), ("1296", 8 * 1296 + 12 + 8 + 20),
                                               ("750", 8 * 750 + 12 + 8 + 17)])
@pytest.mark.parametrize("learner", ["ase-ace", "ase-ace-stepped"])
def test_flops_per_step_are_the_analytic_count(reg, decoder, per_step, learner):
    doc = run(reg, learner, budget=Budget(max_trials=4, max_steps=300), learner_params={"decoder": decoder})
    assert make(reg, decoder=decoder).flops_per_step == per_step
    assert doc["metrics"]["flops"] == doc["metrics"]["total_steps"] * per_step
    assert [t["flops"] for t in doc["trials"]] == list(np.cumsum([t["steps"] for t in doc["trials"]]) * per_step)


@given(
    st.integers(0, 2**32), st.floats(0.0, 0.999), st.floats(0.0, 0.999), st.booleans(),
    st.sampled_from(["barto162", "1296", "narrow"]), st.integers(1, 300),
)
def test_traces_stay_within_their_analytic_bounds(reg, seed, delta, lam, reset_ace, decoder, steps):
    """e_i in [-1, 1] and x_bar_i in [0, 1], indeed sum_i |e_i| <= 1 and sum_i x_bar_i <= 1: each
    step is a convex combination of the old traces and y x (x one-hot, |y| = 1), or a reset."""
    learner = make(reg, seed, delta=delta, **{"lambda": lam}, reset_ace_traces=reset_ace, decoder=decoder,
                   initial_weights="random", initial_sd=1.0, noise=1.0)
    rng = np.random.default_rng(seed)
    limit = np.array([math.radians(12), 2.0, 2.4, 2.0])
    state = rng.uniform(-limit, limit)

    def check(e, xbar):
        assert np.abs(e).sum() <= 1.0 + 1e-12 and xbar.sum() <= 1.0 + 1e-12
        assert np.all(np.abs(e) <= 1.0) and np.all((xbar >= 0.0) & (xbar <= 1.0))

    for _ in range(steps):
        learner.act(state)
        check(learner.e, learner.xbar)
        state = rng.uniform(-1.1 * limit, 1.1 * limit)  # now and then outside the bounds
        failed = learner.plant.failed(state)
        learner.learn(-1.0 if failed else 0.0, state, failed)
        check(learner.e, learner.xbar)


@pytest.mark.parametrize("params, message", [
    ({"delta": "1.5"}, "bad value 1.5 for parameter 'delta' of learner 'ase-ace': must be < 1.0"),
    ({"noise": "-1"}, "bad value -1.0 for parameter 'noise' of learner 'ase-ace': must be >= 0.0"),
    ({"initial_weights": "ones"},
     "parameter 'initial_weights' of learner 'ase-ace': must be one of zeros, random, prefill"),
    ({"lambda": "x"}, "bad value 'x' for parameter 'lambda' of learner 'ase-ace': expected a number"),
    ({"alpha": "0"}, "parameter 'alpha' of learner 'ase-ace': must be > 0.0"),
    ({"reset_ace_traces": "maybe"}, "parameter 'reset_ace_traces' of learner 'ase-ace': expected true or false"),
    ({"decoder": "nope"}, "unknown decoder 'nope'"),
    ({"sigma": "0.1"}, "unknown parameter of learner 'ase-ace' 'sigma'"),
])
def test_bad_parameters_are_one_clear_line(reg, params, message):
    with pytest.raises(HarnessError) as err:
        run(reg, learner_params=params)
    assert message in str(err.value) and "\n" not in str(err.value)


def test_learns_to_balance_on_barto_within_100_trials(reg):
    """3 seeds, at most 100 trials of at most 100,000 steps (2000 s): the kernel path, as a run."""
    docs = [run(reg, budget=Budget(max_trials=100, max_steps=100_000), seed=seed) for seed in range(3)]
    for doc in docs:
        validate(doc)
        first = doc["trials"][:10]
        assert max(t["steps"] for t in first) < 1000  # the untrained policy falls within seconds
        assert doc["metrics"]["flops"] == doc["metrics"]["total_steps"] * 1327
    successes = [d["metrics"]["trials_to_success"] for d in docs if d["stop_reason"] == "success"]
    assert successes and all(s <= 100 for s in successes)
    assert all(d["trials"][-1]["steps"] == 100_000 for d in docs if d["stop_reason"] == "success")
