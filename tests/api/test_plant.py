"""Plants of every shape: a live-only plant (a session, no `step_one`), a plain-Python `step_one`,
and default starts, each running every kind of learner with the compiled `barto`'s trials; a
trial the live session aborts is recorded, not learned from."""

from __future__ import annotations

import math

import numpy as np
import pytest

from poleharness.budget import Budget
from poleharness.engine.run import execute
from poleharness.engine.setup import RunSpec
from poleharness.plant import Plant, Start
from poleharness.plugins.plants.barto import Barto
from poleharness.registry.registration import check
from poleharness.results import validate

from helpers.plant_shapes import LiveBarto, PyBarto, py_step, shapes_registry


@pytest.fixture(scope="module")
def reg():
    return shapes_registry()


def shape_run(reg, plant, learner, on_note=None, **kw):
    budget = kw.pop("budget", Budget(max_trials=4, max_steps=300))
    return execute(RunSpec(plant, learner, budget, **kw), reg, ["test"], on_note=on_note)


def test_default_start_is_the_first_start_unless_set():
    class Two(Plant):
        starts = {"b": Start("b", "one"), "a": Start("a", "two")}

    class Chosen(Two):
        default_start = "a"

    class Other(Chosen):
        """Inherits a default start it no longer has: an error at registration, never replaced silently."""
        name, description, starts = "other", "a plant whose starts replace its parent's", {"c": Start("c", "three")}

    defaults = (Barto.default_start, Two.default_start, Chosen.default_start, Other.default_start)
    assert defaults == ("barto", "b", "a", "a")
    assert LiveBarto.default_start == "upright"
    problems = check("plants", "plant", Other).problems
    assert "has no default start: default_start 'a' is not one of its starts (c)" in problems


def test_a_plain_python_step_one_equals_the_compiled_one_and_is_not_compiled():
    assert Barto().compiled and not PyBarto().compiled and not hasattr(LiveBarto, "step_one")
    rng = np.random.default_rng(0)
    states, forces = rng.uniform(-0.5, 0.5, (9, 4)), rng.uniform(-10, 10, 9)
    assert np.array_equal(PyBarto().step(states, forces), Barto().step(states, forces))  # no step_rows: row by row
    assert np.array_equal(PyBarto().step(states[0], forces[0]), Barto().step(states[0], forces[0]))
    live = LiveBarto()
    assert live.failed(np.array([math.radians(12), 0, 0, 0])) and not live.failed(np.zeros(4))
    assert py_step((0.1, 0.2, 0.3, 0.4), 5.0, live.p) == Barto.step_one((0.1, 0.2, 0.3, 0.4), 5.0, Barto().p)


def key(doc):
    return [(t["steps"], t["ended"], t["flops"], t["start_state"], t.get("policy")) for t in doc["trials"]]


@pytest.mark.parametrize("learner, params, budget", [
    ("ase-ace", {}, Budget(max_trials=6, max_steps=300)),
    ("linear", {"k_theta": -12.0}, Budget(max_trials=2, max_steps=300)),
    ("linear", {}, Budget(max_trials=2, max_steps=300, max_flops=1500)),
    ("cma-es", {}, Budget(max_trials=10, max_steps=300)),
    ("cma-es", {"regulator": "mlp", "hidden": 2, "sigma0": 1.0}, Budget(max_trials=6, max_steps=300)),
])
@pytest.mark.parametrize("plant", ["live-barto", "py-barto"])
def test_live_and_plain_python_plants_equal_the_compiled_plant_for_every_learner(reg, plant, learner, params, budget):
    """Same physics, same arithmetic: exactly the trials of the compiled `barto` from the same
    start (a learner's default start falls back to the live plant's own, `upright` = `barto`)."""
    shape = shape_run(reg, plant, learner, learner_params=params, budget=budget, seed=4)
    compiled = shape_run(reg, "barto", learner, learner_params=params, budget=budget, seed=4,
                         start="barto" if plant == "live-barto" else None)
    validate(shape)
    assert shape["start"]["name"] == ("upright" if plant == "live-barto" else compiled["start"]["name"])
    assert key(shape) == key(compiled) and shape["stop_reason"] == compiled["stop_reason"]
    assert len({t["steps"] for t in shape["trials"]}) > 1 or learner == "linear"  # trials that differ


