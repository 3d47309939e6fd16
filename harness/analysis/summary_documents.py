"""Result documents rebuilt from bench's summary CSVs alone (bench's summary.csv and
control-summary.csv, or a shipped `*-summary.csv`): each row's labels resolved through its suite
file and the entries' declared parameters, as the run resolved them, so that the tables and the
leaderboard can be made from the shipped summaries without the runs' documents."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from poleharness.bench.summaries import read_summary
from poleharness.errors import HarnessError
from poleharness.learner import default_start


def _suite_jobs(suites: Path | None, suite: str, cache: dict) -> list | None:
    """The jobs of suite file `suites/<suite>.toml` (found anywhere below `suites`), or None."""
    if suites is None:
        return None
    if suite not in cache:
        from poleharness.bench.suite import load

        found = sorted(suites.rglob(f"{suite}.toml")) if suites.is_dir() else []
        cache[suite] = load(found[0]) if found else None
    return cache[suite]


def control_documents_from_summary(path: Path, suites: Path | None = None, registry=None,
                                   plant: str | None = None) -> list[dict]:
    """The control runs of a control summary CSV as control_table takes them (bench's
    control-summary.csv or a shipped `*-summary.csv`; the result documents are not needed).

    A summary row holds the learner's label, not its parameters: they are resolved from the
    row's suite file (`<suite>.toml` below `suites`, e.g. the repository's tasks/) with the
    learner's declared parameters, as the run did, so the table matches the one built from the
    documents; without it a configuration is named by its label. A row's `preset` column, if
    any, is its preset. `plant` names the plant of a summary without a plant column."""
    cache: dict = {}
    documents = []
    seen: set[str] = set()
    for row in read_summary(path, kind="control"):
        if row.get("run_id") and row["run_id"] in seen:  # one run, listed by several suites
            continue
        seen.add(row.get("run_id", ""))
        name = row.get("learner_name") or row["learner"]
        params, preset = None, row.get("preset") or None
        jobs = _suite_jobs(suites, row.get("suite", ""), cache)
        setting: dict[str, Any] = {}
        if jobs is not None:
            spec = _labelled_spec(jobs, row, registry, path, cache)
            preset = preset or spec.preset
            params = _resolved(registry, "learners", spec.learner, dict(spec.learner_params), preset)
            setting = _setting(registry, spec)
        if not (row.get("plant") or plant):
            raise HarnessError(f"{path}: no plant column; say which plant its runs are of")
        documents.append({
            "plant": {"name": row.get("plant") or plant, **setting.pop("plant_params", {})},
            **setting, "learner": {"name": name, "params": params}, "run_id": row.get("run_id") or None,
            "label": row["learner"], "preset": preset, "seed": int(row["seed"]),
            "metrics": {"trials": int(row["trials"]),
                        "trials_to_success": int(row["trials_to_success"]) if row["trials_to_success"] else None,
                        "best_duration_s": float(row["best_duration_s"]), "total_steps": int(row["total_steps"]),
                        "flops": int(row["flops"])},
        })
    return documents


def _labelled_spec(jobs: list, row: dict[str, str], registry, path: Path, cache: dict):
    """The spec of the suite job a control summary row is of: the one its label names, or, where
    several configurations share the label (sec5.4.2-identical-weights: one learner on 30 rigs),
    the one of the row's seed whose run id is the row's (the run ids made once, in `cache`)."""
    specs = [j.spec for j in jobs if j.entry_label == row["learner"]]
    if not specs:
        raise HarnessError(f"{path}: suite {row.get('suite')!r} has no learner labelled {row['learner']!r}")
    if len(specs) == 1 or all(s == specs[0] or s.seed != specs[0].seed for s in specs):
        return specs[0]  # one configuration under this label (its seeds resolve alike)
    from poleharness.bench.plan import checked
    from poleharness.engine.envelope import CONTROL_KEYS, run_id
    from poleharness.engine.setup import identity

    key = ("run ids", row.get("suite"), row["learner"], int(row["seed"]))
    if key not in cache:
        cache[key] = {run_id(identity(checked(s, registry)), CONTROL_KEYS): s for s in specs if s.seed == key[3]}
    if row["run_id"] in cache[key]:
        return cache[key][row["run_id"]]
    raise HarnessError(f"{path}: no job of suite {row.get('suite')!r} labelled {row['learner']!r} has run id "
                       f"{row['run_id']}")


def _setting(registry, spec) -> dict[str, Any]:
    """What a summary row's suite job says of its run beyond the learner: the plant's resolved
    parameters, the start state (the learner's default resolved as `run.setup` does) and the
    budget, as a run document records them."""
    plant_cls, learner_cls = registry.get("plants", spec.plant), registry.get("learners", spec.learner)
    start = default_start(learner_cls, plant_cls) if spec.start is None else spec.start
    return {"plant_params": {"params": _resolved(registry, "plants", spec.plant, dict(spec.plant_params))},
            "start": {"name": start}, "budget": {**spec.budget.to_dict(), "stop_on_success": spec.stop_on_success}}


def _resolved(registry, kind: str, name: str, overrides: dict, preset: str | None = None) -> dict:
    """An entry's parameters as a run of it resolves them: its defaults, its preset's values
    (`poleharness.preset.apply`, as the run's set-up applies them), then `overrides`."""
    from poleharness import preset as presets
    from poleharness.params import resolve

    cls = registry.get(kind, name)
    return dict(resolve(cls.parameters, presets.apply(cls, preset, overrides, kind[:-1]), f"{kind[:-1]} {name!r}"))


def training_documents_from_summary(path: Path, suites: Path, registry) -> list[dict]:
    """The training runs of a summary.csv as training_panels takes them (the result documents are
    not needed): one per run id (a run several suites share is one run). A row names its suite's
    network variant and optimizer by label; the network (n_in-n_hidden-n_out, activation,
    connectivity) and the optimizer's resolved parameters come from the row's suite file
    (`<suite>.toml` below `suites`) and the task and optimizer entries, as the run resolved them."""
    cache: dict = {}
    tasks: dict[tuple[str, str], Any] = {}
    specs: dict[str, dict[tuple[str, str, str], Any]] = {}  # per suite: (variant, label, task) -> its first spec
    resolved: dict[tuple[str, str], dict] = {}  # an optimizer's resolved parameters, by its overrides
    documents, seen = [], set()
    for row in read_summary(path, kind="training"):
        if row["run_id"] in seen:
            continue
        seen.add(row["run_id"])
        if row["suite"] not in specs:
            jobs = _suite_jobs(suites, row["suite"], cache)
            if jobs is None:
                raise HarnessError(f"{path}: no task file {row['suite']}.toml below {suites} for its rows")
            specs[row["suite"]] = {}
            for j in jobs:
                specs[row["suite"]].setdefault((j.variant, j.entry_label, j.spec.task), j.spec)
        spec = specs[row["suite"]].get((row["variant"], row["optimizer"], row["task"]))
        if spec is None:
            raise HarnessError(f"{path}: suite {row['suite']!r} has no {row['task']} / {row['variant']} / "
                               f"{row['optimizer']} job")
        key = (spec.task, repr(sorted(spec.task_params.items())))
        if key not in tasks:
            tasks[key] = registry.get("tasks", spec.task)(**spec.task_params)
        task = tasks[key]
        network = {"n_in": task.n_in, "n_hidden": spec.hidden, "n_out": task.n_out, "activation": spec.activation,
                   "connectivity": spec.connectivity or task.default_connectivity}
        documents.append({
            "run_id": row["run_id"], "seed": int(row["seed"]), "task": {"name": spec.task}, "network": network,
            "budget": {"max_flops": float(row["max_flops"])},
            "optimizer": {"name": spec.optimizer, "params": dict(resolved.setdefault(
                (spec.optimizer, repr(sorted(spec.optimizer_params.items()))),
                _resolved(registry, "optimizers", spec.optimizer, dict(spec.optimizer_params))))},
            "metrics": {"final_error": float_or_nan(row["final_error"]), "flops": int(row["flops"])},
        })
    return documents


def float_or_nan(text: str) -> float:
    """A summary cell as a float: NaN where it is not a number (an empty cell)."""
    try:
        return float(text)
    except ValueError:
        return math.nan
