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
    r = cli("run", "--learner", "linear", "--plant", "geva", "--runs", "2", "--max-steps", "500", "--out",
            str(tmp_path))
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
    (["run", "--learner", "linear", "--plant", "barto", "--param", "k_theta"],
     "error: malformed --param 'k_theta': expected NAME=VALUE"),
    (["run", "--learner", "linear", "--plant", "barto", "--param", "k_theta=abc"],
     "error: bad value 'abc' for parameter 'k_theta' of learner 'linear': expected a number"),
    (["run", "--learner", "linear", "--plant", "barto", "--param", "gain=1"],
     "error: unknown parameter of learner 'linear' 'gain'"),
    (["run", "--learner", "linear", "--plant", "barto", "--plant-param", "mu_r=-1"],
     "error: bad value -1.0 for parameter 'mu_r' of plant 'barto': must be >= 0"),
    (["run", "--learner", "linear", "--plant", "barto", "--plant-param", "mass=2"],
     "error: unknown parameter of plant 'barto' 'mass'"),
    (["run", "--learner", "linear", "--plant", "barto", "--max-trials", "0"],
     "error: --max-trials must be positive, got 0"),
    (["run", "--learner", "linear", "--plant", "barto", "--max-steps", "-5"],
     "error: bad value -5 for --max-steps: must be >= 1"),
    (["run", "--learner", "linear", "--plant", "barto", "--max-flops", "0"],
     "error: --max-flops must be positive, got 0"),
    (["run", "--learner", "linear", "--plant", "barto", "--max-wall-s", "-1"], "error: --max-wall-s must be positive"),
    (["run", "--learner", "linear", "--plant", "barto", "--runs", "0"], "error: bad value 0 for --runs: must be >= 1"),
    (["run", "--learner", "linear", "--plant", "barto", "--seed", "-1"],
     "error: --seed must be a non-negative integer"),
    (["run", "--learner", "linear", "--plant", "barto", "--start", "upright"],
     "error: unknown start state of plant 'barto' 'upright'"),
    (["run", "--learner", "linear", "--plant", "barto", "--max-steps", "many"], "error: "),
    (["run", "--learner", "linear"], "error: Missing option '--plant'"),
    (["run", "--learner", "linear", "--plant", "barto", "--bogus"], "error: No such option: --bogus"),
    (["trajectory", "--plant", "barto", "--learner", "linear", "--steps", "0", "--out", "x.csv"],
     "error: bad value 0 for --steps: must be >= 1"),
    (["run", "--learner", "ase-ace", "--plant", "barto", "--param", "decoder=barto163"],
     "error: unknown decoder 'barto163' (did you mean 'barto162'"),
    (["run", "--learner", "ase-ace", "--plant", "barto", "--param", "delta=1.5"],
     "error: bad value 1.5 for parameter 'delta' of learner 'ase-ace'"),
    (["run", "--learner", "q-boxes", "--plant", "barto", "--param", "beta=fast"],
     "error: bad value 'fast' for parameter 'beta' of learner 'q-boxes': expected a number"),
    (["run", "--learner", "watkins-q", "--plant", "barto", "--param", "epsilon=2"],
     "error: bad value 2.0 for parameter 'epsilon' of learner 'watkins-q'"),
    (["run", "--learner", "predictor", "--plant", "barto", "--param", "train_optimizer=bfgs"],
     "error: parameter 'train_optimizer' of learner 'predictor': unknown optimizer 'bfgs'"),
    (["run", "--learner", "predictor", "--plant", "barto", "--param", "search_optimizer=qpp"],
     "error: parameter 'search_optimizer' of learner 'predictor': unknown optimizer 'qpp' (did you mean 'qp'"),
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
    assert r.code == 2 and r.err.count("\n") == 1
    assert r.err.startswith(f"error: cannot write to --out '{blocker / 'sub'}'")
    if os.geteuid() != 0:  # root can write anywhere, so a read-only folder only stops others
        ro = tmp_path / "ro"
        ro.mkdir(mode=0o500)
        assert cli("run", "--learner", "linear", "--plant", "barto", "--out", str(ro)).code == 2


