"""The command line: result files, aggregates, trajectories, listings, and one-line errors."""

from __future__ import annotations

import csv
import json
import math
import os
import subprocess
import sys

import pytest

from poleharness.results import RUN_CSV_HEADER, read


def test_main_job_balances_100000_steps_and_writes_valid_json_and_csv(cli, tmp_path):
    out = tmp_path / "out"
    r = cli("run", "--learner", "linear", "--plant", "barto", "--start", "perturbed-barto",
            "--max-steps", "100000", "--out", str(out), "--json")
    assert r.code == 0, r.err
    doc = r.json()
    assert doc["metrics"]["trials_to_success"] == 1 and doc["metrics"]["best_duration_s"] == 2000.0
    (json_path,) = out.glob("*.json")
    (csv_path,) = out.glob("*.csv")
    assert read(json_path) == doc
    rows = list(csv.reader(csv_path.open()))
    assert tuple(rows[0]) == RUN_CSV_HEADER
    assert rows[1:] == [["1", "100000", "2000.0", "800000"]]
    assert doc["command"][:2] == ["poleharness", "run"]
    assert {"name": "linear", "distribution": "poleharness", "version": doc["poleharness_version"]} in doc["plugins"]
    assert not list(out.glob(".*"))  # no temporary files left behind


def test_runs_aggregate_seeds_with_median_and_bootstrap_ci(cli, tmp_path):
    r = cli("run", "--learner", "linear", "--plant", "barto", "--start", "random", "--seed", "10", "--runs", "5",
            "--max-steps", "300", "--max-trials", "3", "--param", "k_theta=-12", "--out", str(tmp_path), "--json")
    assert r.code == 0, r.err
    summary = r.json()
    assert summary == json.loads((tmp_path / "summary.json").read_text())
    assert summary["seeds"] == [10, 11, 12, 13, 14]
    assert len(list(tmp_path.glob("barto-linear-seed*.json"))) == 5
    values = [run["trials_to_success"] for run in summary["runs"]]
    assert summary["successes"] == sum(v is not None for v in values)
    finite = sorted(v if v is not None else math.inf for v in values)
    expected = finite[2] if summary["successes"] > 2 else None
    assert summary["median_trials_to_success"] == expected
    low, high = summary["ci"]
    if expected is not None:
        assert low <= expected and (high is None or high >= expected)


def test_median_is_not_reported_when_half_or_more_fail(cli, tmp_path):
    r = cli("run", "--learner", "linear", "--plant", "barto", "--runs", "2", "--max-trials", "2",
            "--param", "k_theta=30", "--out", str(tmp_path), "--json")
    summary = r.json()
    assert summary["successes"] == 0 and summary["median_trials_to_success"] is None and summary["ci"] == [None, None]


def test_table_output_shows_the_summary(cli, tmp_path):
    r = cli("run", "--learner", "linear", "--plant", "geva", "--runs", "2", "--max-steps", "500", "--out", str(tmp_path))
    assert r.code == 0
    assert "2 of 2 seeds succeeded; median trials to success 1" in r.out
    assert "linear on geva" in r.out


def test_trajectory_csv(cli, tmp_path):
    path = tmp_path / "traj.csv"
    r = cli("trajectory", "--plant", "barto", "--learner", "linear", "--steps", "50", "--out", str(path))
    assert r.code == 0, r.err
    rows = list(csv.reader(path.open()))
    assert rows[0] == ["t", "theta", "theta_dot", "x", "x_dot", "u"]
    assert len(rows) == 51 and float(rows[1][0]) == pytest.approx(0.02) and float(rows[-1][0]) == pytest.approx(1.0)
    r = cli("trajectory", "--plant", "barto", "--learner", "linear", "--steps", "5000", "--param", "k_theta=40",
            "--out", str(path), "--json")
    info = r.json()
    rows = list(csv.reader(path.open()))
    assert info["collapsed"] and info["rows"] == len(rows) - 1 < 5000
    assert abs(float(rows[-1][1])) >= math.radians(12) and abs(float(rows[-2][1])) < math.radians(12)


def test_list_and_plugins(cli):
    r = cli("list", "--json")
    names = {(row["kind"], row["name"]) for row in r.json()}
    assert {("plants", "barto"), ("plants", "geva"), ("learners", "linear")} <= names
    row = next(x for x in r.json() if x["name"] == "barto")
    assert row["plugin"] == "barto" and row["distribution"] == "poleharness" and row["description"]
    learners = cli("list", "learners", "--json").json()
    assert "linear" in [x["name"] for x in learners] and {x["kind"] for x in learners} == {"learners"}
    assert "barto" in cli("list", "plants").out
    plugins = cli("plugins", "--json").json()
    assert {p["name"] for p in plugins} >= {"barto", "linear"} and all(p["error"] is None for p in plugins)


