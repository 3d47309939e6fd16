"""Training runs through the library and the CLI: results, budgets, bench, report, errors."""

from __future__ import annotations

import csv
import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from poleharness.engine.train import TrainSpec, prepare, train
from poleharness.results import read, validate

from helpers.paths import ROOT

TASKS = ["sin", "abs", "xor", "10encoder", "simpole", "classify", "munro", "errorbars", "direct-inverse"]


def test_every_optimizer_on_every_task_stays_within_its_flop_budget(registry):
    for task in TASKS:
        probe = prepare(TrainSpec(task, "gd", max_flops=1e300), registry).objective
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
    errors = {o: train(TrainSpec("sin", o), registry, ["test"])["metrics"]["final_error"]
              for o in ("gdmom", "scg", "bfgslnsrch")}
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
    assert prepare(TrainSpec("classify", "scg"), registry).budget == 1e8
    net = prepare(TrainSpec("sin", "gd", hidden=8, activation="logsig", connectivity="full"), registry).net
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
    (["train", "--task", "sin", "--optimizer", "scg", "--hidden", "0"],
     "error: bad value 0 for --hidden: must be >= 1"),
    (["train", "--task", "simpole", "--optimizer", "scg", "--task-param", "patterns=-3"],
     "error: bad value -3 for parameter 'patterns' of task 'simpole'"),
    (["train", "--task", "sin", "--optimizer", "gdmom", "--param", "alpha=1.5"],
     "error: bad value 1.5 for parameter 'alpha' of optimizer 'gdmom': must be < 1.0"),
    (["train", "--task", "sin", "--optimizer", "scg", "--max-flops", "-1"], "error: --max-flops must be positive"),
    (["bench", "nowhere"], "error: no such suite file or folder: nowhere"),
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
    assert info["gradient_relative_error"] < 1e-5 and info["hvp_relative_error"] < 1e-5
    assert info["hessian_asymmetry"] < 1e-12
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
    assert len(rows) == 8 and {r["optimizer"] for r in rows} == {"scg", "gdmom0.5"}
    assert {r["variant"] for r in rows} == {"small"}
    assert all(float(r["flops"]) <= 3e4 for r in rows)
    again = cli("bench", str(suite), "--out", str(out), "--seeds", "3", "--json").json()
    assert (again["jobs"], again["ran"], again["reused"]) == (12, 4, 8)
    rows = list(csv.DictReader((out / "summary.csv").open()))
    figures = cli("report", str(out), "--out", str(tmp_path / "fig"), "--json").json()
    names = sorted(p.split("/")[-1] for p in figures)
    assert names == ["error-sin-1-2-1_tanh_layered-3e+04.png", "error-xor-2-2-1_tanh_layered-3e+04.png",
                     "flops-cpu.png", "gallery.html", "gallery.md", "medians.md"]
    assert all((tmp_path / "fig" / n).stat().st_size > 10_000 for n in names if n.endswith(".png"))
    table = (tmp_path / "fig" / "medians.md").read_text().splitlines()
    assert len(table) == 2 + 4 and all(line.endswith("|") for line in table)
    sin_scg = [r for r in rows if r["task"] == "sin" and r["optimizer"] == "scg"]
    expected = float(np.median([float(r["final_error"]) for r in sin_scg]))
    assert any(line.startswith("| sin | 1-2-1 tanh layered | 3e+04 | scg | 3 |") and f"{expected:.3g}" in line
               for line in table)


