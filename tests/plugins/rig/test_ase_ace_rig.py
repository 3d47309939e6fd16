"""The rig's options of `ase-ace` (chapter 5): the update queue of section 5.2.3, the collapsed
state's own box (section 5.3.2), learning stopped after N collapses (figure 5.3), random and
pre-filled initial weights (sections 5.3 and 5.2.2), no noise (section 5.5.2), the `rig` preset,
and the compiled kernel and the step-by-step path agreeing with every option on."""

from __future__ import annotations

import itertools
import math
from collections import Counter
from unittest import mock

import numpy as np
import pytest

from poleharness.bench.suite import load
from poleharness.budget import Budget, FlopCounter
from poleharness.decoder import Decoder
from poleharness.engine.run import execute
from poleharness.engine.setup import RunSpec
from poleharness.errors import HarnessError
from poleharness.plugins.learners import ase_ace
from poleharness.plugins.learners.ase_ace import RIG, AseAce
from poleharness.plugins.rig.physics import BANG_BANG, TABLE_E1
from poleharness.plugins.rig.rig import Rig
from poleharness.preset import apply, problems
from poleharness.registry.manager import Registry

from helpers.ase_ace_doubles import Recorded, Stepped
from helpers.paths import ROOT
from helpers.registries import registry_with

CMD = ["poleharness", "test"]
#: Table D.3's 864 boxes' candidate points (section 5.2.2), worked out by hand from its edges:
#: centres of the finite boxes; a semi-infinite box's point half its neighbour's width beyond its
#: inner edge (theta > 6 deg: the neighbour 2..6 deg, so 8 deg). Units of appendix D.
POINTS_864 = ([-8, -4, -1, 1, 4, 8], [-90.5, -45.5, -11.5, 11.5, 45.5, 90.5], [-0.225, -0.075, 0.075, 0.225],
              [-0.36, -0.18, -0.045, 0.045, 0.18, 0.36])


@pytest.fixture(scope="module")
def reg() -> Registry:
    registry = registry_with(Recorded, Stepped)
    registry.add("decoders", Decoder("one-edge", "test: theta split at 0 only, unbounded", ((0.0,), (), (), ())),
                 registry.entry("learners", "linear").plugin)
    return registry


def make(reg, seed=0, plant=None, **params) -> AseAce:
    return AseAce(plant or Rig(ideal=True), np.random.default_rng(seed), FlopCounter(), reg, **params)


def rig_run(reg, learner, budget, seed=0, **kw):
    Recorded.made.clear()
    doc = execute(RunSpec(plant="rig", learner=learner, budget=budget, seed=seed, start="upright", **kw), reg, CMD)
    return doc, (Recorded.made[0] if Recorded.made else None)


def centre_state(decoder: Decoder, box: int) -> np.ndarray:
    """A state inside `box`: the pre-fill's candidate point of it (inside by construction)."""
    from poleharness.plugins.learners.prefill import candidate_points
    return candidate_points(decoder, 0.5)[box]


def test_the_queue_holds_the_last_visits_with_duplicates(reg):
    """After every act the queue's entries are, as a multiset, the last Q boxes visited."""
    learner = make(reg, decoder="864", update_queue=7, noise=0.0)
    rng = np.random.default_rng(5)
    boxes = rng.integers(0, 12, 40)  # few distinct boxes: many duplicates
    visited = []
    for b in boxes:
        learner.act(centre_state(learner.decoder, int(b)))
        visited.append(int(b))
        held = Counter(int(i) for i in learner.queue if i >= 0)
        assert held == Counter(visited[-7:])
        learner.learn(0.0, centre_state(learner.decoder, int(b)), False)
    assert len(set(visited[-7:])) < 7  # the last window really had a duplicate


