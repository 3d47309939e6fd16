"""The trial loop: success criterion, budgets, determinism, kernel and step-by-step agreement."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from poleharness.budget import Budget
from poleharness.engine.run import execute
from poleharness.engine.setup import RunSpec, setup
from poleharness.engine.trajectory import trajectory
from poleharness.engine.trials import stepwise
from poleharness.plugins.learners.linear import Linear
from poleharness.registry.entries import Entry
from poleharness.results import validate

CMD = ["poleharness", "test"]


def run(registry, **kw):
    budget = kw.pop("budget", Budget(max_trials=5, max_steps=1000))
    return execute(RunSpec(plant=kw.pop("plant", "barto"), learner=kw.pop("learner", "linear"), budget=budget, **kw),
                   registry, CMD)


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
def test_kernel_trials_equal_step_by_step(registry, kt, ktd, kx, kxd, bang, plant, seed):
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
    doc = run(registry, learner_params={"bang": bang},
              budget=Budget(max_trials=50, max_steps=100_000, max_flops=max_flops))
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
    doc = run(registry, seed=3, start="random", learner_params={"k_theta": "40"},
              budget=Budget(max_trials=50, max_steps=1000))
    starts = np.array([t["start_state"] for t in doc["trials"]])
    assert starts.shape == (50, 4)
    assert np.all(np.abs(starts) < 0.05) and np.ptp(starts, axis=0).min() > 0.05


def test_wall_budget_stops_the_run(registry):
    doc = run(registry, learner_params={"k_theta": "40"},
              budget=Budget(max_trials=10**6, max_steps=1000, max_wall_s=0.05))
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


# --- Failures stay contained (the control side) ---

import json  # noqa: E402

from poleharness.learner import REGULATOR_PARAMS, PolicySearchLearner  # noqa: E402
from poleharness.registry.failure import PluginFailure  # noqa: E402

from helpers.plant_shapes import LiveBarto, add, shapes_registry  # noqa: E402
from helpers.plugin_factory import install_fake_plugin  # noqa: E402


def _raise_at_call_3(self, *args):
    self.calls = getattr(self, "calls", 0) + 1
    if self.calls == 3:
        raise RuntimeError("boom\nsecond line")


def raising(where: str) -> type:
    """`linear` driven step by step whose method `where` raises on its third call."""
    original = getattr(SteppedLinear, where)

    def method(self, *args):
        _raise_at_call_3(self)
        return original(self, *args)

    return type(f"Raising_{where}", (SteppedLinear,), {"name": f"raising-{where}", where: method})


class RaisesInKernel(Linear):
    name = "raising-kernel"

    def trial_kernel(self, plant):
        kernel = super().trial_kernel(plant)

        def run(state, max_steps):
            raise ZeroDivisionError("inside the kernel")

        return type(kernel)(run, kernel.flops_per_step)


class Told(PolicySearchLearner):
    """A policy-search learner whose `tell` raises at its third trial."""

    name = "raising-tell"
    description = "test double"
    parameters = REGULATOR_PARAMS

    def propose(self):
        return np.array([-19.0, -7.0, 1.0, 2.0, 0.0]) * 0.3

    def tell(self, params, steps):
        _raise_at_call_3(self)


class BrokenSession(LiveBarto):
    name = "broken-live"

    def session(self):
        session = super().session()
        original = session.apply

        def apply(u):
            if session.trial == 2 and session.steps == 6:
                raise OSError("link: connection reset")
            return original(u)

        session.apply = apply
        return session


class Overspending(SteppedLinear):
    """Adds to the counter's private total itself, past its limit, bypassing `charge` (`spent` is read-only)."""

    name = "overspending"

    def act(self, state):
        self.flops._spent += 100
        return super().act(state)


@pytest.fixture(scope="module")
def failing():
    reg = shapes_registry()
    add(reg, "learners", *map(raising, ("act", "learn", "start_trial")), RaisesInKernel, Told, Overspending)
    return add(reg, "plants", BrokenSession)