def test_python_m_harness_and_no_traceback_in_a_real_process(tmp_path):
    ok = subprocess.run([sys.executable, "-m", "poleharness", "--version"], capture_output=True, text=True)
    assert ok.returncode == 0 and ok.stdout.startswith("poleharness ")
    bad = subprocess.run([sys.executable, "-m", "poleharness", "run", "--learner", "nope", "--plant", "barto",
                          "--out", str(tmp_path)], capture_output=True, text=True)
    assert bad.returncode == 2
    assert bad.stderr.startswith("error: unknown learner 'nope'") and "Traceback" not in bad.stderr


def test_help_explains_commands(cli):
    r = cli("run", "--help")
    assert r.code == 0
    for flag in ("--learner", "--plant", "--runs", "--max-flops", "--plant-param", "--out", "--json"):
        assert flag in r.out


@pytest.mark.parametrize("args", [(), ("check",), ("rig",), ("rig", "serve"), ("list",), ("train",)])
def test_every_commands_help_is_plain_text_in_one_order(cli, args):
    """Built-in and plugin commands alike, loaded only when named, print plain help (no rich
    panels), and the root help lists the built-in commands first, in their order, then the rig's."""
    r = cli(*args, "--help")
    assert r.code == 0 and r.out.startswith(f"Usage: poleharness {' '.join(args)}".rstrip() + " [OPTIONS]")
    assert not set("╭╰│━") & set(r.out)
    if not args:
        listed = [line.split()[0] for line in r.out.split("Commands:")[1].splitlines() if line.strip()]
        assert listed == ["list", "show", "plugins", "run", "trajectory", "train", "bench", "reproduce", "report",
                          "compare", "leaderboard", "numerics", "check", "rig"]


def test_show_describes_parameters(cli):
    info = cli("show", "learner", "ase-ace", "--json").json()
    params = {p["name"]: p for p in info["parameters"]}
    assert params["delta"]["default"] == 0.9 and params["delta"]["allowed"] == "[0, 1)"
    assert params["decoder"]["default"] == "barto162" and info["distribution"] == "poleharness"
    assert cli("show", "decoders", "1296", "--json").json()["boxes"] == 1296
    assert "friction" in cli("show", "plant", "barto").out
    r = cli("show", "plant", "bartoo")
    assert r.code == 2 and r.err.startswith("error: unknown plant 'bartoo' (did you mean 'barto'")


