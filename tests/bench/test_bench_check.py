"""`poleharness bench --check`: every shipped suite file checks (read, names resolved, every job
planned) without running anything or creating --out; a malformed file is its one-line error and
exit 2; a job a plugin's code cannot set up is named, exit 1; runs shared by files count once."""

from __future__ import annotations

import importlib

import pytest

from poleharness.bench.suite import CONTROL, load
from poleharness.engine.train import TrainSpec

from helpers.bench_plugins import OPTIMIZERS
from helpers.paths import ROOT
from helpers.plugin_factory import install_fake_plugin

SHIPPED = sorted((ROOT / "tasks").rglob("*.toml"))
GOOD = 'kind = "control"\nplant = "barto"\nlearner = "linear"\nseeds = 3\nmax_trials = 2\nmax_steps = 50\n'


def test_every_shipped_suite_file_checks_and_nothing_is_created(cli, tmp_path):
    """Every configuration of every file, at one seed each (planning all their seeds takes 20 s)."""
    out = tmp_path / "out"
    r = cli("bench", "--check", str(ROOT / "tasks"), "--seeds", "1", "--out", str(out))
    assert r.code == 0, r.err
    lines = r.out.splitlines()
    assert len(lines) == len(SHIPPED) + 1 and len(SHIPPED) > 50
    for path, line in zip(SHIPPED, lines, strict=False):
        jobs = load(path, 1)
        kind = "training" if isinstance(jobs[0].spec, TrainSpec) else "control"
        runs = int(line.rsplit(", ", 1)[1].removesuffix(" runs"))
        assert line == f"{path}: {kind} suite, {len(jobs)} jobs, {runs} runs" and 1 <= runs <= len(jobs)
    jobs = sum(len(load(path, 1)) for path in SHIPPED)
    assert lines[-1].startswith(f"{len(SHIPPED)} suite files, {jobs} jobs, ")
    assert lines[-1].endswith(" distinct runs; nothing was run or written")
    assert not out.exists()


def test_runs_that_files_share_count_once(cli, tmp_path):
    for name in ("a", "b"):
        (tmp_path / "suites").mkdir(exist_ok=True)
        (tmp_path / "suites" / f"{name}.toml").write_text(GOOD)
    r = cli("bench", "--check", str(tmp_path / "suites"), "--out", str(tmp_path / "out"), "--json")
    assert r.code == 0, r.err
    assert r.json() == {"files": [{"file": str(tmp_path / "suites" / f"{n}.toml"), "kind": "control", "jobs": 3,
                                   "runs": 3} for n in ("a", "b")], "jobs": 6, "runs": 3, "failing": []}
    seeds = cli("bench", "--check", str(tmp_path / "suites" / "a.toml"), "--seeds", "7", "--json").json()
    assert (seeds["jobs"], seeds["runs"]) == (7, 7)
    assert not (tmp_path / "out").exists()


ALLOWED = ", ".join(sorted(CONTROL.keys))
MALFORMED = [
    (GOOD + "max_trail = 5\n", f"{{path}}: unknown key(s) max_trail; allowed: {ALLOWED}"),
    (GOOD.replace("seeds = 3", 'seeds = "three"'), "{path}: bad value 'three' for key 'seeds': expected an integer"),
    (GOOD + "stop_on_success = 1\n", "{path}: bad value 1 for key 'stop_on_success': expected true or false"),
    (GOOD.replace("seeds = 3", "seeds = 0"), "{path}: bad value 0 for key 'seeds': must be >= 1"),
    (GOOD.replace("seeds = 3", "seeds = 10001"), "{path}: bad value 10001 for key 'seeds': must be <= 10000"),
    (GOOD + "first_seed = -1\n", "{path}: bad value -1 for key 'first_seed': must be >= 0"),
    (GOOD + "held_out_first_seed = 2\n", "{path}: the held-out seeds 2..4 overlap the seeds 0..2"),
    (GOOD + "[[variant]]\nseeds = 0\n", "{path}: bad value 0 for key 'variant[0].seeds': must be >= 1"),
    (GOOD.replace('"linear"', '"ase-aec"'), "suite 'bad', 'ase-aec': unknown learner 'ase-aec' (did you mean "
                                            "'ase-ace'"),
    (GOOD + 'start = "upside-down"\n', "suite 'bad', 'linear': unknown start state of plant 'barto' 'upside-down'"),
    (GOOD + "[params]\nk_thetaa = 1.0\n", "suite 'bad', 'linear': unknown parameter of learner 'linear' 'k_thetaa' "
                                          "(did you mean 'k_theta'"),
    ('kind = "trainig"\n', "{path}: kind must be \"training\" or \"control\", got 'trainig'"),
]


