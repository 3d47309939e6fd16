"""The rig's trial cycle (section 5.3.1; harness/plugins/rig/cycle.py) and the --max-samples budget."""

from __future__ import annotations

import csv
import math

import numpy as np
import pytest

from poleharness.budget import Budget
from poleharness.engine.run import execute
from poleharness.engine.setup import RunSpec
from poleharness.engine.trajectory import trajectory
from poleharness.errors import HarnessError
from poleharness.learner import OnlineLearner
from poleharness.plant import LEARNER_PHASE
from poleharness.plugins.rig.cycle import ABORTS, PHASES
from poleharness.plugins.rig.physics import TABLE_E1
from poleharness.plugins.rig.rig import Rig
from poleharness.registry.manager import Registry
from poleharness.results import validate

from helpers.ase_ace_doubles import Stepped
from helpers.registries import registry_with

CMD = ["test"]
ASE = {"decoder": "864", "force": 0.08}  # table D.3's decoder, the bang-bang torque of section 5.2.1


class Recording(OnlineLearner):
    """A bang-bang learner (seeded coin flips) that records every call the harness makes of it,
    and the rig's true state whenever it is asked to act; no kernel: step by step."""

    name = "recording"
    description = "records its calls"
    parameters = ()
    default_start = "cycle"
    calls: list[tuple] = []

    def start_trial(self, state):
        Recording.calls.append(("start", tuple(state)))

    def act(self, state):
        Recording.calls.append(("act", tuple(state), tuple(self.plant.true_state())))
        return 0.08 if self.rng.random() < 0.5 else -0.08

    def learn(self, reward, next_state, failed):
        Recording.calls.append(("learn", reward, tuple(next_state), failed))


@pytest.fixture(scope="module")
def reg() -> Registry:
    return registry_with(Recording, Stepped)


#: `run`'s budget unless a test gives its own.
RUN_BUDGET = Budget(max_trials=4, max_steps=1000)


def run(reg, learner="ase-ace", params=ASE, budget=RUN_BUDGET, **kw) -> dict:
    doc = execute(RunSpec(plant="rig", learner=learner, budget=budget, learner_params=params, **kw), reg, CMD)
    validate(doc)
    return doc


def runs_of(phases) -> list[str]:
    """The phases in order, each run of equal ones once."""
    return [p for i, p in enumerate(phases) if i == 0 or phases[i - 1] != p]


def test_the_cycle_is_the_rigs_default_start_and_its_phases_come_in_order(reg):
    Recording.calls.clear()
    s, rows = trajectory(RunSpec(plant="rig", learner="recording", budget=Budget(1, 1000)), reg, 1000)
    assert s.start_name == "cycle"
    assert runs_of([r.phase for r in rows]) == list(PHASES)  # hang, kick, swing, catch, learn, park, pause
    first, handed = rows[0], next(i for i, r in enumerate(rows) if r.phase == LEARNER_PHASE) - 1
    assert first.true[0] == pytest.approx(math.pi, abs=0.01) and abs(first.true[2]) < 1e-3  # hanging at rest mid-track
    up = rows[handed]  # the catch's last sample: upright, still and centred (the defaults' thresholds)
    assert abs(up.state[0]) < math.radians(2) and abs(up.state[1]) < 0.5 and abs(up.state[2]) < 0.05
    assert abs(up.state[3]) < 0.1
    learn = [r for r in rows if r.phase == LEARNER_PHASE]
    assert Rig().failed(learn[-1].state) and not any(Rig().failed(r.state) for r in learn[:-1])  # out at the end
    # the learner acts once per sample of its phase and only then: on the state handed over,
    # then on each of its own phase's states; the rig's true state is the row's
    acts = [c for c in Recording.calls if c[0] == "act"]
    assert Recording.calls[0] == ("start", up.state)
    assert [a[1] for a in acts] == [up.state] + [r.state for r in learn[:-1]]
    assert [a[2] for a in acts] == [rows[handed].true] + [r.true for r in learn[:-1]]
    assert [c[3] for c in Recording.calls if c[0] == "learn"] == [False] * (len(learn) - 1) + [True]
    assert {abs(r.u) for r in learn} == {0.08}
    # the park ends at rest: the pendulum hanging, still
    last_park = [r for r in rows if r.phase == "park"][-1]
    assert abs(last_park.state[1]) < 0.1 and abs(last_park.state[3]) < 0.01
    assert abs(math.cos(last_park.true[0]) + 1.0) < 1e-3
    # the catch commands table E.1's feedback on the measured state (the rig clips it at 0.4 N m)
    catch = [i for i, r in enumerate(rows) if r.phase == "catch"]
    assert [rows[i].u for i in catch] == pytest.approx([float(np.dot(TABLE_E1, rows[i - 1].state)) for i in catch])