def test_a_box_queued_twice_is_updated_twice_and_others_not_at_all(reg):
    """One pass over the queue: a box entered twice gets alpha r_hat e (1 + delta) and its trace
    delta^2 e; a box with a trace that has left the queue keeps its weight and trace."""
    learner = make(reg, decoder="864", update_queue=3, noise=0.0, initial_weights="random", initial_sd=1.0)
    a, b, c = 100, 200, 300
    learner.v[[a, b, c]] = 0.3, -0.4, 0.1
    for box, nxt in ((c, a), (a, b), (b, a)):
        learner.act(centre_state(learner.decoder, box))
        learner.learn(0.0, centre_state(learner.decoder, nxt), False)
    learner.act(centre_state(learner.decoder, a))  # overwrites c, the oldest of the 3 slots
    assert sorted(learner.queue.tolist()) == sorted([a, b, a])
    w, v, e, xbar, p_prev = learner.w.copy(), learner.v.copy(), learner.e.copy(), learner.xbar.copy(), learner._p_prev
    assert e[c] != 0.0 and xbar[c] != 0.0 and p_prev == v[a]
    r_hat = 0.0 + 0.95 * v[b] - p_prev
    learner.learn(0.0, centre_state(learner.decoder, b), False)
    assert learner.w[a] == pytest.approx(w[a] + 1000.0 * r_hat * e[a] * (1 + 0.9), rel=1e-12)
    assert learner.e[a] == pytest.approx(e[a] * 0.81, rel=1e-12)
    assert learner.v[a] == pytest.approx(v[a] + 0.5 * r_hat * xbar[a] * (1 + 0.8), rel=1e-12)
    assert learner.w[b] == pytest.approx(w[b] + 1000.0 * r_hat * e[b], rel=1e-12)
    assert learner.e[b] == pytest.approx(e[b] * 0.9, rel=1e-12)
    assert learner.w[c] == w[c] and learner.e[c] == e[c] and learner.xbar[c] == xbar[c]


def test_the_collapsed_states_box_gives_the_prediction_at_a_collapse(reg):
    """Section 5.3.2: r_hat = -1 + gamma v(collapsed box) - p(t - 1); Barto et al.'s p = 0 otherwise."""
    for mode, expected_p in (("box", 0.7), ("zero", 0.0)):
        learner = make(reg, decoder="864", collapse_prediction=mode, noise=0.0)
        start = centre_state(learner.decoder, 400)
        out = np.array([math.radians(14), 0.0, 0.0, 0.0])  # beyond the 12 degrees, in a theta > 6 deg box
        learner.v[learner.box(out)] = 0.7
        learner.v[learner.box(start)] = -0.2
        learner.act(start)
        e = learner.e.copy()
        learner.learn(-1.0, out, True)
        r_hat = -1.0 + 0.95 * expected_p + 0.2
        np.testing.assert_allclose(learner.w, 1000.0 * r_hat * e, rtol=1e-12)
        assert not learner.e.any() and learner.collapses == 1


def test_after_n_collapses_nothing_changes_and_a_step_costs_less(reg):
    learner = make(reg, decoder="864", stop_learning_after=3, update_queue=200, initial_weights="random")
    def run():
        return learner.trial_kernel(learner.plant).run(np.zeros(4), 5000)
    assert learner.trial_kernel(learner.plant).flops_per_step == 8 * 200 + 12 + 8 + 18
    before = []
    for _ in range(3):
        before.append(learner.w.copy())
        steps, collapsed = run()
        assert collapsed
    assert not np.array_equal(before[0], learner.w)  # it learned in the three trials
    frozen = [x.copy() for x in (learner.w, learner.v, learner.e, learner.xbar, learner.queue)]
    assert learner.collapses == 3 and not learner.learning
    assert learner.trial_kernel(learner.plant).flops_per_step == 4 + 8 + 18
    for _ in range(4):
        run()
        learner.act(np.zeros(4))
        learner.learn(-1.0, np.array([0.5, 0.0, 0.0, 0.0]), True)
    for now, then in zip((learner.w, learner.v, learner.e, learner.xbar, learner.queue), frozen, strict=True):
        np.testing.assert_array_equal(now, then)
    assert learner.collapses == 3


def test_a_fixed_prefilled_policy_never_changes(reg):
    """learn=false (section 5.2.2's pre-filled test runs): the weights stay table E.1's signs
    through collapses, and a step costs only the decoding and the action."""
    doc, learner = rig_run(reg, "ase-ace-recorded", Budget(max_trials=5, max_steps=300), learner_params={
        "decoder": "rig162", "initial_weights": "prefill", "learn": False, "noise": 0.0, "force": BANG_BANG})
    assert any(t["ended"] == "collapse" for t in doc["trials"])
    np.testing.assert_array_equal(learner.w, make(reg, decoder="rig162", initial_weights="prefill").w)
    assert not learner.v.any() and not learner.e.any() and learner.collapses == 0
    assert doc["metrics"]["flops"] == doc["metrics"]["total_steps"] * (4 + 8 + 11)


