"""The rig's own trial cycle over the link (protocol version 3, CATCH): the phases of section 5.3.1
run on the rig (the served or in-process simulated one, `rig_cycle`'s compiled phases), the learner
acts only from the hand-over, and the run records learning time and total rig time from the phase
times the rig reports, as the `rig` plant's own cycle does. Loopback (127.0.0.1) and lockstep,
except one short real-time session."""

from __future__ import annotations

import time

import pytest

from poleharness.budget import Budget
from poleharness.engine.run import execute
from poleharness.engine.setup import RunSpec
from poleharness.plugins.learners.linear import Linear
from poleharness.plugins.rig.physics import TABLE_E1
from poleharness.plugins.rig.server import Faults
from poleharness.registry.manager import Registry
from poleharness.results import validate

from helpers.plant_shapes import add

#: Table E.1's gains, and none (the pendulum falls: collapses, so parks, in every trial).
E1 = dict(zip(("k_theta", "k_theta_dot", "k_x", "k_x_dot"), TABLE_E1, strict=True))
NONE = dict.fromkeys(E1, 0.0)
#: A shorter park and pause than the defaults (15-30 s of park), so real-time sessions stay short.
QUICK = {"park_timeout": 0.4, "pause_s": 0.1}


class Acts(Linear):
    """The linear feedback, recording every state it acts on (the run's learner first)."""

    name = "linear-acts"
    made: list = []

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.acted: list = []
        Acts.made.append(self)

    def act(self, state):
        self.acted.append(tuple(float(v) for v in state))
        return super().act(state)


@pytest.fixture(scope="module")
def reg() -> Registry:
    return add(Registry.load(strict=True), "learners", Acts)


def cycle_run(reg, plant: str, gains: dict, trials: int = 3, steps: int = 200, keep_going: bool = True,
              **plant_params) -> dict:
    Acts.made = []
    spec = RunSpec(plant=plant, learner="linear-acts", budget=Budget(max_trials=trials, max_steps=steps), seed=3,
                   start="cycle", plant_params=plant_params, learner_params=gains, stop_on_success=not keep_going)
    document = execute(spec, reg, ["test"])
    validate(document)
    return document


def shape(document: dict) -> list[tuple]:
    return [(t["steps"], t["ended"], t.get("aborted_reason"), t["phases"], t.get("park"), t["start_state"])
            for t in document["trials"]]


@pytest.mark.parametrize("where", ["sim", "tcp"])
def test_the_rigs_cycle_over_the_link_is_the_rig_plants_cycle(reg, serve, where):
    """With the pendulum left to fall, every trial is catch, hand-over, collapse, park and pause;
    over the link (in lockstep, the phases run by the rig) each trial is the `rig` plant's cycle
    trial for trial — the phases' samples, the park's end, the handed-over start — and the run's
    learning time and rig time are the same; the learner acted on the learner's phase's states
    only (one act a learner step, the first on the hand-over state)."""
    address = "sim:" if where == "sim" else serve(lockstep=True).address
    linked = cycle_run(reg, "rig-link", NONE, address=address)
    acted = Acts.made[0].acted
    local = cycle_run(reg, "rig", NONE, rig_seed=linked["link"]["rig_seed"])
    assert shape(linked) == shape(local) and len(linked["trials"]) == 3
    for t in linked["trials"]:
        assert t["ended"] == "collapse" and list(t["phases"]) == ["hang", "kick", "swing", "catch", "learn", "park",
                                                                    "pause"]
        assert t["phases"]["learn"] == t["steps"] and t["park"] == "rest"
    assert {k: linked["metrics"][k] for k in ("learning_s", "rig_s")} == {k: local["metrics"][k]
                                                                          for k in ("learning_s", "rig_s")}
    assert linked["metrics"]["learning_s"] == linked["metrics"]["total_steps"] * 0.02
    assert linked["metrics"]["rig_s"] > 10 * linked["metrics"]["learning_s"]  # the parks take seconds
    assert len(acted) == linked["metrics"]["total_steps"]
    assert acted[0] == tuple(linked["trials"][0]["start_state"])  # the learner's first act: the hand-over