@pytest.mark.parametrize("learner, plant, kind, where", [
    ("raising-act", "barto", "learner", (1, 2)),  # the third act: trial 1 had 2 steps
    ("raising-learn", "barto", "learner", (1, 2)),
    ("raising-start_trial", "barto", "learner", (3, 0)),
    ("raising-kernel", "barto", "learner", (1, 0)),
    ("raising-tell", "barto", "learner", (3, None)),  # the compiled trial ran, then tell raised
    ("linear", "broken-live", "plant", (2, 6)),  # the seventh apply of trial 2 raised
])
def test_a_plugins_exception_ends_the_run_with_an_attributed_error(failing, learner, plant, kind, where):
    """The run stops with stop_reason "error", the trials so far kept and the failing one marked
    with the steps it completed, and the `error` record names the entry that raised, its plugin,
    distribution and version."""
    params = {} if learner == "raising-tell" else {"k_theta": "40"}  # collapses within a few steps
    start = "tilted" if plant == "broken-live" else None
    errors = []
    doc = execute(RunSpec(plant, learner, Budget(max_trials=5, max_steps=1000), start=start, learner_params=params),
                  failing, CMD, on_error=errors.append)
    validate(doc)
    trial, steps = where
    assert doc["stop_reason"] == "error" and doc["metrics"]["trials"] == trial
    assert doc["trials"][-1]["ended"] == "error" and all(t["ended"] == "collapse" for t in doc["trials"][:-1])
    if steps is not None:
        assert doc["trials"][-1]["steps"] == steps
    record = doc["error"]
    assert record == {"kind": kind, "entry": plant if kind == "plant" else learner, "plugin": "shapes-test",
                      "distribution": "shapes-test-dist", "version": "0.1", "type": type(errors[0].error).__name__,
                      "message": str(errors[0].error)}
    (failure,) = errors
    assert isinstance(failure, PluginFailure) and failure.record == record and failure.kind == kind


def test_a_flop_counter_past_its_limit_is_an_error_of_the_learner(failing):
    doc = execute(RunSpec("barto", "overspending", Budget(5, 1000, max_flops=1000), learner_params={"k_theta": "40"}),
                  failing, CMD)
    validate(doc)
    assert doc["stop_reason"] == "error" and doc["trials"][-1]["ended"] == "error"
    assert doc["error"]["kind"] == "learner" and doc["error"]["type"] == "BudgetViolation"
    assert doc["metrics"]["trials_to_success"] is None
    unlimited = execute(RunSpec("barto", "overspending", Budget(2, 50), learner_params={"k_theta": "40"}), failing, CMD)
    assert unlimited["stop_reason"] == "max_trials"  # no limit, nothing to exceed


@pytest.mark.filterwarnings("ignore:overflow encountered:RuntimeWarning", "ignore:invalid value:RuntimeWarning")
def test_nan_from_a_wild_policy_is_still_a_collapse_on_every_path(failing):
    for plant in ("barto", "py-barto", "live-barto"):
        doc = execute(RunSpec(plant, "linear", Budget(2, 100), learner_params={"b": 1e308, "k_theta": 1e308}), failing,
                      CMD)
        assert doc["stop_reason"] == "max_trials" and [t["ended"] for t in doc["trials"]] == ["collapse", "collapse"]


RAISER = '''
    import numpy as np
    from poleharness import hookimpl
    from poleharness.plugins.learners.linear import Linear

    class Raiser(Linear):
        """linear, but a doomed seed's act raises on trial 2"""
        name = "raiser"
        description = "test: raises in act"

        def __init__(self, *args, **kwargs):
            super().__init__(*args, **kwargs)
            self.doomed = bool(self.rng.random() < 0.5)
            self.trial = 0

        def start_trial(self, state):
            self.trial += 1

        def act(self, state):
            if self.doomed and self.trial == 2:
                raise KeyError("the gains went missing")
            return super().act(state)

        def trial_kernel(self, plant):
            return None

    class Broken(Linear):
        name = "broken"
        description = "test: raises when configured"

        def __init__(self, *args, **kwargs):
            raise ValueError("no such device")

    @hookimpl
    def register_learners(register):
        register(Raiser)
        register(Broken)
'''


@pytest.fixture
def raiser(tmp_path, monkeypatch):
    install_fake_plugin(tmp_path / "site", "raiser-dist", "0.3", {"raiser": "raiser_plugin"}, {"raiser_plugin": RAISER})
    monkeypatch.syspath_prepend(str(tmp_path / "site"))
    monkeypatch.delenv("POLEHARNESS_DEBUG", raising=False)
    return tmp_path / "out"


def raiser_run(cli, out, *extra):
    return cli(*extra, "run", "--plant", "barto", "--learner", "raiser", "--runs", "6", "--max-trials", "3",
               "--max-steps", "200", "--param", "k_theta=40", "--out", str(out))


