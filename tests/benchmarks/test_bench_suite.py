"""Wall time of the whole chapter-3 comparison, `poleharness bench tasks/training` (5 seeds per
configuration), on this machine. One round: it runs every suite from scratch into a fresh folder
with one worker per core. Reported, never asserted; the assertions check that every job ran
within its flop budget."""

from __future__ import annotations

import csv
from pathlib import Path

from poleharness.bench.runner import bench
from poleharness.bench.suite import discover, load
from poleharness.registry.manager import Registry

SUITES = Path(__file__).parent.parent.parent / "tasks" / "training"


def test_bench_tasks_training(benchmark, tmp_path_factory):
    registry = Registry.load(strict=True)
    jobs = [job for path in discover(SUITES) for job in load(path)]

    def run():
        out = tmp_path_factory.mktemp("bench")
        return out, bench(jobs, registry, out, ["poleharness", "bench", str(SUITES)])

    out, result = benchmark.pedantic(run, rounds=1, iterations=1)
    rows = list(csv.DictReader(result.first_summary.open()))
    ran, reused = result.ran, result.reused
    assert len(rows) == len(jobs) and ran + reused <= len(jobs) and reused == 0 and not result.failures
    assert all(float(r["flops"]) <= float(r["max_flops"]) for r in rows)
    benchmark.extra_info.update(jobs=len(jobs), distinct_runs=ran)