def test_a_run_reports_learning_time_and_rig_time_and_calls_the_learner_only_in_its_phase(reg):
    Recording.calls.clear()
    doc = run(reg, "recording", {}, Budget(max_trials=3, max_steps=1000))
    trials, m = doc["trials"], doc["metrics"]
    assert [t["ended"] for t in trials] == ["collapse"] * 3
    assert [list(t["phases"]) for t in trials] == [list(PHASES)] * 3
    assert all(t["phases"][LEARNER_PHASE] == t["steps"] and t["park"] == "rest" for t in trials)
    assert sum(c[0] == "act" for c in Recording.calls) == m["total_steps"] == sum(t["steps"] for t in trials)
    assert [c[1] for c in Recording.calls if c[0] == "start"] == [tuple(t["start_state"]) for t in trials]
    assert m["learning_s"] == pytest.approx(m["total_steps"] * 0.02)
    assert m["rig_s"] == pytest.approx(sum(sum(t["phases"].values()) for t in trials) * 0.02)
    assert m["rig_s"] > 10 * m["learning_s"]  # early on, the kicks, catches and parks take most of the rig's time


@pytest.mark.parametrize(("plant_params", "reason"), [
    ({"kick_torque": 0.1}, ABORTS[1]),             # too weak: the pendulum never rises to the catch
    ({"kick_push_s": 0.2}, ABORTS[2]),             # too strong: past upright, the catch loses it
    ({"kick_push_s": 0.3}, ABORTS[4]),             # far too strong: the carriage trips the cut-out
    ({"catch_timeout": 0.1}, ABORTS[3]),
])
def test_a_failed_catch_aborts_the_trial_without_the_learner(reg, plant_params, reason):
    Recording.calls.clear()
    doc = run(reg, "recording", {}, Budget(max_trials=2, max_steps=1000), plant_params=plant_params)
    assert [(t["ended"], t["aborted_reason"], t["steps"]) for t in doc["trials"]] == [("aborted", reason, 0)] * 2
    assert Recording.calls == [] and doc["stop_reason"] == "max_trials"
    assert doc["metrics"]["learning_s"] == 0.0 and doc["metrics"]["rig_s"] > 0.0
    parked = reason != ABORTS[4]  # after a cut-out the motor is off: no park, the next trial restarts the rig
    assert all(("park" in t["phases"]) == parked == ("park" in t) for t in doc["trials"])


@pytest.mark.parametrize("learner", ["ase-ace", "ase-ace-stepped"])
def test_max_samples_is_the_learners_samples_exactly(reg, learner):
    doc = run(reg, learner, budget=Budget(max_trials=500, max_steps=1000, max_samples=120))
    assert doc["stop_reason"] == "samples" and doc["budget"]["max_samples"] == 120
    assert doc["metrics"]["total_steps"] == 120 == sum(t["phases"].get(LEARNER_PHASE, 0) for t in doc["trials"])
    last = doc["trials"][-1]  # cut by the budget (no park follows), or a collapse on the budget's last sample
    assert (last["ended"], "park" in last["phases"]) in (("samples", False), ("collapse", True))