BAD = [
    (["run", "--learner", "linaer", "--plant", "barto"], "error: unknown learner 'linaer' (did you mean 'linear'"),
    (["run", "--learner", "linear", "--plant", "bart"], "error: unknown plant 'bart' (did you mean 'barto'?)"),
    (["list", "plantz"], "error: unknown kind 'plantz' (did you mean 'plants'?)"),
    (["run", "--learner", "linear", "--plant", "barto", "--param", "k_theta"], "error: malformed --param 'k_theta': expected NAME=VALUE"),
    (["run", "--learner", "linear", "--plant", "barto", "--param", "k_theta=abc"], "error: bad value 'abc' for parameter 'k_theta' of learner 'linear': expected a number"),
    (["run", "--learner", "linear", "--plant", "barto", "--param", "gain=1"], "error: unknown parameter of learner 'linear' 'gain'"),
    (["run", "--learner", "linear", "--plant", "barto", "--plant-param", "mu_r=-1"], "error: bad value -1.0 for parameter 'mu_r' of plant 'barto': must be >= 0"),
    (["run", "--learner", "linear", "--plant", "barto", "--plant-param", "mass=2"], "error: unknown parameter of plant 'barto' 'mass'"),
    (["run", "--learner", "linear", "--plant", "barto", "--max-trials", "0"], "error: --max-trials must be positive, got 0"),
    (["run", "--learner", "linear", "--plant", "barto", "--max-steps", "-5"], "error: --max-steps must be positive, got -5"),
    (["run", "--learner", "linear", "--plant", "barto", "--max-flops", "0"], "error: --max-flops must be positive, got 0"),
    (["run", "--learner", "linear", "--plant", "barto", "--max-wall-s", "-1"], "error: --max-wall-s must be positive"),
    (["run", "--learner", "linear", "--plant", "barto", "--runs", "0"], "error: bad value 0 for --runs: must be >= 1"),
    (["run", "--learner", "linear", "--plant", "barto", "--seed", "-1"], "error: --seed must be a non-negative integer"),
    (["run", "--learner", "linear", "--plant", "barto", "--start", "upright"], "error: unknown start state of plant 'barto' 'upright'"),
    (["run", "--learner", "linear", "--plant", "barto", "--max-steps", "many"], "error: "),
    (["run", "--learner", "linear"], "error: Missing option '--plant'"),
    (["run", "--learner", "linear", "--plant", "barto", "--bogus"], "error: No such option: --bogus"),
    (["trajectory", "--plant", "barto", "--learner", "linear", "--steps", "0", "--out", "x.csv"], "error: bad value 0 for --steps: must be >= 1"),
    (["run", "--learner", "ase-ace", "--plant", "barto", "--param", "decoder=barto163"], "error: unknown decoder 'barto163' (did you mean 'barto162'"),
    (["run", "--learner", "ase-ace", "--plant", "barto", "--param", "delta=1.5"], "error: bad value 1.5 for parameter 'delta' of learner 'ase-ace'"),
    (["run", "--learner", "q-boxes", "--plant", "barto", "--param", "beta=fast"], "error: bad value 'fast' for parameter 'beta' of learner 'q-boxes': expected a number"),
    (["run", "--learner", "watkins-q", "--plant", "barto", "--param", "epsilon=2"], "error: bad value 2.0 for parameter 'epsilon' of learner 'watkins-q'"),
    (["run", "--learner", "predictor", "--plant", "barto", "--param", "train_optimizer=bfgs"], "error: parameter 'train_optimizer' of learner 'predictor': unknown optimizer 'bfgs'"),
    (["run", "--learner", "predictor", "--plant", "barto", "--param", "search_optimizer=qpp"], "error: parameter 'search_optimizer' of learner 'predictor': unknown optimizer 'qpp' (did you mean 'qp'"),
]


@pytest.mark.parametrize("args, message", BAD, ids=[" ".join(a[-2:]) for a, _ in BAD])
def test_bad_input_gives_one_line_and_exit_2(cli, tmp_path, args, message):
    r = cli(*args, "--out", str(tmp_path / "o")) if args[0] == "run" else cli(*args)
    assert r.code == 2
    assert r.err.startswith(message), r.err
    assert r.err.count("\n") == 1 and "Traceback" not in r.err
    assert not (tmp_path / "o").exists()  # nothing written when the input is bad


def test_unwritable_out_is_rejected(cli, tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("")
    r = cli("run", "--learner", "linear", "--plant", "barto", "--out", str(blocker / "sub"))
    assert r.code == 2 and r.err.startswith(f"error: cannot write to --out '{blocker / 'sub'}'") and r.err.count("\n") == 1
    if os.geteuid() != 0:  # root can write anywhere, so a read-only folder only stops others
        ro = tmp_path / "ro"
        ro.mkdir(mode=0o500)
        assert cli("run", "--learner", "linear", "--plant", "barto", "--out", str(ro)).code == 2


def test_python_m_harness_and_no_traceback_in_a_real_process(tmp_path):
    ok = subprocess.run([sys.executable, "-m", "poleharness", "--version"], capture_output=True, text=True)
    assert ok.returncode == 0 and ok.stdout.startswith("poleharness ")
    bad = subprocess.run([sys.executable, "-m", "poleharness", "run", "--learner", "nope", "--plant", "barto",
                          "--out", str(tmp_path)], capture_output=True, text=True)
    assert bad.returncode == 2 and bad.stderr.startswith("error: unknown learner 'nope'") and "Traceback" not in bad.stderr


def test_help_explains_commands(cli):
    r = cli("run", "--help")
    assert r.code == 0
    for flag in ("--learner", "--plant", "--runs", "--max-flops", "--plant-param", "--out", "--json"):
        assert flag in r.out


def test_show_describes_parameters(cli):
    info = cli("show", "learner", "ase-ace", "--json").json()
    params = {p["name"]: p for p in info["parameters"]}
    assert params["delta"]["default"] == 0.9 and params["delta"]["allowed"] == "[0, 1)"
    assert params["decoder"]["default"] == "barto162" and info["distribution"] == "poleharness"
    assert cli("show", "decoders", "1296", "--json").json()["boxes"] == 1296
    assert "friction" in cli("show", "plant", "barto").out
    r = cli("show", "plant", "bartoo")
    assert r.code == 2 and r.err.startswith("error: unknown plant 'bartoo' (did you mean 'barto'")
