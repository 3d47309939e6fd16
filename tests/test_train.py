"""Training runs through the library and the CLI: results, budgets, bench, report, errors."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from poleharness.results import read
from poleharness.train import TrainSpec, prepare, train

TASKS = ["sin", "abs", "xor", "10encoder", "simpole", "classify", "munro", "errorbars"]


def test_every_optimizer_on_every_task_stays_within_its_flop_budget(registry):
    for task in TASKS:
        probe = prepare(TrainSpec(task, "gd", max_flops=1e300), registry)[3]
        budget = 12 * (probe.f_flops() + probe.grad_flops())
        for optimizer in registry.names("optimizers"):
            doc = train(TrainSpec(task, optimizer, seed=1, max_flops=budget), registry, ["test"])
            assert doc["metrics"]["flops"] <= budget, (task, optimizer)
            assert doc["stop_reason"] in ("flops", "converged"), (task, optimizer, doc["stop_reason"])
            flops = [c["flops"] for c in doc["curve"]]
            assert flops == sorted(flops) and flops[-1] <= budget
            assert np.isfinite(doc["metrics"]["final_error"])


def test_second_order_methods_beat_momentum_on_sin(registry):
    """The thesis's main finding (section 3.9.5), at 1e6 flops on the default network."""
    errors = {o: train(TrainSpec("sin", o), registry, ["test"])["metrics"]["final_error"] for o in ("gdmom", "scg", "bfgslnsrch")}
    assert errors["scg"] < errors["gdmom"] / 10 and errors["bfgslnsrch"] < errors["gdmom"] / 10


def test_train_cli_writes_document_and_curve(cli, tmp_path):
    r = cli("train", "--task", "xor", "--optimizer", "scg", "--max-flops", "2e5", "--out", str(tmp_path), "--json")
    assert r.code == 0, r.err
    doc = r.json()
    assert doc["network"] == {"n_in": 2, "n_hidden": 5, "n_out": 1, "activation": "tanh", "output": "linear",
                              "connectivity": "layered", "n_weights": 21}
    assert doc["metrics"]["flops"] <= 2e5 and doc["budget"] == {"max_flops": 2e5}
    assert doc["metrics"]["final_error"] == doc["curve"][-1]["training_error"]
    assert doc["evaluations"]["grad"] + doc["evaluations"]["f_and_grad"] > 0
    (json_path,) = tmp_path.glob("xor-scg-seed0-*.json")
    assert read(json_path) == doc
    rows = list(csv.reader(json_path.with_suffix(".csv").open()))
    assert rows[0] == ["iteration", "flops", "objective", "training_error"] and len(rows) == len(doc["curve"]) + 1


def test_train_runs_aggregate_seeds(cli, tmp_path):
    r = cli("train", "--task", "sin", "--optimizer", "rprop", "--runs", "3", "--max-flops", "1e5",
            "--out", str(tmp_path), "--json")
    summary = r.json()
    assert summary["seeds"] == [0, 1, 2]
    errors = sorted(run["final_error"] for run in summary["runs"])
    assert summary["median_final_error"] == errors[1]
    assert summary["ci"][0] <= errors[1] <= summary["ci"][1]


def test_classify_defaults_and_variants(registry):
    doc = train(TrainSpec("classify", "scg", max_flops=2e6), registry, ["test"])
    assert doc["network"]["connectivity"] == "full" and doc["network"]["output"] == "softmax"
    assert doc["task"]["loss"] == "logprob" and doc["task"]["patterns"] == 300
    assert doc["curve"][-1]["training_error"] < doc["curve"][0]["training_error"]
    assert prepare(TrainSpec("classify", "scg"), registry)[4] == 1e8
    net = prepare(TrainSpec("sin", "gd", hidden=8, activation="logsig", connectivity="full"), registry)[2]
    assert (net.n_hidden, net.activation, net.connectivity, net.n_weights) == (8, "logsig", "full", 16 + 9 + 1)


def test_munro_joined_networks_form_a_cosine(registry):
    doc = train(TrainSpec("munro", "bfgslnsrch", max_flops=3e6), registry, ["test"])
    extras = doc["extras"]
    assert extras["model_training_error"] < 1e-4
    joined, x = np.array(extras["joined"]), np.array(extras["x"])
    assert np.max(np.abs(joined - np.cos(x))) < 0.1