def test_a_catch_the_rig_aborts_is_an_aborted_trial_with_its_phases(reg, serve):
    """A kick too weak to lift the pendulum: the rig answers ABORTED after its swing timed out and
    it parked; the trial is aborted with the rig's reason, its phases (park and pause included)
    and how the park ended, as the `rig` plant's cycle records them, and the learner never acts."""
    weak = {"kick_torque": 0.1, **QUICK}
    server = serve(lockstep=True, **weak)
    linked = cycle_run(reg, "rig-link", E1, trials=2, address=server.address)
    assert Acts.made[0].acted == []
    local = cycle_run(reg, "rig", E1, trials=2, rig_seed=linked["link"]["rig_seed"], **weak)
    reason = "the rig's catch: kick: the pendulum did not rise to the catch"
    assert [t["aborted_reason"] for t in linked["trials"]] == [reason, reason]
    assert [row[:2] + row[3:] for row in shape(linked)] == [row[:2] + row[3:] for row in shape(local)]
    assert linked["trials"][0]["park"] == "timeout"  # QUICK's 0.4 s park_timeout
    assert set(linked["trials"][0]["phases"]) == {"hang", "kick", "swing", "park", "pause"}
    assert linked["metrics"]["learning_s"] == 0.0 and linked["metrics"]["rig_s"] == local["metrics"]["rig_s"] > 0


def test_in_real_time_the_rigs_phases_take_their_time_before_the_hand_over(reg, serve):
    """Over TCP in real time the rig's catch takes its samples' time before S 0 and its park and
    pause theirs before PARKED: the run lasts at least the rig time it records (a strict bound a
    loaded machine cannot break: it can only make the run slower). The phase counts are the
    `rig` plant's (no command missed its period: the client's tolerances are generous, `late`
    0.5 s, as real time is not what is compared)."""
    server = serve(**QUICK)
    t0 = time.perf_counter()
    linked = cycle_run(reg, "rig-link", NONE, trials=1, address=server.address, late=0.5)
    wall = time.perf_counter() - t0
    local = cycle_run(reg, "rig", NONE, trials=1, rig_seed=linked["link"]["rig_seed"], **QUICK)
    assert linked["link"]["deadline_misses"] == linked["link"]["late_samples"] == 0
    assert shape(linked) == shape(local) and linked["trials"][0]["ended"] == "collapse"
    assert wall >= linked["metrics"]["rig_s"] > linked["metrics"]["learning_s"] > 0


def test_a_fault_in_the_learners_phase_aborts_the_trial_and_the_rig_parks_before_the_next_catch(reg, serve):
    """A garbled sample (the rig's 6th streamed sample: S 5 of the first trial) in the learner's
    phase: the trial is aborted (not a collapse), the client parks the rig (its park program runs on
    the rig) and the next trial's CATCH starts a full cycle; the learner acted on the samples of its
    phase only (S 0 to S 4 of the first trial: 4 steps, the act on S 4 not one, as S 5 was bad)."""
    server = serve(lockstep=True, faults=Faults(garble=frozenset({5})))
    linked = cycle_run(reg, "rig-link", NONE, address=server.address)
    first, *rest = linked["trials"]
    assert (first["steps"], first["ended"]) == (4, "aborted") and first["aborted_reason"].startswith("garbled line")
    assert list(first["phases"]) == ["hang", "kick", "swing", "catch", "learn"]  # its park is not counted
    assert [t["ended"] for t in rest] == ["collapse", "collapse"] and all(t["park"] == "rest" for t in rest)
    assert server.core.counts["parks"] == 3 and linked["link"]["garbled_lines"] == 1
    assert len(Acts.made[0].acted) == linked["metrics"]["total_steps"] + 1
