"""`--preset thesis`: the thesis's own settings where the defaults differ, on `run`, `train`,
`trajectory` and in task files; recorded in results; bad names one line, exit 2."""

from __future__ import annotations

import numpy as np
import pytest

from poleharness.bench.suite import load
from poleharness.budget import FlopCounter
from poleharness.preset import THESIS, apply, declared
from poleharness.registry.manager import Registry

from helpers.plugin_factory import install_fake_plugin

#: Entries whose thesis preset changes a default, and what it sets.
CHANGES = {
    ("learners", "predictor"): {"weight_decay": 0.0},
    ("learners", "ase-ace"): {"reset_ace_traces": False},
    ("learners", "simplex-sa"): {"block_unit": "iterations"},
}


def test_thesis_presets_are_declared_where_the_thesis_is_explicit(registry):
    found = {}
    for kind in ("learners", "optimizers"):
        for name in registry.names(kind):
            presets = declared(registry.get(kind, name))
            if THESIS in presets and presets[THESIS]:
                found[(kind, name)] = dict(presets[THESIS])
    assert found == CHANGES
    # the modern baselines and the scipy references are not the thesis's: they have no thesis preset
    for kind, name in [("learners", "cma-es"), ("learners", "bayesopt"), ("optimizers", "scipy-bfgs")]:
        assert THESIS not in declared(registry.get(kind, name))
    # every optimizer of chapter 3 and every learner of chapters 2 and 6 accepts it
    for name in ["gd", "gdmom", "gdmomB", "deltabardelta", "rprop", "qp", "hscgrbp", "scg", "scgrbp",
                 "bfgslnsrch", "bfgslinmin", "dfplnsrch", "dfplinmin"]:
        assert THESIS in declared(registry.get("optimizers", name))
    for name in ["linear", "q-boxes", "random-boxes", "random-search", "powell", "simplex", "predictor-eb"]:
        assert declared(registry.get("learners", name)) == {THESIS: {}}


def test_predictor_eb_keeps_a_positive_weight_decay(cli, tmp_path):
    """Its error bars (section 3.2) need the prior: weight decay 0 is refused, not a LinAlgError."""
    result = cli("run", "--learner", "predictor-eb", "--plant", "barto", "--param", "weight_decay=0",
                 "--out", str(tmp_path))
    assert result.code == 2
    assert result.err.strip() == ("error: bad value 0.0 for parameter 'weight_decay' of learner 'predictor-eb': "
                                  "must be > 0.0")


def test_the_users_values_override_the_presets(registry):
    cls = registry.get("learners", "predictor")
    assert apply(cls, THESIS, {}, "learner") == {"weight_decay": 0.0}
    assert apply(cls, THESIS, {"weight_decay": "0.5"}, "learner") == {"weight_decay": "0.5"}
    assert apply(cls, None, {"gamma": 1.0}, "learner") == {"gamma": 1.0}


def test_run_with_the_thesis_preset_records_it_and_its_values(cli, tmp_path):
    result = cli("run", "--learner", "predictor", "--plant", "barto", "--preset", "thesis", "--max-trials", "8",
                 "--out", str(tmp_path), "--json")
    assert result.code == 0, result.err
    document = result.json()
    assert document["learner"]["preset"] == "thesis"
    assert document["learner"]["params"]["weight_decay"] == 0.0
    plain = cli("run", "--learner", "predictor", "--plant", "barto", "--param", "weight_decay=0", "--max-trials", "8",
                "--out", str(tmp_path / "plain"), "--json").json()
    # the preset is how the values were chosen, not what defines the run: the same run, the same id
    assert "preset" not in plain["learner"] and plain["run_id"] == document["run_id"]
    assert [t["steps"] for t in plain["trials"]] == [t["steps"] for t in document["trials"]]
    over = cli("run", "--learner", "predictor", "--plant", "barto", "--preset", "thesis", "--param",
               "weight_decay=0.5", "--max-trials", "2", "--out", str(tmp_path / "over"), "--json").json()
    assert over["learner"]["params"]["weight_decay"] == 0.5 and over["learner"]["preset"] == "thesis"


def test_train_with_the_thesis_preset_records_it(cli, tmp_path):
    result = cli("train", "--task", "xor", "--optimizer", "rprop", "--preset", "thesis", "--max-flops", "2e4",
                 "--out", str(tmp_path), "--json")
    assert result.code == 0, result.err
    assert result.json()["optimizer"]["preset"] == "thesis"


@pytest.mark.parametrize("args, message", [
    (["run", "--learner", "predictor", "--plant", "barto", "--preset", "thesys"],
     "error: learner 'predictor' has no preset 'thesys' (did you mean 'thesis'?); its presets: thesis"),
    (["run", "--learner", "cma-es", "--plant", "barto", "--preset", "thesis"],
     "error: learner 'cma-es' has no preset 'thesis'; it has none"),
    (["trajectory", "--learner", "bayesopt", "--plant", "barto", "--steps", "5", "--preset", "thesis"],
     "error: learner 'bayesopt' has no preset 'thesis'; it has none"),
    (["train", "--task", "xor", "--optimizer", "scipy-cg", "--preset", "thesis"],
     "error: optimizer 'scipy-cg' has no preset 'thesis'; it has none"),
])
def test_a_preset_that_does_not_exist_is_one_line_and_exit_2(cli, tmp_path, args, message):
    result = cli(*args, "--out", str(tmp_path / "out" / "t.csv"))
    assert result.code == 2
    assert result.err.strip() == message
    assert not (tmp_path / "out").exists()