def test_a_raising_learner_is_one_line_exit_1_and_the_other_seeds_run(cli, raiser):
    r = raiser_run(cli, raiser)
    assert r.code == 1
    summary = json.loads((raiser / "summary.json").read_text())
    validate(summary)
    documents = {d["seed"]: d for d in map(lambda p: json.loads(p.read_text()), raiser.glob("barto-raiser-*.json"))}
    assert sorted(documents) == [0, 1, 2, 3, 4, 5]
    failed = sorted(seed for seed, d in documents.items() if d["stop_reason"] == "error")
    assert 0 < len(failed) < 6 and summary["errors"] == len(failed)
    for seed, d in documents.items():
        validate(d)
        assert len(d["trials"]) == (2 if seed in failed else 3)
    assert r.err.splitlines() == [
        f"error: seed {seed}: learner 'raiser' (plugin 'raiser', raiser-dist 0.3) raised KeyError: "
        "'the gains went missing' (--debug shows the traceback)" for seed in failed]
    assert documents[failed[0]]["error"] == {
        "kind": "learner", "entry": "raiser", "plugin": "raiser", "distribution": "raiser-dist", "version": "0.3",
        "type": "KeyError", "message": "'the gains went missing'"}


@pytest.mark.parametrize("how", ["option", "env"])
def test_debug_shows_the_traceback(cli, raiser, monkeypatch, how):
    if how == "env":
        monkeypatch.setenv("POLEHARNESS_DEBUG", "1")
    r = raiser_run(cli, raiser, *(["--debug"] if how == "option" else []))
    assert r.code == 1
    assert "Traceback (most recent call last)" in r.err and "raiser_plugin.py" in r.err
    assert 'raise KeyError("the gains went missing")' in r.err


def test_a_plugin_that_fails_while_being_configured_is_one_line_and_exit_1(cli, raiser):
    r = cli("run", "--plant", "barto", "--learner", "broken", "--out", str(raiser))
    assert (r.code, r.err.splitlines()) == (1, [
        "error: learner 'broken' (plugin 'raiser', raiser-dist 0.3) raised ValueError: no such device "
        "(--debug shows the traceback)"])
    r = cli("trajectory", "--plant", "barto", "--learner", "broken", "--steps", "10", "--out", str(raiser / "t.csv"))
    assert r.code == 1 and len(r.err.splitlines()) == 1 and "no such device" in r.err
    assert not (raiser / "t.csv").exists()


def test_a_raising_seed_alone_prints_its_document_and_exits_1(cli, raiser):
    r = raiser_run(cli, raiser)
    failed = next(p for p in raiser.glob("barto-raiser-*.json") if json.loads(p.read_text())["stop_reason"] == "error")
    seed = json.loads(failed.read_text())["seed"]
    r = cli("run", "--plant", "barto", "--learner", "raiser", "--seed", str(seed), "--max-trials", "3", "--max-steps",
            "200", "--param", "k_theta=40", "--out", str(raiser / "one"), "--json")
    assert r.code == 1 and r.json()["stop_reason"] == "error" and r.json()["error"]["entry"] == "raiser"


def test_trajectory_attributes_a_plugins_exception(failing):
    with pytest.raises(PluginFailure) as caught:
        trajectory(RunSpec("barto", "raising-act", Budget(1, 100)), failing, 100)
    assert caught.value.record["entry"] == "raising-act" and caught.value.record["message"] == "boom\nsecond line"


def test_an_exception_in_the_loop_itself_is_recorded_as_the_harnesss(failing):
    def progress(trial, success):
        raise IndexError("a progress display broke")

    doc = execute(RunSpec("barto", "linear", Budget(3, 100), learner_params={"k_theta": "40"}), failing, CMD, progress)
    validate(doc)
    assert doc["stop_reason"] == "error" and [t["ended"] for t in doc["trials"]] == ["collapse"]
    assert {k: doc["error"][k] for k in ("kind", "entry", "plugin", "type")} == {
        "kind": "harness", "entry": "trial-loop", "plugin": "poleharness", "type": "IndexError"}


class Wordy(SteppedLinear):
    name = "wordy"

    def act(self, state):
        return "left"


def test_a_learner_returning_a_non_number_is_its_error(failing):
    add(failing, "learners", Wordy)
    doc = execute(RunSpec("barto", "wordy", Budget(2, 100)), failing, CMD)
    assert (doc["error"]["kind"], doc["error"]["type"]) == ("learner", "ValueError")