# Every input checked against its declared type and range before any work or file; one line
# naming the problem (and the bound), exit 2.
SIN = ["train", "--task", "sin", "--optimizer", "scg"]
BARTO = ["run", "--learner", "linear", "--plant", "barto"]
EDGES = [
    (SIN + ["--max-flops", "inf"], "error: bad value inf for --max-flops: must be finite"),
    (SIN + ["--runs", "10001"], "error: bad value 10001 for --runs: must be <= 10000"),
    (SIN + ["--hidden", "1001"], "error: bad value 1001 for --hidden: must be <= 1000"),
    (["train", "--task", "simpole", "--optimizer", "scg", "--task-param", "patterns=1000001"],
     "error: bad value 1000001 for parameter 'patterns' of task 'simpole': must be <= 1000000"),
    (["train", "--task", "simpole", "--optimizer", "scg", "--hidden", "1000", "--task-param", "patterns=100000"],
     "error: task 'simpole': 100,000 patterns on a 5-1000-4 network hold 100,900,000 node values a pass, "
     "more than the limit of 10,000,000"),
    (["train", "--task", "classify", "--optimizer", "scg", "--task-param", "per_class=400000"],
     "error: bad value 400000 for parameter 'per_class' of task 'classify': must be <= 333333"),
    (["train", "--task", "errorbars", "--optimizer", "scg", "--task-param", "noise=1e-300"],
     "error: bad value 1e-300 for parameter 'noise' of task 'errorbars': must be >= 0.0001"),
    (["train", "--task", "errorbars", "--optimizer", "scg", "--task-param", "reach=1e308"],
     "error: bad value 1e+308 for parameter 'reach' of task 'errorbars': must be <= 100.0"),
    (["train", "--task", "munro", "--optimizer", "scg", "--task-param", "model_hidden=1000"],
     "error: bad value 1000 for parameter 'model_hidden' of task 'munro': must be <= 50"),
    (BARTO + ["--runs", "100000"], "error: bad value 100000 for --runs: must be <= 10000"),
    (["train", "--task", "simpole", "--optimizer", "scg", "--task-param", "patterns=1" + "0" * 400],
     "error: bad value 1" + "0" * 400 + " for parameter 'patterns' of task 'simpole': must be <= 1000000"),
    (BARTO + ["--max-steps", str(10**20)],
     "error: bad value 100000000000000000000 for --max-steps: must be <= 1000000000000000"),
    (BARTO + ["--plant-param", "l=1e-300"],
     "error: plant 'barto': l=1e-300, I=m l^2/3, m=0.1 make l (I/(m l^2) + 1) non-finite in eqs B.23-B.24"),
    (BARTO + ["--plant-param", "m=1e308", "--plant-param", "l=1e308"],
     "error: bad value 1e+308 for parameter 'm' of plant 'barto': must be <= 1000.0"),
    (BARTO + ["--plant-param", "dt=1e9"],
     "error: bad value 1000000000.0 for parameter 'dt' of plant 'barto': must be <= 1.0"),
    (BARTO + ["--plant-param", "g=1e-320"],
     "error: plant 'barto': mu_r=0.0005, M=1, m=0.1, g=9.99989e-321 make mu_r/((M+m) g) non-finite"),
    (BARTO + ["--plant-param", "M=1e-300", "--plant-param", "m=1000", "--plant-param", "I=0"],
     "error: plant 'barto': M=1e-300, m=1000, l=0.5, I=0 make the denominator of theta_ddot zero at some angle"),
    (BARTO + ["--plant-param", "friction=florian", "--plant-param", "mu_r=1e4", "--plant-param", "M=0.001",
              "--plant-param", "m=0.001"],
     "error: plant 'barto': M=0.001, m=0.001, l=0.5, I=m l^2/3, mu_r=10000, g=9.81 "
     "make the denominator of theta_ddot zero at some angle"),
    (["check", "derivatives", "--hidden", "1000000"], "error: bad value 1000000 for --hidden: must be <= 1000"),
    (["check", "derivatives", "--task", "simpole", "--hidden", "1000"],
     "error: check derivatives forms the full Hessian: at most 4,000 weights, and the 5-1000-4 network has 10,004"),
    (["bench", "tasks/training", "--seeds", "100000000"], "error: bad value 100000000 for --seeds: must be <= 10000"),
    (["trajectory", "--plant", "barto", "--learner", "linear", "--steps", "200001"],
     "error: bad value 200001 for --steps: must be <= 200000"),
]


@pytest.mark.parametrize("args, message", EDGES, ids=[" ".join(a[-2:]) for a, _ in EDGES])
def test_out_of_range_input_gives_one_line_before_any_file(cli, tmp_path, args, message):
    out = tmp_path / "o" / ("t.csv" if args[0] == "trajectory" else "")
    r = cli(*args, "--out", str(out)) if args[0] != "check" else cli(*args)
    assert r.code == 2 and r.err.startswith(message), r.err
    assert r.err.count("\n") == 1
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("target", ["dir", "."])
def test_trajectory_out_must_be_a_file(cli, tmp_path, monkeypatch, target):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "dir").mkdir()
    r = cli("trajectory", "--plant", "barto", "--learner", "linear", "--steps", "5", "--out", target)
    assert r.code == 2
    assert r.err == (f"error: --out '{target}' is a folder: trajectory writes one CSV file, "
                     f"e.g. --out '{target}/trajectory.csv'\n").replace("./", "")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["dir"] and not any((tmp_path / "dir").iterdir())