def test_max_samples_on_a_plant_without_a_cycle_and_budget_records(reg):
    doc = execute(RunSpec(plant="barto", learner="ase-ace", budget=Budget(max_trials=500, max_steps=100_000,
                                                                             max_samples=777)), reg, CMD)
    validate(doc)
    assert doc["stop_reason"] == "samples" and doc["metrics"]["total_steps"] == 777
    assert doc["trials"][-1]["ended"] == "samples" and "learning_s" not in doc["metrics"]
    assert "max_samples" not in Budget(1, 1).to_dict()  # runs without it keep their run ids
    with pytest.raises(HarnessError, match="--max-samples must be a whole number, got 1.5"):
        Budget(1, 1, max_samples=1.5)
    with pytest.raises(HarnessError, match="--max-samples must be positive, got 0"):
        Budget(1, 1, max_samples=0)


def test_the_compiled_path_equals_step_by_step_and_a_run_is_a_function_of_its_seed(reg):
    budget = Budget(max_trials=6, max_steps=1000)
    fast, slow = run(reg, "ase-ace", budget=budget, seed=3), run(reg, "ase-ace-stepped", budget=budget, seed=3)
    def key(d):
        return [(t["steps"], t["ended"], t["phases"], t["start_state"], t["flops"]) for t in d["trials"]]
    assert key(fast) == key(slow)
    assert key(run(reg, "ase-ace", budget=budget, seed=3)) == key(fast)
    assert key(run(reg, "ase-ace", budget=budget, seed=4)) != key(fast)  # other initial ASE weights
    assert key(run(reg, "ase-ace", budget=budget, seed=3, plant_params={"rig_seed": 1})) != key(fast)


def test_direct_starts_stay(reg):
    doc = run(reg, "ase-ace", start="upright", budget=Budget(max_trials=2, max_steps=1000))
    assert all("phases" not in t for t in doc["trials"]) and "rig_s" not in doc["metrics"]
    assert doc["trials"][0]["start_state"] == [0.0, 0.0, 0.0, 0.0]


def test_trajectory_cli_writes_every_phase_with_measured_and_true_states(cli, tmp_path):
    path = tmp_path / "cycle.csv"
    r = cli("trajectory", "--plant", "rig", "--learner", "ase-ace", "--param", "decoder=864", "--param", "force=0.08",
            "--steps", "1000", "--out", str(path), "--json")
    assert r.code == 0, r.err
    rows = list(csv.reader(path.open()))
    names = ["theta", "theta_dot", "x", "x_dot"]
    assert rows[0] == ["t", *names, "u", "phase", *(f"true_{n}" for n in names)]
    assert runs_of([row[6] for row in rows[1:]]) == list(PHASES)
    assert r.json()["collapsed"] and r.json()["rows"] == len(rows) - 1
    t = [float(row[0]) for row in rows[1:]]
    assert t == pytest.approx([0.02 * (i + 1) for i in range(len(t))])
    measured, true = (np.array([[float(v) for v in row[a:b]] for row in rows[1:]]) for a, b in ((1, 5), (7, 11)))
    assert 0 < np.abs(measured[:, 2] - true[:, 2]).max() < 0.01  # the sensors' noise and drift, within a cm


def test_a_task_file_sets_max_samples(tmp_path):
    from poleharness.bench.suite import load

    path = tmp_path / "fig58.toml"
    path.write_text('kind = "control"\nplant = "rig"\nlearner = "ase-ace"\nseeds = 1\nmax_samples = 400000\n')
    (job,) = load(path)
    assert job.spec.budget.max_samples == 400_000
    path.write_text('kind = "control"\nplant = "rig"\nlearner = "ase-ace"\nmax_samples = 0.5\n')
    with pytest.raises(HarnessError, match="max_samples"):
        load(path)


def test_run_cli_max_samples(cli, tmp_path):
    r = cli("run", "--plant", "rig", "--learner", "ase-ace", "--param", "decoder=864", "--param", "force=0.08",
            "--max-samples", "50", "--out", str(tmp_path), "--json")
    assert r.code == 0, r.err
    doc = r.json()
    assert doc["stop_reason"] == "samples"
    assert doc["metrics"]["total_steps"] == 50 and doc["budget"]["max_samples"] == 50
    r = cli("run", "--plant", "rig", "--learner", "ase-ace", "--max-samples", "0", "--out", str(tmp_path))
    assert r.code == 2 and r.err.strip().splitlines() == ["error: --max-samples must be positive, got 0"]