BAD = [
    (["train", "--task", "sine", "--optimizer", "scg"], "error: unknown task 'sine' (did you mean 'sin'"),
    (["train", "--task", "sin", "--optimizer", "sgc"], "error: unknown optimizer 'sgc' (did you mean 'scg'"),
    (["train", "--task", "sin", "--optimizer", "scg", "--max-flops", "100"],
     "error: --max-flops 100 is too small for one evaluation of task 'sin' on a 1-5-1 network"),
    (["train", "--task", "sin", "--optimizer", "scg", "--output", "softmax"],
     "error: task 'sin' is a regression task: it needs linear outputs, not softmax"),
    (["train", "--task", "classify", "--optimizer", "scg", "--output", "linear"],
     "error: task 'classify' is a classification task: it needs softmax outputs, not linear"),
    (["train", "--task", "sin", "--optimizer", "scg", "--activation", "relu"], "error: unknown activation 'relu'"),
    (["train", "--task", "sin", "--optimizer", "scg", "--hidden", "0"], "error: bad value 0 for --hidden: must be >= 1"),
    (["train", "--task", "simpole", "--optimizer", "scg", "--task-param", "patterns=-3"], "error: bad value -3 for parameter 'patterns' of task 'simpole'"),
    (["train", "--task", "sin", "--optimizer", "gdmom", "--param", "alpha=1.5"], "error: bad value 1.5 for parameter 'alpha' of optimizer 'gdmom': must be < 1.0"),
    (["train", "--task", "sin", "--optimizer", "scg", "--max-flops", "-1"], "error: --max-flops must be positive"),
    (["bench", "nowhere"], "error: no such task file or folder: nowhere"),
]


@pytest.mark.parametrize("args, message", BAD, ids=[" ".join(a[-2:]) for a, _ in BAD])
def test_bad_training_input_is_one_line_and_exit_2(cli, tmp_path, args, message):
    r = cli(*args, "--out", str(tmp_path / "o"))
    assert r.code == 2 and r.err.startswith(message), r.err
    assert r.err.count("\n") == 1 and not (tmp_path / "o").exists()


def test_check_derivatives(cli):
    r = cli("check", "derivatives", "--task", "simpole", "--activation", "logsig", "--connectivity", "full", "--json")
    info = r.json()
    assert info["network"] == "5-5-4 logsig full"
    assert info["gradient_relative_error"] < 1e-5 and info["hvp_relative_error"] < 1e-5 and info["hessian_asymmetry"] < 1e-12
    assert "gradient" in cli("check", "derivatives").out


SUITE = """
kind = "training"
description = "smoke"
tasks = ["sin", "xor"]
optimizers = ["scg", {name = "gdmom", label = "gdmom0.5", params = {alpha = 0.5}}]
seeds = 2
max_flops = 3e4
[[network]]
label = "small"
hidden = 2
"""


def test_bench_is_resumable_and_summarises(cli, tmp_path):
    suite = tmp_path / "suite.toml"
    suite.write_text(SUITE)
    out = tmp_path / "bench"
    first = cli("bench", str(suite), "--out", str(out), "--jobs", "1", "--json").json()
    assert (first["jobs"], first["ran"], first["reused"]) == (8, 8, 0)
    rows = list(csv.DictReader((out / "summary.csv").open()))
    assert len(rows) == 8 and {r["optimizer"] for r in rows} == {"scg", "gdmom0.5"} and {r["variant"] for r in rows} == {"small"}
    assert all(float(r["flops"]) <= 3e4 for r in rows)
    again = cli("bench", str(suite), "--out", str(out), "--seeds", "3", "--json").json()
    assert (again["jobs"], again["ran"], again["reused"]) == (12, 4, 8)
    rows = list(csv.DictReader((out / "summary.csv").open()))
    figures = cli("report", str(out), "--out", str(tmp_path / "fig"), "--json").json()
    names = sorted(p.split("/")[-1] for p in figures)
    assert names == ["error-sin-1-2-1_tanh_layered-3e+04.png", "error-xor-2-2-1_tanh_layered-3e+04.png", "flops-cpu.png", "medians.md"]
    assert all((tmp_path / "fig" / n).stat().st_size > 10_000 for n in names if n.endswith(".png"))
    table = (tmp_path / "fig" / "medians.md").read_text().splitlines()
    assert len(table) == 2 + 4 and all(line.endswith("|") for line in table)
    sin_scg = [r for r in rows if r["task"] == "sin" and r["optimizer"] == "scg"]
    expected = float(np.median([float(r["final_error"]) for r in sin_scg]))
    assert any(line.startswith("| sin | 1-2-1 tanh layered | 3e+04 | scg | 3 |") and f"{expected:.3g}" in line for line in table)