def test_random_initial_weights_are_the_generators_first_draws_and_the_ace_starts_at_zero(reg):
    learner = make(reg, seed=11, decoder="750", initial_weights="random", initial_sd=0.3)
    np.testing.assert_array_equal(learner.w, np.random.default_rng(11).normal(0.0, 0.3, 750))
    assert not learner.v.any() and not learner.e.any() and not learner.xbar.any()


def test_prefilled_signs_are_table_e1s_at_each_boxs_candidate_point(reg):
    learner = make(reg, decoder="864", initial_weights="prefill", prefill_weight=2.5)
    decoder = learner.decoder
    seen = set()
    for point in itertools.product(*POINTS_864):
        state = np.radians(point[:2]).tolist() + list(point[2:])
        box = decoder.box(state)
        seen.add(box)
        assert learner.w[box] == (2.5 if np.dot(TABLE_E1, state) >= 0 else -2.5)
    assert seen == set(range(864))
    # noise off: the pre-filled ASE acts as the thresholded feedback at the candidate points
    quiet = make(reg, decoder="864", initial_weights="prefill", noise=0.0)
    for point in itertools.product(*POINTS_864):
        state = np.radians(point[:2]).tolist() + list(point[2:])
        assert quiet.act(np.array(state)) == math.copysign(1.0, np.dot(TABLE_E1, state)) * 10.0


def test_a_prefill_needs_a_finite_box_beside_each_semi_infinite_one(reg):
    with pytest.raises(HarnessError) as err:
        make(reg, decoder="one-edge", initial_weights="prefill")
    assert str(err.value) == ("decoder 'one-edge' (theta_deg): cannot pre-fill a variable with a single edge and "
                              "no finite bound (no finite box to measure the semi-infinite ones by)")


def test_without_noise_the_seed_does_not_matter_to_a_prefilled_learner(reg):
    budget = Budget(max_trials=3, max_steps=300)
    params = {"decoder": "864", "initial_weights": "prefill", "noise": 0.0, "force": BANG_BANG}
    a, b = (rig_run(reg, "ase-ace", budget, seed=s, learner_params=params)[0] for s in (0, 1))
    assert [t["steps"] for t in a["trials"]] == [t["steps"] for t in b["trials"]]
    c = rig_run(reg, "ase-ace", budget, seed=1, learner_params=dict(params, noise=0.5))[0]
    assert [t["steps"] for t in c["trials"]] != [t["steps"] for t in a["trials"]]


def test_the_rig_preset_is_chapter_5s_settings():
    assert problems(AseAce, AseAce.parameters, "learner 'ase-ace'") == []
    assert apply(AseAce, RIG, {}, "learner") == {
        "decoder": "864", "force": 0.08, "update_queue": 200, "initial_weights": "random",
        "collapse_prediction": "box", "noise": 0.0, "reset_ace_traces": False}


CASES = {
    "rig-preset-864": dict(preset=RIG, budget=Budget(max_trials=6, max_steps=300)),
    "rig-preset-162": dict(preset=RIG, learner_params={"decoder": "rig162"}),
    "queue-5-stop-after-3": dict(preset=RIG, learner_params={"update_queue": 5, "stop_learning_after": 3,
                                                             "reset_ace_traces": True}),
    "prefill-noisy-750": dict(learner_params={"decoder": "750", "initial_weights": "prefill", "noise": 0.3,
                                              "force": 0.08, "update_queue": 40, "collapse_prediction": "box"}),
    "flops": dict(preset=RIG, learner_params={"stop_learning_after": 3},
                  budget=Budget(max_trials=500, max_steps=100_000, max_flops=80_000)),
}


@pytest.mark.parametrize("case", CASES.values(), ids=CASES.keys())
def test_kernel_equals_step_by_step_with_every_option(reg, case):
    case = dict(case)
    case.setdefault("budget", Budget(max_trials=8, max_steps=200))
    with mock.patch.object(ase_ace, "NOISE_BLOCK", 37):
        fast, kernel = rig_run(reg, "ase-ace-recorded", **case)
        slow, stepped = rig_run(reg, "ase-ace-stepped", **case)
    assert fast["trials"] == slow["trials"]
    assert fast["stop_reason"] == slow["stop_reason"]
    assert (fast["stop_reason"] == "flops") == (case["budget"].max_flops is not None)
    assert fast["metrics"]["flops"] == slow["metrics"]["flops"]
    for name in ("w", "v", "e", "xbar", "queue", "mem"):
        np.testing.assert_array_equal(getattr(kernel, name), getattr(stepped, name))
    assert fast["metrics"]["total_steps"] > 40
    assert kernel.v.any() == any(t["ended"] == "collapse" for t in fast["trials"])  # learned from each collapse