def test_report_that_fails_leaves_no_out_folder(cli, tmp_path):
    (tmp_path / "empty").mkdir()
    for results in (tmp_path / "missing", tmp_path / "empty"):
        r = cli("report", str(results), "--out", str(tmp_path / "fig" / "deep"))
        assert r.code == 2 and r.err.count("\n") == 1 and not (tmp_path / "fig").exists(), r.err


@pytest.mark.parametrize("args", [BARTO + ["--plant-param", "mu_r=-1"], SIN + ["--param", "nope=1"],
                                  ["trajectory", "--plant", "barto", "--learner", "nope", "--steps", "5"]])
def test_a_command_that_fails_validation_creates_no_out(cli, tmp_path, args):
    out = tmp_path / "a" / "b" / ("t.csv" if args[0] == "trajectory" else "")
    r = cli(*args, "--out", str(out))
    assert r.code == 2 and r.err.count("\n") == 1 and not (tmp_path / "a").exists(), r.err


def test_plant_parameter_ranges_are_documented(cli):
    params = {p["name"]: p for p in cli("show", "plant", "barto", "--json").json()["parameters"]}
    assert params["dt"]["allowed"] == "(0, 1]" and "at most 1 s" in params["dt"]["doc"]
    assert params["l"]["allowed"] == "(0, 100]" and params["m"]["allowed"] == "(0, 1000]"
    assert params["mu_r"]["allowed"] == "[0, 10000]" and params["I"]["allowed"] == "[0, 1e+07]"


def test_a_wider_third_party_range_is_still_refused_where_the_equations_divide_by_zero():
    from dataclasses import replace

    from poleharness.errors import HarnessError
    from poleharness.plugins.plants.barto import Barto

    class Wide(Barto):
        name = "wide"
        parameters = tuple(replace(p, high=None) for p in Barto.parameters)

    assert Wide(m=1e6).packed()[2] == 1e6
    with pytest.raises(HarnessError, match=r"^plant 'wide': m=1e\+308, l=1e\+308 make m l non-finite"):
        Wide(m=1e308, l=1e308)