@pytest.mark.parametrize(
    "text, message",
    [
        ("kind = 'training'\ntasks = []\noptimizers = ['scg']", "'tasks' must be a non-empty list"),
        ("kind = 'training'\ntasks = ['sin']\noptimizers = ['scg']\ncolour = 1", "unknown key(s) colour"),
        ("kind = 'other'\ntasks = ['sin']", "kind must be \"training\" or \"control\""),
        ("kind = 'control'\ntasks = ['sin']", "unknown key(s) tasks"),
        ("kind = 'control'\nplant = 'barto'\nlearner = 'linear'\nmax_steps = 0", "bad value 0 for key 'max_steps': must be >= 1"),
        ("kind = 'control'\nplant = 'barto'\nlearner = 'linear'\n[params]\nk_x = 'a'", "bad value 'a' for parameter 'k_x'"),
        ("kind = = 'training'", "not valid TOML"),
        ("kind = 'training'\ntasks = ['sin']\noptimizers = ['nope']", "unknown optimizer 'nope'"),
    ],
)
def test_malformed_task_files(cli, tmp_path, text, message):
    suite = tmp_path / "bad.toml"
    suite.write_text(text)
    r = cli("bench", str(suite), "--out", str(tmp_path / "o"))
    assert r.code == 2 and message in r.err and r.err.count("\n") == 1, r.err


def test_shipped_task_files_expand(registry):
    from pathlib import Path

    from poleharness.bench import plan
    from poleharness.suite import discover, load

    files = discover(Path(__file__).parent.parent / "tasks" / "training")
    jobs = [job for path in files for job in load(path, 1)]
    planned = plan(jobs, registry, Path("/nonexistent"))
    assert len({p.run_id for p in planned}) < len(planned)  # suites share runs
    assert {j.spec.task for j in jobs} == set(TASKS)
    budgets = {(j.suite, j.spec.task): j.spec.max_flops for j in jobs}
    assert budgets[("fig3.19-gradient-descent", "simpole")] == 1e7
    assert budgets[("fig3.21-variable-metric", "simpole")] == 1e7
    assert budgets[("fig3.22-classify", "classify")] is None  # the task's default, 1e8
    assert json.dumps([j.spec.optimizer_params for j in jobs if j.optimizer_label == "gdmom0.1"][0]) == '{"alpha": 0.1}'


def test_shipped_control_task_files_expand(registry):
    from pathlib import Path

    from poleharness.bench import plan
    from poleharness.suite import discover, load

    files = discover(Path(__file__).parent.parent / "tasks" / "control")
    jobs = [job for path in files for job in load(path)]
    planned = plan(jobs, registry, Path("/nonexistent"))
    by_suite: dict[str, set] = {}
    for job in jobs:
        by_suite.setdefault(job.suite, set()).add((job.optimizer_label, job.spec.learner))
    assert {label for label, _ in by_suite["fig6.6-simplex-sa"]} == {"simplex-sa block 10", "simplex-sa block 20"}
    assert len([j for j in jobs if j.suite == "policy-search-comparison"]) == 9 * 20
    (fig64,) = [j for j in jobs if j.suite == "fig6.4-random-search"]
    assert fig64.spec.budget.max_trials == 50_000 and not fig64.spec.stop_on_success
    fig55 = {p.run_id for p in planned if p.job.suite == "fig6.5-simplex"}
    assert fig55 <= {p.run_id for p in planned if p.job.suite == "policy-search-comparison"}  # shared runs