def test_task_files_take_a_preset_at_the_top_or_per_variant(tmp_path, cli):
    control = tmp_path / "c.toml"
    control.write_text('kind = "control"\nplant = "barto"\nlearner = "simplex-sa"\nmax_trials = 20\nseeds = 1\n'
                       '[[variant]]\n[[variant]]\npreset = "thesis"\n'
                       '[[variant]]\nlearner = "ase-ace"\npreset = "thesis"\n'
                       'label = "ASE/ACE as the thesis"\n')
    jobs = load(control)
    assert [(j.entry_label, j.spec.preset) for j in jobs] == [
        ("simplex-sa", None), ("simplex-sa (thesis preset)", "thesis"), ("ASE/ACE as the thesis", "thesis")]
    training = tmp_path / "t.toml"
    training.write_text('kind = "training"\ntasks = ["xor"]\npreset = "thesis"\nseeds = 1\n'
                        'optimizers = ["gd", {name = "rprop", label = "rprop", preset = "thesis"}]\n')
    assert [(j.entry_label, j.spec.preset) for j in load(training)] == [("gd (thesis preset)", "thesis"),
                                                                          ("rprop", "thesis")]
    bad = tmp_path / "bad.toml"
    bad.write_text('kind = "control"\nplant = "barto"\nlearner = "cma-es"\npreset = "thesis"\n')
    result = cli("bench", str(bad), "--out", str(tmp_path / "out"))
    assert result.code == 2
    assert result.err.strip() == ("error: suite 'bad', 'cma-es (thesis preset)': learner 'cma-es' has no preset "
                                  "'thesis'; it has none")
    wrong = tmp_path / "wrong.toml"
    wrong.write_text('kind = "control"\nplant = "barto"\nlearner = "linear"\npreset = 1\n')
    result = cli("bench", str(wrong), "--out", str(tmp_path / "out"))
    assert result.code == 2 and "key 'preset'" in result.err and len(result.err.strip().splitlines()) == 1


def test_show_lists_the_presets(cli, monkeypatch):
    info = cli("show", "learner", "ase-ace", "--json").json()
    assert info["presets"]["thesis"] == {"reset_ace_traces": False}
    assert set(info["presets"]) == {"thesis", "rig"} and info["presets"]["rig"]["update_queue"] == 200
    assert cli("show", "learner", "cma-es", "--json").json()["presets"] == {}
    monkeypatch.setenv("COLUMNS", "400")
    out = cli("show", "learner", "predictor").out
    assert "--preset thesis: weight_decay=0.0" in out
    assert "preset thesis" in next(line for line in out.splitlines() if "parameter" in line and "default" in line)
    assert "--preset thesis: the defaults (they already follow it)" in cli("show", "optimizer", "scg").out


def _temperatures(registry, unit: str, iterations: int) -> list[int]:
    """The block index simplex-sa is in at each of its first iterations, with `trials` counted
    as a simplex iteration would use them (here: 2 trials an iteration)."""
    cls = registry.get("learners", "simplex-sa")
    plant = registry.get("plants", "barto")()
    learner = cls(plant, np.random.default_rng(0), FlopCounter(None), registry, block=3, block_unit=unit)
    learner.trials = learner.n_params + 1  # the initial simplex's trials, which belong to no block
    blocks = []
    for _ in range(iterations):
        learner._temperature()
        blocks.append(learner.blocks)
        learner.trials += 2
    return blocks


def test_simplex_sa_blocks_count_trials_or_iterations(registry):
    # iterations: 3 iterations at each temperature, whatever trials they take (figure 6.6)
    assert _temperatures(registry, "iterations", 9) == [0, 0, 0, 1, 1, 1, 2, 2, 2]
    # trials (amebsa): the first iteration that starts after the block has used 3 trials begins
    # the next one, so at 2 trials an iteration a block is 2 iterations
    assert _temperatures(registry, "trials", 6) == [0, 0, 1, 1, 2, 2]


BAD_PRESETS = """
from poleharness import hookimpl
from poleharness.plugins.learners.linear import Linear

class Odd(Linear):
    name = "odd-linear"
    presets = {"thesis": {"k_thetaa": 1.0}, "wild": {"k_theta": "high"}}

@hookimpl
def register_learners(register):
    register(Odd)
"""


def test_a_plugins_malformed_presets_skip_its_entry(tmp_path, monkeypatch, cli):
    monkeypatch.syspath_prepend(str(tmp_path))
    install_fake_plugin(tmp_path, "odd-presets", "0.1", {"oddp": "odd_presets"}, {"odd_presets": BAD_PRESETS})
    registry = Registry.load(strict=False, warn=lambda _: None)
    assert "odd-linear" not in registry.names("learners")
    row = next(r for r in cli("plugins", "--json").json() if r["name"] == "oddp")
    reason = row["skipped"][0]["reason"]
    assert "has preset 'thesis' setting 'k_thetaa', which is not one of its parameters" in reason
    assert ("has an invalid preset value: bad value 'high' for parameter 'k_theta' of learner 'odd-linear' "
            "(preset 'wild'): expected a number") in reason