TRAINING = 'kind = "training"\ntasks = ["sin"]\noptimizers = ["scg"]\nseeds = 1\nmax_flops = 3e4\n'
CONTROL = 'kind = "control"\nplant = "barto"\nlearner = "linear"\nseeds = 1\nmax_trials = 1\nmax_steps = 10\n'
TASK_FILES = [
    (TRAINING.replace("max_flops = 3e4", 'max_flops = "lots"'),
     "bad value 'lots' for key 'max_flops': expected a number"),
    (TRAINING.replace("max_flops = 3e4", "max_flops = inf"), "bad value inf for key 'max_flops': must be finite"),
    (TRAINING + '[[network]]\nhidden = "five"\n', "bad value 'five' for key 'network[0].hidden': expected an integer"),
    (TRAINING + "[[network]]\nhidden = 2.7\n", "bad value 2.7 for key 'network[0].hidden': expected an integer"),
    (TRAINING + "[[network]]\nhidden = 5000\n", "bad value 5000 for key 'network[0].hidden': must be <= 1000"),
    (TRAINING + "task_params = 5\n",
     "bad value 5 for key 'task_params': expected a table of tables of task parameters"),
    (TRAINING + "task_params = {sin = 5}\n",
     "bad value 5 for key 'task_params.sin': expected a table of parameter values"),
    (TRAINING + "max_flops_by_task = [1]\n",
     "bad value [1] for key 'max_flops_by_task': expected a table of flop budgets"),
    (TRAINING + "max_flops_by_task = {sin = -1}\n", "bad value -1.0 for key 'max_flops_by_task.sin': must be > 0.0"),
    (TRAINING + "network = []\n", "key 'network' must be a non-empty list of network tables"),
    (TRAINING.replace('optimizers = ["scg"]', "optimizers = []"),
     "key 'optimizers' must be a non-empty list of optimizers"),
    (TRAINING.replace('tasks = ["sin"]', "tasks = []"), "key 'tasks' must be a non-empty list of names"),
    (TRAINING.replace('tasks = ["sin"]', "tasks = [5]"), "bad value 5 for key 'tasks[0]': expected a string"),
    (TRAINING.replace('["scg"]', "[5]"),
     "bad value 5 for key 'optimizers[0]': expected a name or a table with name, label, params"),
    (TRAINING.replace('["scg"]', '[{name = "scg", params = 5}]'),
     "bad value 5 for key 'optimizers[0].params': expected a table"),
    (TRAINING.replace('["scg"]', '[{label = "x"}]'), "missing key 'optimizers[0].name'"),
    (TRAINING.replace("seeds = 1", "seeds = 10001"), "bad value 10001 for key 'seeds': must be <= 10000"),
    (TRAINING.replace("seeds = 1", "seeds = true"), "bad value True for key 'seeds': expected an integer"),
    (TRAINING.replace('tasks = ["sin"]', 'tasks = ["sin", "abs", "xor"]')
     .replace('optimizers = ["scg"]', 'optimizers = ["scg", "qp", "gd", "rprop"]')
     .replace("seeds = 1", "seeds = 10000"),
     "120,000 runs (networks x tasks x optimizers x seeds) exceed the limit of 100,000 runs per suite file"),
    (TRAINING.replace("tasks", "task"), "unknown key(s) task; allowed:"),
    ('kind = ["training"]\n', "kind must be \"training\" or \"control\", got ['training']"),
    ("# " + "x" * 1_000_000 + "\n", "larger than the limit of 1,000,000 bytes for a suite file"),
    (TRAINING + "[[network]]\nwidth = 3\n",
     "unknown key(s) width in key 'network[0]'; allowed: activation, connectivity, hidden, label"),
    (TRAINING.replace('tasks = ["sin"]\n', ""), "missing key 'tasks'"),
    (CONTROL + 'stop_on_success = "no"\n', "bad value 'no' for key 'stop_on_success': expected true or false"),
    (CONTROL + "params = 5\n", "bad value 5 for key 'params': expected a table of parameter values"),
    (CONTROL + "start = 5\n", "bad value 5 for key 'start': expected a string"),
    (CONTROL + "[params]\nk_theta = [1]\n",
     "bad value [1] for key 'params.k_theta': expected a string, number or boolean"),
    (CONTROL + "[plant_params]\ndt = nan\n", "bad value nan for key 'plant_params.dt': must be finite"),
    (CONTROL.replace("max_steps = 10", "max_steps = 2.5"), "bad value 2.5 for key 'max_steps': expected an integer"),
    (CONTROL.replace("max_trials = 1", "max_trials = 0"), "bad value 0 for key 'max_trials': must be >= 1"),
    (CONTROL + "max_wall_s = inf\n", "bad value inf for key 'max_wall_s': must be finite"),
    (CONTROL + "variant = []\n", "key 'variant' must be a non-empty list of variant tables"),
    (CONTROL + "[[variant]]\nseeds = 0\n", "bad value 0 for key 'variant[0].seeds': must be >= 1"),
    (CONTROL + "[decoders.mine]\ntheta_deg = [0]\n", "missing key 'decoders.mine.theta_dot_deg'"),
    (CONTROL + '[decoders.mine]\ntheta_deg = ["a"]\ntheta_dot_deg = [0]\nx_m = [0]\nx_dot_m = [0]\n',
     "bad value 'a' for key 'decoders.mine.theta_deg[0]': expected a number"),
    (CONTROL.replace('learner = "linear"\n', ""), "missing key 'learner' (at the top, or in every [[variant]])"),
]