@pytest.mark.parametrize("params, message", [
    ({"update_queue": "-1"}, "bad value -1 for parameter 'update_queue' of learner 'ase-ace': must be >= 0"),
    ({"collapse_prediction": "one"}, "parameter 'collapse_prediction' of learner 'ase-ace': must be one of zero, box"),
    ({"stop_learning_after": "1.5"}, "parameter 'stop_learning_after' of learner 'ase-ace'"),
    ({"prefill_beyond": "0"}, "bad value 0.0 for parameter 'prefill_beyond' of learner 'ase-ace': must be > 0.0"),
])
def test_bad_rig_options_are_one_clear_line(reg, params, message):
    with pytest.raises(HarnessError) as err:
        rig_run(reg, "ase-ace", Budget(max_trials=1, max_steps=10), learner_params=params)
    assert message in str(err.value) and "\n" not in str(err.value)


TASKS = ROOT / "tasks" / "control"
#: Each figure's task file and its decoder (appendix D's tables).
FIGURES = {"fig5.5-rig162": "rig162", "fig5.6-rig750": "750", "fig5.7-rig1296": "1296", "fig5.8-rig864": "864",
           "fig5.3-learning-off": "864"}


def test_the_chapter5_task_files_are_the_thesis_settings():
    """30 runs and 30 held out (REPRODUCTION.md's seed rule) of 400,000 learner samples (figure 5.3's
    1,000,000) or 500 trials (section 5.3) through the rig's default start (its trial cycle), preset rig, no
    trial cut short."""
    for stem, decoder in FIGURES.items():
        jobs = load(TASKS / f"{stem}.toml")
        assert [j.spec.seed for j in jobs] == [*range(30), *range(5000, 5030)]
        for job in jobs:
            spec = job.spec
            assert (spec.plant, spec.learner, spec.preset, spec.start) == ("rig", "ase-ace", RIG, None)
            assert spec.learner_params["decoder"] == decoder and not spec.stop_on_success
            samples = 1_000_000 if stem == "fig5.3-learning-off" else 400_000  # (its note: past 200 collapses)
            assert (spec.budget.max_samples, spec.budget.max_trials, spec.budget.max_steps) == (samples, 500, 400_000)
            assert spec.learner_params.get("stop_learning_after") == (200 if stem == "fig5.3-learning-off" else None)


def test_the_imperfections_task_turns_each_off_in_turn():
    """Each variant's rig has exactly its imperfection off (read from the packed rig), the first
    variant is figure 5.8's runs."""
    from poleharness.plugins.rig import physics as rig

    def imperfections(plant_params) -> dict[str, bool]:
        p = Rig(**plant_params).packed()
        return {"friction": p[rig.FRICTION_ON] != 0.0, "noise": bool(p[rig.NOISE:rig.NOISE + 4].all()),
                "drift": bool(p[rig.DRIFT:rig.ADC_ON:5].all()), "adc": p[rig.ADC_ON] != 0.0,
                "delay": p[rig.DELAY_F] + p[rig.DELAY_N] * p[rig.DT] > 0.0}

    jobs = load(TASKS / "rig864-imperfections.toml")
    variants = {j.entry_label: j.spec for j in jobs if j.spec.seed == 0}
    assert len(jobs) == 3 * len(variants)
    figure = load(TASKS / "fig5.8-rig864.toml")[0].spec
    assert variants["all on"] == figure
    everything = imperfections({})
    assert all(everything.values())
    off = {label: {k for k, on in imperfections(spec.plant_params).items() if not on}
           for label, spec in variants.items()}
    assert off == {"all on": set(), "no friction": {"friction"}, "no sensor noise": {"noise"},
                   "no sensor drift": {"drift"}, "no ADC quantisation": {"adc"}, "no control delay": {"delay"},
                   "ideal (all off)": set(everything), "a full period of delay": set()}
    assert Rig(**variants["a full period of delay"].plant_params).packed()[rig.DELAY_N] == 1
