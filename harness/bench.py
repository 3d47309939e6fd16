"""`poleharness bench`: run every job of the suite files, resumably, and summarise.

Each run is written to `OUT/runs/` under a name holding its run id (a hash of what defines it);
a run whose valid result is already there is not redone, so an interrupted bench continues
where it stopped and suites that share runs share their results. `OUT/summary.csv` has one row
per training job (suite, task, network variant, optimizer label, seed and the metrics), and
`OUT/control-summary.csv` one row per control job (suite, plant, learner label, seed, metrics).
"""

from __future__ import annotations

import multiprocessing
import os
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from poleharness.errors import HarnessError
from poleharness.registry import Registry
from poleharness.results import atomic_write, csv_text, read, restore_nonfinite, run_stem, write_run
from poleharness.suite import Job
from poleharness.run import execute, setup, spec_id
from poleharness.run import identity as run_identity
from poleharness.train import TrainSpec, identity, prepare, run_id, train

CONTROL_HEADER = ("suite", "plant", "learner", "learner_name", "seed", "trials", "trials_to_success",
                  "best_duration_s", "total_steps", "flops", "wall_s", "stop_reason", "run_id", "file")
SUMMARY_HEADER = ("suite", "task", "variant", "optimizer", "optimizer_name", "seed", "final_error", "objective",
                  "flops", "max_flops", "iterations", "f", "grad", "f_and_grad", "hvp", "wall_s", "cpu_s",
                  "stop_reason", "run_id", "file")

_worker_registry: Registry | None = None


@dataclass(frozen=True)
class Planned:
    job: Job
    run_id: str
    path: Path


def plan(jobs: list[Job], registry: Registry, out: Path) -> list[Planned]:
    """Check every job (names, parameters, budgets) and name its result file, before any work."""
    planned = []
    for job in jobs:
        if isinstance(job.spec, TrainSpec):
            task, optimizer, net, objective, budget = prepare(job.spec, registry)
            rid = run_id(identity(job.spec, task, optimizer, net, objective, budget))
            names = {"task": {"name": job.spec.task}, "optimizer": {"name": job.spec.optimizer}}
        else:
            rid = spec_id(run_identity(setup(job.spec, registry)))
            names = {"plant": {"name": job.spec.plant}, "learner": {"name": job.spec.learner}}
        stem = run_stem({**names, "seed": job.spec.seed, "run_id": rid})
        planned.append(Planned(job, rid, out / "runs" / f"{stem}.json"))
    return planned


def _done(p: Planned) -> dict[str, Any] | None:
    if not p.path.exists():
        return None
    try:
        document = restore_nonfinite(read(p.path, require_digest=True))
    except HarnessError:
        return None  # a damaged, edited or digest-less result is redone
    return document if document.get("run_id") == p.run_id else None


def _run(job: Job, registry: Registry, command: list[str]) -> dict[str, Any]:
    if isinstance(job.spec, TrainSpec):
        return train(job.spec, registry, command)
    return execute(job.spec, registry, command)


def _work(args: tuple[Job, list[str]]) -> dict[str, Any]:
    job, command = args
    assert _worker_registry is not None
    return _run(job, _worker_registry, command)


def _init(strict: bool, disabled: tuple[str, ...]) -> None:
    global _worker_registry
    _worker_registry = Registry.load(strict=strict, warn=lambda _m: None, disable=disabled)


def bench(
    jobs: list[Job], registry: Registry, out: Path, command: list[str], workers: int | None = None,
    on_done: Callable[[Planned, dict[str, Any], bool], None] | None = None,
) -> tuple[Path, int, int]:
    """Run the jobs not yet done; returns (summary path, runs done now, runs reused)."""
    planned = plan(jobs, registry, out)
    (out / "runs").mkdir(parents=True, exist_ok=True)
    results: dict[str, dict[str, Any]] = {}
    todo: dict[str, Planned] = {}
    for p in planned:
        if p.run_id in results or p.run_id in todo:
            continue
        document = _done(p)
        if document is not None:
            results[p.run_id] = document
            if on_done:
                on_done(p, document, True)
        else:
            todo[p.run_id] = p
    reused = len(results)
    unique = list(todo.values())
    workers = max(1, min(workers or os.cpu_count() or 1, len(unique) or 1))
    if workers == 1:
        outputs = (_run(p.job, registry, command) for p in unique)
        pool = None
    else:
        context = multiprocessing.get_context("spawn")  # fork is unsafe once OpenMP threads exist
        pool = ProcessPoolExecutor(workers, mp_context=context, initializer=_init, initargs=(registry.strict, registry.disabled))
        outputs = pool.map(_work, [(p.job, command) for p in unique])
    try:
        for p, document in zip(unique, outputs):
            write_run(document, out / "runs")
            results[p.run_id] = document
            if on_done:
                on_done(p, document, False)
    finally:
        if pool is not None:
            pool.shutdown(cancel_futures=True)
    summary = _write_summary(out, planned, results)
    return summary, len(unique), reused


def _write_summary(out: Path, planned: list[Planned], results: dict[str, dict[str, Any]]) -> Path:
    """summary.csv for the training jobs, control-summary.csv for the control jobs; returns the
    first written."""
    training, control = [], []
    for p in planned:
        d = results[p.run_id]
        m = d["metrics"]
        file = str(p.path.relative_to(out))
        if isinstance(p.job.spec, TrainSpec):
            e = d["evaluations"]
            training.append((p.job.suite, p.job.spec.task, p.job.variant, p.job.optimizer_label, p.job.spec.optimizer,
                             p.job.spec.seed, repr(m["final_error"]), repr(m["objective"]), m["flops"],
                             d["budget"]["max_flops"], d["iterations"], e["f"], e["grad"], e["f_and_grad"], e["hvp"],
                             f"{m['wall_s']:.6f}", f"{m['cpu_s']:.6f}", d["stop_reason"], p.run_id, file))
        else:
            control.append((p.job.suite, p.job.spec.plant, p.job.optimizer_label, p.job.spec.learner, p.job.spec.seed,
                            m["trials"], "" if m["trials_to_success"] is None else m["trials_to_success"],
                            repr(m["best_duration_s"]), m["total_steps"], m["flops"], f"{m['wall_s']:.6f}",
                            d["stop_reason"], p.run_id, file))
    written = []
    if training:
        written.append(atomic_write(out / "summary.csv", csv_text(SUMMARY_HEADER, training)))
    if control:
        written.append(atomic_write(out / "control-summary.csv", csv_text(CONTROL_HEADER, control)))
    return written[0]
