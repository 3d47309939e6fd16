"""The learners q-boxes, watkins-q and random-boxes: kernel and step-by-step agreement, determinism,
flop counts, parameter checks, the analytic bounds of traces and Q values, the random baseline."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from poleharness.budget import Budget
from poleharness.engine.run import execute
from poleharness.engine.setup import RunSpec, setup
from poleharness.engine.trials import stepwise
from poleharness.errors import HarnessError
from poleharness.plugins.learners.q_boxes import TINY, QBoxes, q_boxes_update
from poleharness.plugins.learners.random_boxes import RandomBoxes
from poleharness.plugins.learners.watkins_q import WatkinsQ, watkins_update
from poleharness.registry.entries import Entry

CMD = ["poleharness", "test"]
CLASSES = {cls.name: cls for cls in (QBoxes, WatkinsQ, RandomBoxes)}
#: Learners built in the current test, newest last (the recording subclasses append themselves).
BUILT: list = []


def recording(cls, stepped: bool):
    """`cls` remembering each instance in BUILT; `stepped` drops its kernel (driven step by step)."""

    class Recorded(cls):
        name = f"{cls.name}-{'stepped' if stepped else 'kernel'}"

        def __init__(self, *args, **kwargs) -> None:
            super().__init__(*args, **kwargs)
            BUILT.append(self)

        if stepped:
            def trial_kernel(self, plant):
                return None

    return Recorded


@pytest.fixture(scope="module")
def reg(registry):
    """The registry with the three learners (until their entry points exist) and recording variants."""
    plugin = registry.entry("learners", "linear").plugin
    added = []
    for cls in CLASSES.values():
        for variant in (cls, recording(cls, False), recording(cls, True)):
            if variant.name not in registry.entries["learners"]:
                registry.entries["learners"][variant.name] = Entry("learners", variant.name, variant, plugin)
                added.append(variant.name)
    yield registry
    for name in added:
        del registry.entries["learners"][name]


#: `run`'s budget unless a test gives its own.
RUN_BUDGET = Budget(max_trials=20, max_steps=400)


def run(reg, learner, params=None, seed=0, budget=RUN_BUDGET, plant="barto"):
    return execute(RunSpec(plant=plant, learner=learner, budget=budget, seed=seed, learner_params=params or {}), reg,
                   CMD)


def outcome(doc):
    return [(t["steps"], t["ended"], t["flops"]) for t in doc["trials"]]


PARAMS = {
    "q-boxes": st.fixed_dictionaries({"reset_traces": st.booleans(), "p_prev": st.sampled_from(["current", "stored"]),
                                      "lambda": st.sampled_from([0.0, 0.8, 0.95])}),
    "watkins-q": st.fixed_dictionaries({"epsilon": st.sampled_from([0.0, 0.1]), "alpha": st.sampled_from([0.5, 1.0])}),
    "random-boxes": st.just({}),
}


@pytest.mark.parametrize("name", CLASSES)
@settings(max_examples=6)
@given(data=st.data())
def test_kernel_equals_step_by_step_runs(reg, name, data):
    """Same trials, same flops and the same final values and traces, for the same seed."""
    params = {**data.draw(PARAMS[name]), "decoder": data.draw(st.sampled_from(["barto162", "1296"]))}
    seed = data.draw(st.integers(0, 2**32))
    plant = data.draw(st.sampled_from(["barto", "geva"]))
    BUILT.clear()
    fast = run(reg, f"{name}-kernel", params, seed, plant=plant)
    slow = run(reg, f"{name}-stepped", params, seed, plant=plant)
    assert outcome(fast) == outcome(slow)
    assert any(t["ended"] == "collapse" for t in fast["trials"])
    kernel_learner, stepped_learner = BUILT
    learned = (lambda learner: (learner.table,)) if name == "random-boxes" else (lambda learner: learner.arrays)
    for a, b in zip(learned(kernel_learner), learned(stepped_learner), strict=True):
        np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("name", CLASSES)
def test_a_run_is_a_pure_function_of_its_seed(reg, name):
    a, b, c = run(reg, name, seed=5), run(reg, name, seed=5), run(reg, name, seed=6)
    for doc in (a, b, c):
        doc["metrics"].pop("wall_s")
        doc.pop("started_at")
    assert a == b
    assert a["trials"] != c["trials"]


#: Per step, with D = sum_j (2 + E_j) the decoding comparisons (19 for barto162, 28 for 1296):
#: 8n + 7 + D for q-boxes; 9 + D (+1 exploring) for watkins-q; D for random-boxes.
EXPECTED_FLOPS = {
    ("q-boxes", "barto162", 0.0): 1322, ("q-boxes", "1296", 0.0): 10403,
    ("watkins-q", "barto162", 0.0): 28, ("watkins-q", "1296", 0.0): 37,
    ("watkins-q", "barto162", 0.1): 29, ("watkins-q", "1296", 0.1): 38,
    ("random-boxes", "barto162", 0.0): 19, ("random-boxes", "1296", 0.0): 28,
}


@pytest.mark.parametrize(("name", "decoder", "epsilon"), EXPECTED_FLOPS)
@pytest.mark.parametrize("path", ["kernel", "stepped"])
def test_flops_per_step_are_the_analytic_count(reg, name, decoder, epsilon, path):
    params = {"decoder": decoder, **({"epsilon": epsilon} if name == "watkins-q" else {})}
    doc = run(reg, f"{name}-{path}", params, budget=Budget(max_trials=5, max_steps=300))
    per_step = EXPECTED_FLOPS[name, decoder, epsilon]
    n, d = (162, 8 + 5 + 2 + 2 + 2) if decoder == "barto162" else (1296, 8 + 4 * 5)
    assert per_step == {"q-boxes": 8 * n + 7 + d, "watkins-q": 9 + (epsilon > 0) + d, "random-boxes": d}[name]
    assert doc["metrics"]["total_steps"] > 0
    assert doc["metrics"]["flops"] == per_step * doc["metrics"]["total_steps"]


@pytest.mark.parametrize("path", ["kernel", "stepped"])
def test_a_flop_budget_stops_q_boxes_before_it_is_exceeded(reg, path):
    doc = run(reg, f"q-boxes-{path}", budget=Budget(max_trials=50, max_steps=1000, max_flops=50_000))
    assert doc["stop_reason"] == "flops"
    assert 50_000 - 1322 < doc["metrics"]["flops"] <= 50_000


@pytest.mark.parametrize(("name", "param", "value", "words"), [
    ("q-boxes", "lambda", 1.0, "must be < 1.0"),
    ("q-boxes", "lambda", -0.1, "must be >= 0.0"),
    ("q-boxes", "gamma", 1.5, "must be <= 1.0"),
    ("q-boxes", "beta", 0.0, "must be > 0.0"),
    ("q-boxes", "reset_traces", "maybe", "expected true or false"),
    ("q-boxes", "p_prev", "later", "must be one of current, stored"),
    ("q-boxes", "delta", 0.9, "unknown parameter"),
    ("q-boxes", "decoder", "barto163", "unknown decoder"),
    ("watkins-q", "alpha", 0.0, "must be > 0.0"),
    ("watkins-q", "alpha", "fast", "expected a number"),
    ("watkins-q", "discount", 1.01, "must be <= 1.0"),
    ("watkins-q", "epsilon", -0.5, "must be >= 0.0"),
    ("watkins-q", "q0", math.inf, "must be finite"),
    ("random-boxes", "force", 0.0, "must be > 0.0"),
    ("random-boxes", "decoder", "162", "unknown decoder"),
])
def test_bad_parameters_are_rejected_with_one_clear_line(reg, name, param, value, words):
    with pytest.raises(HarnessError) as info:
        setup(RunSpec(plant="barto", learner=name, budget=Budget(1, 10), learner_params={param: value}), reg)
    message = str(info.value)
    assert words in message and param in message and "\n" not in message


def stepped_setup(reg, name, params, seed):
    s = setup(RunSpec(plant="barto", learner=f"{name}-stepped", budget=Budget(1, 1), seed=seed, learner_params=params),
              reg)
    return s, s.plant.start(s.start_name).draw(s.start_rng, 4)


@settings(max_examples=15)
@given(st.floats(0.0, 0.99), st.booleans(), st.integers(0, 2**32))
def test_q_boxes_traces_stay_within_their_analytic_bounds(reg, lam, reset, seed):
    """Each trace is in [0, 1] and lbar + rbar over all boxes sums to at most 1 (one box-action
    gains 1 - lambda per step while every trace decays by lambda); from zero traces, at most
    1 - lambda^steps; zero after a collapse when reset."""
    s, start = stepped_setup(reg, "q-boxes", {"lambda": lam, "reset_traces": reset}, seed)
    clean = True  # the traces are zero at the start of this trial
    for _trial in range(8):
        for steps, (_u, _state, failed) in enumerate(stepwise(s, start), start=1):
            trace = s.learner.trace
            assert trace.min() >= 0.0 and trace.sum() <= 1.0 + 1e-12
            assert not np.any((trace > 0) & (trace < TINY))  # flushed, never subnormal
            if failed and reset:
                assert not trace.any()
            elif clean:
                assert trace.sum() <= 1.0 - lam**steps + 1e-12
            if steps == 500:
                break
        clean = reset and failed


@settings(max_examples=15)
@given(st.floats(0.01, 1.0), st.floats(0.0, 1.0), st.sampled_from([0.0, 0.2]), st.floats(-1.0, 2.0),
       st.integers(0, 2**32))
def test_watkins_q_values_stay_within_their_analytic_bounds(reg, alpha, discount, epsilon, q0, seed):
    """Costs in {0, 1} with the collapse terminal: every target is in [0, 1], so Q stays in
    [min(0, q0), max(1, q0)] — [0, 1] from the default start, not merely [0, 1/(1 - discount)]."""
    params = {"alpha": alpha, "discount": discount, "epsilon": epsilon, "q0": q0}
    s, start = stepped_setup(reg, "watkins-q", params, seed)
    low, high = min(0.0, q0), max(1.0, q0)
    for _trial in range(10):
        for steps, _ in enumerate(stepwise(s, start), start=1):
            assert low <= s.learner.q.min() and s.learner.q.max() <= high
            if steps == 300:
                break


def test_a_state_in_no_box_is_learned_as_a_collapse_while_the_trial_goes_on(reg):
    """barto162 has boxes only within 12 degrees; the geva plant collapses at 90."""
    s = setup(RunSpec(plant="geva", learner="q-boxes-stepped", budget=Budget(1, 1), learner_params={"lambda": 0.5}),
              reg)
    outside_boxes = 0
    for _u, state, failed in stepwise(s, np.array([0.1, 0.0, 0.0, 0.0])):
        if not failed and s.learner.box(state) < 0:
            outside_boxes += 1
            assert not s.learner.trace.any()
    assert outside_boxes > 0 and s.learner.merit.min() < 0


def test_watkins_q_bound_is_tight_with_the_default_start(reg):
    s, start = stepped_setup(reg, "watkins-q", {"alpha": 1.0}, 0)
    list(stepwise(s, start))
    assert s.learner.q.max() == 1.0 and s.learner.q.min() == 0.0


def test_q_boxes_update_is_eqs_2_22_and_2_23():
    merit = np.array([[-0.2, 0.1, 0.0], [-0.4, -0.3, 0.0]])
    trace = np.array([[0.1, 0.0, 0.0], [0.0, 0.3, 0.0]])
    prev = np.zeros(1)
    lam, gamma, beta = 0.8, 0.95, 0.5
    m0, t0 = merit.copy(), trace.copy()
    # left (0) was taken in box 1 and led to box 0, where left has the greater merit
    consts = (lam, 1 - lam, gamma, beta, True, False)
    action = q_boxes_update((merit, trace, prev), consts, 1, 0, 0, False, 0.0)
    assert action == 0
    t0[0, 1] += 1 - lam
    rhat = 0.0 + gamma * m0[0, 0] - m0[0, 1]
    np.testing.assert_allclose(merit, m0 + beta * rhat * t0)
    np.testing.assert_allclose(trace, lam * t0)
    assert prev[0] == m0[0, 0]
    # a collapse: p = 0, r = -1, traces zeroed
    m1, t1 = merit.copy(), trace.copy()
    q_boxes_update((merit, trace, prev), consts, 0, 0, -1, True, -1.0)
    t1[0, 0] += 1 - lam
    np.testing.assert_allclose(merit, m1 + beta * (-1.0 - m1[0, 0]) * t1)
    assert not trace.any()


def test_watkins_update_is_eq_2_19():
    q = np.array([[0.2, 0.5], [0.4, 0.1]])
    alpha, discount = 0.5, 0.95
    action = watkins_update((q,), (alpha, discount, 0.0), 0, 1, 1, False, 0.0)
    assert q[1, 0] == pytest.approx(0.5 * 0.4 + 0.5 * discount * 0.1)
    assert action == 1  # argmin cost in box 1: right (0.1 < 0.5)
    watkins_update((q,), (alpha, discount, 0.0), 1, 0, -1, True, -1.0)
    assert q[0, 1] == pytest.approx(0.5 * 0.5 + 0.5 * 1.0)  # cost 1, no successor term


def test_random_boxes_draws_a_new_policy_every_trial_and_balances_only_seconds(reg):
    tables = []

    class Watched(RandomBoxes):
        name = "random-boxes-watched"

        def start_trial(self, state):
            super().start_trial(state)
            tables.append(self.table.copy())

    reg.entries["learners"][Watched.name] = Entry("learners", Watched.name, Watched,
                                                  reg.entry("learners", "linear").plugin)
    try:
        doc = run(reg, Watched.name, seed=1, budget=Budget(max_trials=200, max_steps=100_000))
    finally:
        del reg.entries["learners"][Watched.name]
    assert doc["metrics"]["trials"] == 200 and doc["metrics"]["trials_to_success"] is None
    assert doc["metrics"]["best_duration_s"] < 10.0
    policies = np.array(tables)
    assert policies.shape == (200, 163) and set(np.unique(policies)) == {-10.0, 10.0}
    assert len({p.tobytes() for p in policies}) == 200
    assert 0.45 < (policies > 0).mean() < 0.55