@pytest.mark.parametrize(
    "text, message",
    [
        ("kind = 'training'\ntasks = []\noptimizers = ['scg']", "'tasks' must be a non-empty list"),
        ("kind = 'training'\ntasks = ['sin']\noptimizers = ['scg']\ncolour = 1", "unknown key(s) colour"),
        ("kind = 'other'\ntasks = ['sin']", "kind must be \"training\" or \"control\""),
        ("kind = 'control'\ntasks = ['sin']", "unknown key(s) tasks"),
        ("kind = 'control'\nplant = 'barto'\nlearner = 'linear'\nmax_steps = 0",
         "bad value 0 for key 'max_steps': must be >= 1"),
        ("kind = 'control'\nplant = 'barto'\nlearner = 'linear'\n[params]\nk_x = 'a'",
         "bad value 'a' for parameter 'k_x'"),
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

    from poleharness.bench.plan import plan
    from poleharness.bench.suite import discover, load

    files = discover(ROOT / "tasks" / "training")
    jobs = [job for path in files for job in load(path, 1)]
    planned = plan(jobs, registry, Path("/nonexistent"))
    assert len({p.run_id for p in planned}) < len(planned)  # suites share runs
    assert {j.spec.task for j in jobs} == set(TASKS)
    budgets = {(j.suite, j.spec.task): j.spec.max_flops for j in jobs}
    assert budgets[("fig3.19-gradient-descent", "simpole")] == 1e7
    assert budgets[("fig3.21-variable-metric", "simpole")] == 1e7
    assert budgets[("fig3.22-classify", "classify")] is None  # the task's default, 1e8
    assert json.dumps([j.spec.optimizer_params for j in jobs if j.entry_label == "gdmom0.1"][0]) == '{"alpha": 0.1}'


def test_shipped_control_task_files_expand(registry):
    from pathlib import Path

    from poleharness.bench.plan import plan
    from poleharness.bench.suite import discover, load

    files = discover(ROOT / "tasks" / "control")
    jobs = [job for path in files for job in load(path)]
    planned = plan(jobs, registry, Path("/nonexistent"))
    by_suite: dict[str, set] = {}
    for job in jobs:
        by_suite.setdefault(job.suite, set()).add((job.entry_label, job.spec.learner))
    assert {label for label, _ in by_suite["fig6.6-simplex-sa"]} == {
        "simplex-sa block 10", "simplex-sa block 20", "simplex-sa block 10 (thesis preset)",
        "simplex-sa block 20 (thesis preset)"}
    comparison = [j for j in jobs if j.suite == "policy-search-comparison"]
    assert len(comparison) == 11 * 200 + 60  # 100 seeds and 100 held out; bayesopt, which no claim reads, 30 and 30
    # no default was tuned on them (tuning seeds: 10000 and up)
    assert {j.spec.seed for j in comparison} == {*range(2000, 2100), *range(5000, 5100)}
    assert {j.entry_label for j in comparison if j.spec.preset == "thesis"} == {
        "simplex-sa block 10 (thesis preset)", "simplex-sa block 20 (thesis preset)", "predictor (thesis preset)"}
    fig64 = [j for j in jobs if j.suite == "fig6.4-random-search"]
    assert len(fig64) == 60 and all(j.spec.budget.max_trials == 50_000 and not j.spec.stop_on_success for j in fig64)
    fig68 = {p.run_id for p in planned if p.job.suite == "fig6.8-predictor"}
    assert len(fig68) == 10  # the default and the thesis preset are different runs


# --- budgets the harness enforces, and failures that stay inside the plugin ---

MISBEHAVING = """
import numpy as np
from poleharness import hookimpl
from poleharness.optimizer import Optimizer
from poleharness.plugins.tasks.xor import Xor


class SelfCharging(Optimizer):
    name = "self-charging"
    description = "adds to the flop counter's total itself"

    def iterate(self, objective, w0):
        f, g = objective.f_and_grad(w0)
        yield w0, f
        while True:
            objective.flops.spent += 10**7
            yield w0, f


class NeverCharging(Optimizer):
    name = "never-charging"
    description = "yields for ever without evaluating"

    def iterate(self, objective, w0):
        while True:
            yield w0, 1.0


class Raising(Optimizer):
    name = "raising"
    description = "gradient steps, then raises on seeds whose first weight exceeds 0.3"

    def iterate(self, objective, w0):
        w = w0
        for _ in range(3):
            f, g = objective.f_and_grad(w)
            yield w, f
            w = w - 0.01 * g
        if w0[0] > 0.3:
            raise ValueError("boom\\nat iteration 3")
        yield w, objective.f(w)


class NoData(Xor):
    name = "no-data"
    description = "a task whose data cannot be made"

    def data(self):
        raise RuntimeError("the data file is missing")


@hookimpl
def register_optimizers(register):
    for cls in (SelfCharging, NeverCharging, Raising):
        register(cls)


@hookimpl
def register_tasks(register):
    register(NoData)
"""


@pytest.fixture
def misbehaving(tmp_path, monkeypatch):
    """A fake installed distribution, misbehaving-optimizers 0.1, with the plugin `misbehaving`."""
    from helpers.plugin_factory import install_fake_plugin

    site = tmp_path / "site"
    install_fake_plugin(site, "misbehaving-optimizers", "0.1", {"misbehaving": "misbehaving_optimizers"},
                        {"misbehaving_optimizers": MISBEHAVING})
    monkeypatch.syspath_prepend(str(site))
    return tmp_path / "out"


def _train_cli(cli, out, *args):
    return cli("train", "--task", "xor", "--max-flops", "1e5", "--out", str(out), "--json", *args)


def test_self_charging_optimizer_cannot_overspend(cli, misbehaving):
    r = _train_cli(cli, misbehaving, "--optimizer", "self-charging")
    assert r.code == 1
    doc = r.json()
    assert doc["stop_reason"] == "error" and doc["metrics"]["flops"] <= 1e5 and doc["iterations"] == 0
    assert doc["error"] == {"kind": "optimizer", "entry": "self-charging", "plugin": "misbehaving",
                            "distribution": "misbehaving-optimizers", "version": "0.1", "type": "AttributeError",
                            "message": doc["error"]["message"]}
    assert "spent" in doc["error"]["message"]
    assert r.err.startswith("error: seed 0: optimizer 'self-charging' "
                            "(plugin 'misbehaving', misbehaving-optimizers 0.1) raised AttributeError:")
    assert r.err.count("\n") == 1
    (path,) = misbehaving.glob("xor-self-charging-seed0-*.json")
    assert read(path) == doc


@pytest.mark.parametrize("args, stop, budget", [
    (["--max-iterations", "50"], "iterations", {"max_flops": 1e5, "max_iterations": 50}),
    (["--max-wall-s", "0.2"], "wall", {"max_flops": 1e5, "max_wall_s": 0.2}),
])
def test_never_charging_optimizer_stops_at_its_iteration_or_wall_budget(cli, misbehaving, args, stop, budget):
    from poleharness.optimizer import CURVE_POINTS

    r = _train_cli(cli, misbehaving, "--optimizer", "never-charging", *args)
    assert r.code == 0, r.err
    doc = r.json()
    assert (doc["stop_reason"], doc["budget"], doc["metrics"]["flops"]) == (stop, budget, 0)
    assert len(doc["curve"]) <= CURVE_POINTS and doc["curve"][-1]["iteration"] == doc["iterations"]
    if stop == "iterations":
        assert doc["iterations"] == 50 and [c["iteration"] for c in doc["curve"]] == list(range(51))


def test_never_charging_optimizer_without_wall_or_iteration_budget_ends_in_an_error(cli, misbehaving):
    from poleharness.optimizer import STALL_ITERATIONS

    r = _train_cli(cli, misbehaving, "--optimizer", "never-charging")
    assert r.code == 1
    doc = r.json()
    assert doc["stop_reason"] == "error" and doc["iterations"] == STALL_ITERATIONS
    assert (doc["error"]["type"], doc["error"]["entry"]) == ("BudgetViolation", "never-charging")
    assert doc["error"]["message"].startswith("the optimizer made no evaluation (no flop charge) in 10,000 iterations")
    assert doc["budget"] == {"max_flops": 1e5}


def test_raising_optimizer_fails_alone_and_the_other_seeds_run(cli, misbehaving):
    r = _train_cli(cli, misbehaving, "--optimizer", "raising", "--seed", "2", "--runs", "3")
    assert r.code == 1
    assert r.err == ("error: seed 3: optimizer 'raising' (plugin 'misbehaving', misbehaving-optimizers 0.1) "
                     "raised ValueError: boom at iteration 3 (--debug shows the traceback)\n")
    summary = r.json()
    assert summary["errors"] == 1 and [run["stop_reason"] for run in summary["runs"]] == ["converged", "error",
                                                                                          "converged"]
    fine = sorted(run["final_error"] for run in summary["runs"] if run["stop_reason"] != "error")
    assert summary["median_final_error"] == float(np.median(fine))
    docs = {d["seed"]: d for d in map(read, misbehaving.glob("xor-raising-seed*.json"))}
    assert sorted(docs) == [2, 3, 4]
    failed = docs[3]
    assert failed["error"]["message"] == "boom\nat iteration 3"
    assert failed["iterations"] == 2 and len(failed["curve"]) == 3
    assert failed["metrics"]["flops"] == failed["curve"][-1]["flops"] > 0
    assert failed["metrics"]["final_error"] == failed["curve"][-1]["training_error"]
    assert all("error" not in docs[s] and docs[s]["iterations"] == 3 for s in (2, 4))


def test_a_task_whose_data_fails_is_one_line_and_exit_1(cli, misbehaving):
    r = cli("train", "--task", "no-data", "--optimizer", "scg", "--out", str(misbehaving))
    assert r.code == 1 and r.err == ("error: task 'no-data' (plugin 'misbehaving', misbehaving-optimizers 0.1) "
                                     "raised RuntimeError: the data file is missing (--debug shows the traceback)\n")
    assert not misbehaving.exists()


def test_train_budget_options_are_checked_before_work(cli, tmp_path):
    r = cli("train", "--task", "xor", "--optimizer", "scg", "--max-wall-s", "0", "--out", str(tmp_path / "o"))
    assert r.code == 2 and r.err == "error: --max-wall-s must be a positive number of seconds, got 0.0\n"
    r = cli("train", "--task", "xor", "--optimizer", "scg", "--max-iterations", "-1", "--out", str(tmp_path / "o"))
    assert r.code == 2 and r.err == "error: --max-iterations must be a positive whole number, got -1\n"


def test_budgets_not_given_leave_the_run_id_unchanged(registry):
    base = TrainSpec("xor", "scg", max_flops=2e4)
    doc = train(base, registry, ["test"])
    limited = train(TrainSpec("xor", "scg", max_flops=2e4, max_iterations=10**6, max_wall_s=1e6), registry, ["test"])
    assert doc["budget"] == {"max_flops": 2e4} and limited["budget"] == {"max_flops": 2e4, "max_iterations": 10**6,
                                                                         "max_wall_s": 1e6}
    assert limited["run_id"] != doc["run_id"] and limited["metrics"]["final_error"] == doc["metrics"]["final_error"]
    assert doc["run_id"] == train(base, registry, ["again"])["run_id"]


def test_reference_results_are_reproduced(registry):
    """Rows of results/training/summary.csv (the thesis comparisons) come out the same, run id
    included: to the last bit in the floating-point environment they were computed in, to 1e-9
    elsewhere (numpy's tanh differs in the last bits between AVX2 and AVX-512; these two runs are
    not chaotic, so the difference stays there)."""

    from helpers.pinning import shipped_numerics

    rows = {r["run_id"]: r for r in csv.DictReader((ROOT / "results" / "training" / "summary.csv").open())}
    exact = shipped_numerics()
    for spec in (TrainSpec("sin", "gdmom", seed=0), TrainSpec("xor", "rprop", seed=3)):
        doc = train(spec, registry, ["test"])
        row = rows[doc["run_id"]]
        error = float(row["final_error"]) if exact else pytest.approx(float(row["final_error"]), rel=1e-9)
        assert (doc["metrics"]["final_error"], doc["metrics"]["flops"], doc["iterations"], doc["stop_reason"]) == (
            error, int(row["flops"]), int(row["iterations"]), row["stop_reason"])


@pytest.fixture(scope="module")
def own_registry():
    """A registry of the built-ins that tests may add entries to (the session's stays as installed)."""
    from poleharness.registry.manager import Registry

    return Registry.load(strict=True)


def _add(registry, kind, cls):
    from poleharness.registry.entries import PluginInfo

    if cls.name not in registry.names(kind):
        registry.add(kind, cls, PluginInfo("test-plugin", "test-dist", "9.9", "tests"))


def _optimizers():
    """Two misbehaving optimizers for in-process runs: one writes the counter's private total
    (past the read-only `spent`), one never evaluates."""
    from poleharness.optimizer import Optimizer

    class SlotWriter(Optimizer):
        name = "slot-writer"
        description = "writes the counter's private total"

        def iterate(self, objective, w0):
            f, g = objective.f_and_grad(w0)
            yield w0, f
            objective.flops._spent += 10**7
            yield w0, f

    class Idle(Optimizer):
        name = "idle"
        description = "yields for ever without evaluating"

        def iterate(self, objective, w0):
            while True:
                yield w0, 0.5

    return SlotWriter, Idle


def test_an_optimizer_writing_the_private_total_ends_in_an_error_and_cannot_raise_the_recorded_flops(own_registry):
    slot_writer, _ = _optimizers()
    _add(own_registry, "optimizers", slot_writer)
    doc = train(TrainSpec("xor", "slot-writer", max_flops=1e5), own_registry, ["test"])
    assert doc["stop_reason"] == "error" and doc["error"]["type"] == "BudgetViolation"
    assert doc["error"]["message"].startswith("the flop total 10000")
    assert "exceeds the budget of 100000" in doc["error"]["message"]
    assert (doc["error"]["plugin"], doc["error"]["distribution"], doc["error"]["version"]) == ("test-plugin",
                                                                                               "test-dist", "9.9")
    assert doc["metrics"]["flops"] == doc["curve"][0]["flops"] < 1e5
    validate(doc)


def test_a_task_whose_extras_raise_records_the_error_against_the_task(own_registry):
    from poleharness.plugins.tasks.xor import Xor

    class BadExtras(Xor):
        name = "bad-extras"
        description = "extras raise"

        def extras(self, objective, w):
            raise KeyError("figure")

    _add(own_registry, "tasks", BadExtras)
    doc = train(TrainSpec("bad-extras", "scg", max_flops=2e4), own_registry, ["test"])
    assert doc["stop_reason"] == "error" and doc["extras"] == {}
    assert {k: doc["error"][k] for k in ("kind", "entry", "type", "message")} == {
        "kind": "task", "entry": "bad-extras", "type": "KeyError", "message": "'figure'"}
    validate(doc)


@given(st.data())
@settings(max_examples=25)
def test_budgets_hold_for_any_budget_and_optimizer(own_registry, data):
    """metrics.flops <= budget.max_flops, the iterations and curve within their bounds, whatever runs."""
    import poleharness.optimizer

    for cls in _optimizers():
        _add(own_registry, "optimizers", cls)
    optimizer = data.draw(st.sampled_from(own_registry.names("optimizers")))
    one = prepare(TrainSpec("xor", "gd", max_flops=1e300), own_registry).objective
    evaluation = one.f_flops() + one.grad_flops()
    max_flops = data.draw(st.integers(evaluation, 60 * evaluation))
    max_iterations = data.draw(st.one_of(st.none(), st.integers(1, 200)))
    points = data.draw(st.integers(2, 12))
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(poleharness.optimizer, "CURVE_POINTS", points)
        mp.setattr(poleharness.optimizer, "STALL_ITERATIONS", 500)
        doc = train(TrainSpec("xor", optimizer, max_flops=float(max_flops), max_iterations=max_iterations),
                    own_registry, ["test"])
    validate(doc)
    assert doc["metrics"]["flops"] <= doc["budget"]["max_flops"] == max_flops
    assert len(doc["curve"]) <= points
    assert max_iterations is None or doc["iterations"] <= max_iterations
    assert math.isfinite(doc["metrics"]["objective"])  # also when the budget ended the run before a first point
    flops = [c["flops"] for c in doc["curve"]]
    assert flops == sorted(flops) and all(f <= doc["metrics"]["flops"] for f in flops)
    assert [c["iteration"] for c in doc["curve"][-1:]] == ([doc["iterations"]] if flops else [])
    unbounded = optimizer == "slot-writer" or (optimizer == "idle" and max_iterations is None)
    assert (doc["stop_reason"] == "error") == unbounded


def test_debug_shows_the_traceback_of_a_training_runs_failure(cli, misbehaving):
    r = cli("--debug", "train", "--task", "sin", "--optimizer", "raising", "--seed", "3", "--max-flops", "1e5",
            "--out", str(misbehaving))
    assert r.code == 1
    first, *rest = r.err.splitlines()
    assert first.startswith("error: seed 3: optimizer 'raising'") and "--debug" not in first
    assert rest[0] == "Traceback (most recent call last):" and rest[-2:] == ["ValueError: boom", "at iteration 3"]


@pytest.mark.parametrize("task", ["sin", "abs", "xor", "10encoder", "simpole", "classify", "munro", "errorbars"])
def test_every_tasks_evaluations_charge_exactly_their_declared_flops(registry, task):
    """f at a new point charges f_flops, the gradient there then grad_flops, and the Hessian-vector
    product then hvp_flops (munro's finite-difference hvp once charged only its two gradients)."""
    prepared = prepare(TrainSpec(task, "gd", max_flops=1e12), registry)
    net, objective = prepared.net, prepared.objective
    rng = np.random.default_rng(0)
    w, v = rng.normal(size=net.n_weights), rng.normal(size=net.n_weights)
    declared = {"f": objective.f_flops(), "grad": objective.grad_flops(), "hvp": objective.hvp_flops()}
    for kind, call in (("f", lambda: objective.f(w)), ("grad", lambda: objective.grad(w)),
                       ("hvp", lambda: objective.hvp(w, v))):
        before = objective.flops.spent
        call()
        assert objective.flops.spent - before == declared[kind], kind