def test_an_unusable_kernel_is_noted_once_per_run_and_a_live_plant_needs_no_note(reg):
    notes = []
    shape_run(reg, "py-barto", "ase-ace", on_note=notes.append)
    shape_run(reg, "live-barto", "cma-es", on_note=notes.append)
    shape_run(reg, "barto", "ase-ace", on_note=notes.append)
    assert notes == ["note: plant 'py-barto' has a plain-Python step_one (not numba-compiled): "
                     "every trial runs step by step, which is slow"]


def test_the_cli_runs_a_plain_python_plant_with_one_note(cli, tmp_path, monkeypatch):
    """Through the CLI, the note appears once for the whole command (here with an installed
    plugin providing the plant)."""
    from helpers.plugin_factory import install_fake_plugin

    source = '''
        from poleharness import hookimpl
        from poleharness.plugins.plants.barto import Barto, cartpole_step

        class Slow(Barto):
            name = "slow-barto"
            description = "barto with a plain-Python step_one"
            step_one = staticmethod(cartpole_step.py_func)

        @hookimpl
        def register_plants(register):
            register(Slow)
    '''
    install_fake_plugin(tmp_path / "site", "slow-dist", "1.0", {"slow": "slow_plant"}, {"slow_plant": source})
    monkeypatch.syspath_prepend(str(tmp_path / "site"))
    r = cli("run", "--plant", "slow-barto", "--learner", "linear", "--runs", "2", "--max-steps", "200",
            "--out", str(tmp_path / "out"))
    assert r.code == 0, r.err
    assert r.err.splitlines() == ["note: plant 'slow-barto' has a plain-Python step_one (not numba-compiled): "
                                  "every trial runs step by step, which is slow"]


def test_an_aborted_trial_is_recorded_not_learned_from_and_the_run_goes_on(reg):
    """The live session raises TrialAborted at step 5 of trial 2: that trial is `aborted` with the
    session's reason, its failed step is not learned from, and the following trials run."""
    from poleharness.plugins.learners.ase_ace import AseAce

    from helpers.plant_shapes import add

    class Counting(AseAce):
        name = "ase-ace-counting"
        learned = 0

        def learn(self, reward, next_state, failed):
            Counting.learned += 1
            super().learn(reward, next_state, failed)

    add(reg, "learners", Counting)
    closed = LiveBarto.closed
    doc = shape_run(reg, "live-barto", "ase-ace-counting", plant_params={"abort_trial": 2, "abort_step": 5})
    validate(doc)
    assert [t["ended"] for t in doc["trials"]] == ["collapse", "aborted", "collapse", "collapse"]
    assert doc["trials"][1]["steps"] == 4
    assert doc["trials"][1]["aborted_reason"] == "link: reply missed its 20 ms deadline"
    assert "aborted_reason" not in doc["trials"][0]
    assert Counting.learned == doc["metrics"]["total_steps"]  # one learn per completed step
    assert LiveBarto.closed == closed + 1  # one session per run, closed at its end


def test_an_aborted_policy_trial_is_not_told_and_its_regulator_is_tried_again(reg):
    doc = shape_run(reg, "live-barto", "cma-es", plant_params={"abort_trial": 2, "abort_step": 3},
                    budget=Budget(max_trials=4, max_steps=300))
    ended = [t["ended"] for t in doc["trials"]]
    assert ended[1] == "aborted" and "aborted" not in ended[2:]
    assert doc["trials"][1]["policy"] == doc["trials"][2]["policy"]
    assert doc["trials"][2]["policy"] != doc["trials"][3]["policy"]