@pytest.mark.parametrize("text, message", MALFORMED, ids=[m[7:47] for _, m in MALFORMED])
def test_a_malformed_file_is_one_line_and_exit_2(cli, tmp_path, text, message):
    path, out = tmp_path / "bad.toml", tmp_path / "out"
    path.write_text(text)
    r = cli("bench", "--check", str(path), "--out", str(out))
    assert r.code == 2 and r.out == ""
    assert r.err.startswith("error: " + message.format(path=path)) and r.err.count("\n") == 1, r.err
    assert not out.exists()


def test_a_job_a_plugin_cannot_set_up_is_named_and_exit_1(cli, tmp_path, monkeypatch):
    site = tmp_path / "site"
    install_fake_plugin(site, "ph-check-dist", "1.0", {"ph-check": "ph_check_optimizers"},
                        {"ph_check_optimizers": OPTIMIZERS})
    monkeypatch.syspath_prepend(str(site))
    importlib.invalidate_caches()
    path = tmp_path / "suite.toml"
    path.write_text('kind = "training"\ntasks = ["sin"]\noptimizers = ["fragile", "gd"]\nseeds = 1\n')
    r = cli("bench", "--check", str(path), "--out", str(tmp_path / "out"), "--json")
    assert r.code == 1
    failing = ["would fail: suite: sin fragile seed 0: ValueError: bad init"]
    assert r.err.splitlines() == failing and r.json()["failing"] == failing
    assert (r.json()["jobs"], r.json()["runs"]) == (2, 2) and not (tmp_path / "out").exists()


def test_bench_help_points_to_the_key_reference(cli):
    r = cli("bench", "--help")
    assert r.code == 0 and "docs/suites.md" in r.out and "--check" in r.out
    assert (ROOT / "docs" / "suites.md").is_file()


def test_a_held_out_range_runs_as_many_seeds_again_for_every_configuration(tmp_path):
    """`held_out_first_seed`: each variant runs its seeds from `first_seed` and as many from the
    held-out range's first seed; a training suite's configurations too."""
    path = tmp_path / "s.toml"
    path.write_text(GOOD + "first_seed = 10\nheld_out_first_seed = 5000\n[[variant]]\n[[variant]]\nseeds = 1\n")
    assert [j.spec.seed for j in load(path)] == [10, 11, 12, 5000, 5001, 5002, 10, 5000]
    assert [j.spec.seed for j in load(path, 2)] == [10, 11, 5000, 5001, 10, 11, 5000, 5001]
    path.write_text('kind = "training"\ntasks = ["xor"]\noptimizers = ["gd", "rprop"]\nseeds = 2\n'
                    'held_out_first_seed = 7\n')
    jobs = load(path)
    assert [(j.spec.optimizer, j.spec.seed) for j in jobs] == [("gd", 0), ("gd", 1), ("gd", 7), ("gd", 8),
                                                               ("rprop", 0), ("rprop", 1), ("rprop", 7), ("rprop", 8)]
    assert all(isinstance(j.spec, TrainSpec) for j in jobs)
