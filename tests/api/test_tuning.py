"""The tuning protocol (tasks/tuning/README.md): every tuned default names the sweep that chose it
(a task file under tasks/tuning/) and its shipped results (under results/tuning/); the sweep ran on
seeds disjoint from every seed a reported task file uses; and the documented selection rule, applied
to the shipped per-run CSV, gives the default."""

from __future__ import annotations

import csv
import math
import re
import tomllib
from pathlib import Path

import numpy as np
import pytest

from poleharness.bench.suite import load

from helpers.paths import ROOT
from helpers.registries import builtin_parameters, source_kind

TUNING = ROOT / "tasks" / "tuning"
RESULTS = ROOT / "results" / "tuning"
REPORTED = [ROOT / "tasks" / "control", ROOT / "tasks" / "training"]
#: The thesis's value of a tuned parameter where it gives one (the rule's tie-break,
#: tasks/tuning/README.md): section 6.3.5 trains the predictor without weight decay. The thesis
#: gives no value of alpha_eb (section 8.1.1: "with appropriate dimensions").
THESIS = {"weight_decay": 0.0}


def _tuned_parameters():
    for where, p in builtin_parameters():
        if source_kind(p) == "tuned":
            yield where, where.split()[1], p


TUNED = list(_tuned_parameters())


def _sweep(source: str) -> tuple[Path, Path]:
    """The task file and the results table a tuned source names."""
    task = re.search(r"\btasks/tuning/[\w.-]+\.toml\b", source)
    table = re.search(r"\bresults/tuning/[\w.-]+\.md\b", source)
    assert task and table, f"a tuned source names its task file and results table: {source!r}"
    return ROOT / task[0], ROOT / table[0]


def _sweep_values(task: Path, param: str) -> dict[str, float]:
    """Each variant's label and its value of `param` (the value the sweep tries)."""
    data = tomllib.loads(task.read_text(encoding="utf-8"))
    values = {}
    for v in data["variant"]:
        params = {**data.get("params", {}), **v.get("params", {})}
        values[v.get("label", v.get("learner", data.get("learner")))] = params[param]
    return values


def select(rows: list[dict], values: dict[str, float], thesis: float | None) -> float:
    """The selection rule of tasks/tuning/README.md: most successes over the sweep's seeds, then
    the lowest median trials to success (a failing seed counts as infinitely many trials), then
    the thesis's value if it is among those left, else the smallest value."""
    by_label: dict[str, list[float]] = {label: [] for label in values}
    for row in rows:
        by_label[row["learner"]].append(float(row["trials_to_success"]) if row["trials_to_success"] else math.inf)
    score = {label: (-int(np.isfinite(t).sum()), float(np.median(t))) for label, t in by_label.items()}
    best = min(score.values())
    left = sorted(values[label] for label, s in score.items() if s == best)
    return thesis if thesis in left else left[0]


def _reported_seeds() -> set[int]:
    seeds = set()
    for folder in REPORTED:
        for path in sorted(folder.glob("*.toml")):
            seeds |= {job.spec.seed for job in load(path)}
    return seeds


def test_there_are_tuned_defaults():
    assert sorted(where for where, _, _ in TUNED) == [
        "learners predictor weight_decay", "learners predictor-eb alpha_eb", "learners predictor-eb weight_decay"]


@pytest.mark.parametrize("where, learner, param", TUNED, ids=[w for w, _, _ in TUNED])
def test_a_tuned_default_names_its_sweep_and_results(where, learner, param):
    task, table = _sweep(param.source)
    assert task.is_file(), f"{where}: no task file {task}"
    assert table.is_file(), f"{where}: no results table {table}"
    assert (RESULTS / f"{task.stem}-summary.csv").is_file()
    assert task.stem in table.read_text(encoding="utf-8")  # the table's header names its task file
    jobs = load(task)
    seeds = sorted({job.spec.seed for job in jobs})
    assert f"seeds {seeds[0]}-{seeds[-1]}" in param.source
    assert "disjoint from every reported seed" in param.source


@pytest.mark.parametrize("where, learner, param", TUNED, ids=[w for w, _, _ in TUNED])
def test_a_sweep_runs_on_seeds_no_reported_task_file_uses(where, learner, param):
    task, _ = _sweep(param.source)
    jobs = load(task)
    data = tomllib.loads(task.read_text(encoding="utf-8"))
    first = data["first_seed"]
    expected = set()
    for v in data["variant"]:
        expected |= set(range(first, first + v.get("seeds", data.get("seeds", 5))))
    swept = {job.spec.seed for job in jobs}
    assert swept == expected and min(swept) >= 10_000
    assert swept.isdisjoint(_reported_seeds())


@pytest.mark.parametrize("where, learner, param", TUNED, ids=[w for w, _, _ in TUNED])
def test_the_rule_applied_to_the_shipped_runs_gives_the_default(where, learner, param):
    task, _ = _sweep(param.source)
    values = _sweep_values(task, param.name)
    with open(RESULTS / f"{task.stem}-summary.csv", newline="", encoding="utf-8") as f:
        rows = list(csv.DictReader(f))
    jobs = load(task)
    # the shipped CSV holds exactly the sweep's runs: every variant on every seed, once
    assert sorted((r["learner"], int(r["seed"])) for r in rows) == sorted(
        (j.entry_label, j.spec.seed) for j in jobs)
    assert {r["suite"] for r in rows} == {task.stem}
    assert select(rows, values, THESIS.get(param.name)) == param.default


def test_the_rule_prefers_successes_then_speed_then_the_thesis_then_the_smaller():
    values = {"a": 0.0, "b": 1e-3, "c": 1e-2}
    def row(label, t):
        return {"learner": label, "trials_to_success": "" if t is None else str(t)}
    more = [row("a", None), row("a", 5), row("b", 9), row("b", 9), row("c", 1), row("c", None)]
    assert select(more, values, 0.0) == 1e-3
    faster = [row("a", 50), row("b", 7), row("c", 9)]
    assert select(faster, values, 0.0) == 1e-3
    tie = [row("a", 7), row("b", 7), row("c", 7)]
    assert select(tie, values, 1e-2) == 1e-2 and select(tie, values, None) == 0.0


def test_every_tuning_file_loads_and_names_only_existing_learners_and_params(registry):
    files = sorted(TUNING.glob("*.toml"))
    assert files
    for path in files:
        jobs = load(path)
        assert jobs and min(j.spec.seed for j in jobs) >= 10_000
        for job in jobs:
            entry = registry.entry("learners", job.spec.learner)
            names = {p.name for p in entry.obj.parameters}
            assert set(job.spec.learner_params) <= names, (path.name, job.spec.learner_params)
    assert (ROOT / "tasks" / "tuning" / "README.md").is_file() and (RESULTS / "README.md").is_file()


def test_a_sweep_pins_other_parameters_only_at_their_defaults(registry):
    """A value fixed in a sweep's top-level params is today's default: the sweep ran on the
    defaults it says it ran on (if a pinned default moves, the sweep is rerun)."""
    for path in sorted(TUNING.glob("*.toml")):
        data = tomllib.loads(path.read_text(encoding="utf-8"))
        learner = registry.entry("learners", data["learner"]).obj
        defaults = {p.name: p.default for p in learner.parameters}
        assert {k: defaults[k] for k in data.get("params", {})} == data.get("params", {}), path.name