@pytest.mark.parametrize("text, message", TASK_FILES, ids=[m[:40] for _, m in TASK_FILES])
def test_task_file_errors_name_the_file_and_the_key(cli, tmp_path, text, message):
    suite = tmp_path / "bad.toml"
    suite.write_text(text)
    r = cli("bench", str(suite), "--out", str(tmp_path / "o"), "--jobs", "1")
    assert r.code == 2 and r.err.startswith(f"error: {suite}: {message}"), r.err
    assert r.err.count("\n") == 1 and not (tmp_path / "o").exists()


@pytest.mark.parametrize("learner, table, name, value, message", [
    ("ase-ace", "params", "reset_ace_traces", '"no"',
     "bad value 'no' for parameter 'reset_ace_traces' of learner 'ase-ace': expected true or false"),
    ("linear", "params", "bang", '"0.5"',
     "bad value '0.5' for parameter 'bang' of learner 'linear': expected a number"),
    ("linear", "plant_params", "dt", '"0.01"',
     "bad value '0.01' for parameter 'dt' of plant 'barto': expected a number"),
])
def test_task_file_strings_are_not_parsed_as_command_line_text(cli, tmp_path, learner, table, name, value, message):
    suite = tmp_path / "s.toml"
    suite.write_text(CONTROL.replace('"linear"', f'"{learner}"') + f"[{table}]\n{name} = {value}\n")
    r = cli("bench", str(suite), "--out", str(tmp_path / "o"), "--jobs", "1")
    assert r.code == 2 and message in r.err and r.err.count("\n") == 1, r.err


def test_task_file_values_of_the_right_type_run(tmp_path):
    from poleharness.bench.suite import load

    suite = tmp_path / "s.toml"
    suite.write_text(CONTROL + "stop_on_success = false\n[params]\nbang = true\nk_theta = -19\n"
                     "[plant_params]\nfriction = \"florian\"\n")
    (job,) = load(suite)
    assert job.spec.stop_on_success is False and job.spec.learner_params == {"bang": True, "k_theta": -19}
    assert job.spec.plant_params == {"friction": "florian"}


def test_training_suites_accept_wall_and_iteration_budgets(tmp_path):
    from dataclasses import fields

    from poleharness.bench.suite import load
    from poleharness.engine.train import TrainSpec
    from poleharness.errors import HarnessError

    suite = tmp_path / "s.toml"
    suite.write_text(TRAINING + "max_wall_s = 60\nmax_iterations = 100\n")
    if {"max_wall_s", "max_iterations"} <= {f.name for f in fields(TrainSpec)}:
        (job,) = load(suite)
        assert (job.spec.max_wall_s, job.spec.max_iterations) == (60.0, 100)
    else:  # not silently ignored while the training runs lack these budgets
        with pytest.raises(HarnessError, match="key 'max_wall_s': this version's training runs have no such budget"):
            load(suite)
    suite.write_text(TRAINING + "max_iterations = 1.5\n")
    with pytest.raises(HarnessError, match=r"bad value 1.5 for key 'max_iterations': expected an integer"):
        load(suite)


@pytest.mark.parametrize("learner, param, bound", [
    ("cma-es", "popsize=1000000000", "must be <= 100000"),
    ("predictor", "predictor_hidden=100000000", "must be <= 1000"),
    ("random-search", "hidden=100000000", "must be <= 1000"),
    ("bayesopt", "max_points=100000000", "must be <= 100000"),
])
def test_learner_sizes_that_allocate_are_bounded(cli, tmp_path, learner, param, bound):
    out = tmp_path / "out"
    r = cli("run", "--learner", learner, "--plant", "barto", "--param", param, "--out", str(out))
    assert r.code == 2 and r.err.count("\n") == 1 and r.err.rstrip().endswith(bound), r.err
    assert not out.exists()
