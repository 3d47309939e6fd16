#!/usr/bin/env python3
"""Measure the regression gate's error rates (the method: docs/gate-error-rates.md).

    .venv/bin/python scripts/gate-error-rates.py [--pool-seeds 250] [--jobs 2] [--pool-dir out/gate-pool]

1. The pool: every cell of the CI suite (tasks/ci) run on seeds 0..POOL_SEEDS-1 with this code
   (`poleharness bench --seeds`, resumable), its per-seed outcomes kept in results/gate/pool.csv.
   With --from-pool the runs are not redone: the rates are recomputed from that file.
2. False alarms: each of --null comparisons draws, for every cell, two disjoint sets of as many
   seeds as the CI suite runs from the pool (base and new), gives new the base's seed numbers, as
   unchanged code that alters last bits would give, and judges them with `compare`'s own tests
   (`control_tests`, `fails` at --pct). A draw without replacement from one pool is what a neutral
   change gives: runs of one code whose seeds share nothing.
3. Detection: each of --detect comparisons draws base and new as above and degrades new's
   outcomes: (a) every success turned into a failure; (b) every success's trial count doubled (a
   success later than the trial budget is a failure).
Every rate comes with its Wilson 95% interval over the comparisons. Writes results/gate/pool.csv,
results/gate/error-rates.json and the Markdown section docs/gate-error-rates.md.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import poleharness  # noqa: F401 (first: importing it pins the floating-point environment before numpy)

# isort: split
import numpy as np

from poleharness.analysis.compare import Side, control_tests, fails
from poleharness.bench.suite import discover, load
from poleharness.bench.summaries import read_summary
from poleharness.results import atomic_write, csv_text
from poleharness.stats import median_ratio, wilson_interval

ROOT = Path(__file__).resolve().parents[1]


@dataclass(frozen=True)
class Cell:
    """One cell of the CI suite: its name, seeds per CI run, trial budget, and the pool's outcomes."""

    name: str
    seeds: int
    max_trials: int
    pool: tuple[int | None, ...]


def suite_cells(suite: Path) -> dict[str, tuple[int, int]]:
    """Learner label -> (seeds the CI suite runs, trial budget); a label names one cell."""
    cells: dict[str, tuple[int, int]] = {}
    files: dict[str, str] = {}
    for path in discover(suite):
        for job in load(path):
            name = job.entry_label
            if files.setdefault(name, job.suite) != job.suite:
                sys.exit(f"label {name!r} names cells in {files[name]} and {job.suite}: give them labels of their own")
            cells[name] = (cells.get(name, (0, 0))[0] + 1, job.spec.budget.max_trials)
    return cells


def run_pool(suite: Path, seeds: int, folder: Path, jobs: int, pool_csv: Path) -> None:
    """Bench every cell on seeds 0..seeds-1 into `folder` and keep the outcomes in `pool_csv`."""
    subprocess.run([str(ROOT / "poleharness"), "bench", str(suite), "--seeds", str(seeds), "--out", str(folder),
                    "--jobs", str(jobs)], check=True)
    rows = sorted(read_summary(folder / "control-summary.csv"),
                  key=lambda r: (r["suite"], r["learner"], int(r["seed"])))
    atomic_write(pool_csv, csv_text(("cell", "seed", "trials_to_success"), (
        (r["learner"], r["seed"], r["trials_to_success"]) for r in rows)))


def read_pool(suite: Path, pool_csv: Path) -> list[Cell]:
    outcomes: dict[str, list[int | None]] = {}
    for row in read_summary(pool_csv):
        outcomes.setdefault(row["cell"], []).append(int(row["trials_to_success"]) if row["trials_to_success"] else None)
    return [Cell(name, seeds, max_trials, tuple(outcomes[name]))
            for name, (seeds, max_trials) in sorted(suite_cells(suite).items())]


def unchanged(t: int, _max_trials: int) -> int | None:
    return t


def failed(_t: int, _max_trials: int) -> int | None:
    return None


def doubled(t: int, max_trials: int) -> int | None:
    return 2 * t if 2 * t <= max_trials else None


#: The degradations of the detection runs: what a success becomes.
DEGRADATIONS: dict[str, tuple[str, Callable[[int, int], int | None]]] = {
    "none": ("unchanged code (false alarms)", unchanged),
    "failed": ("(a) every success turned into a failure", failed),
    "doubled": ("(b) every success's trial count doubled", doubled),
}


def simulate(cells: list[Cell], degradation: str, comparisons: int, pct: float, seed: int) -> dict:
    """`comparisons` comparisons of disjoint draws from each cell's pool, new degraded; counts of
    worse and failing verdicts per cell and of suites with any failing cell."""
    rng = np.random.default_rng(seed)
    change = DEGRADATIONS[degradation][1]
    worse = {c.name: 0 for c in cells}
    failing = {c.name: 0 for c in cells}
    suites_failing = 0
    for _ in range(comparisons):
        any_failing = False
        for c in cells:
            drawn = rng.permutation(len(c.pool))[: 2 * c.seeds]
            seeds = list(range(c.seeds))  # new relabelled with the base's seed numbers
            base = Side.control(seeds, [c.pool[i] for i in drawn[: c.seeds]], c.max_trials)
            new = Side.control(seeds, [None if c.pool[i] is None else change(c.pool[i], c.max_trials)
                                       for i in drawn[c.seeds:]], c.max_trials)
            said = control_tests(base, new).verdict
            worse[c.name] += said == "worse"
            fail = fails(said, median_ratio(new.median, base.median), base, new, pct)
            failing[c.name] += fail
            any_failing |= fail
        suites_failing += any_failing

    def rate(count: int) -> dict:
        low, high = wilson_interval(count, comparisons)
        return {"count": count, "rate": count / comparisons, "wilson95": [low, high]}

    return {"what": DEGRADATIONS[degradation][0], "comparisons": comparisons,
            "cells": {name: {"worse": rate(worse[name]), "failing": rate(failing[name])} for name in worse},
            "suite_failing": rate(suites_failing)}


def _pct(r: dict) -> str:
    low, high = r["wilson95"]
    return f"{100 * r['rate']:.1f}% [{100 * low:.1f}, {100 * high:.1f}]"


def markdown(cells: list[Cell], results: dict, pct: float) -> str:
    """The README section: method, pool and the measured rates."""
    pool = ", ".join(f"`{c.name}` {sum(t is not None for t in c.pool)}/{len(c.pool)} successes, median "
                     f"{np.median([t if t is not None else c.max_trials + 1 for t in c.pool]):g} of {c.max_trials} "
                     f"trials" for c in cells)
    seeds = ", ".join(f"{c.seeds}" for c in cells)
    null = results["none"]
    lines = [
        "## The regression gate's error rates",
        "",
        "`compare` calls a control cell *worse* when a one-sided Fisher exact test on its success counts or a "
        "one-sided log-rank test on its trials to success (censored at the trial budget) gives p < 0.025, "
        f"unpaired; the CI gate (`scripts/ci-gate`, `--fail-worse {pct:g}`) fails a worse cell whose median "
        f"ratio exceeds {1 + pct / 100:g} or whose success rate fell by more than {pct:g} points. Measured by "
        "`scripts/gate-error-rates.py` (its output in `results/gate/`) on the CI suite `tasks/ci/` at its "
        f"seed counts ({seeds} seeds a cell), from one pool of real runs of every cell on seeds "
        f"0-{len(cells[0].pool) - 1} ({pool}). Each comparison draws base and new as disjoint sets of "
        "seeds from the pool, new relabelled with the base's seed numbers (what unchanged code that alters "
        "last bits gives); the detection runs then degrade new. Rates with Wilson 95% intervals.",
        "",
        f"| comparisons | cell | worse | fails the gate (--fail-worse {pct:g}) |",
        "|---|---|---|---|",
    ]
    for key in DEGRADATIONS:
        r = results[key]
        for name, counts in r["cells"].items():
            lines.append(f"| {r['what']}, {r['comparisons']} | `{name}` | {_pct(counts['worse'])} | "
                         f"{_pct(counts['failing'])} |")
        lines.append(f"| {r['what']}, {r['comparisons']} | the whole suite (any cell) | | "
                     f"{_pct(r['suite_failing'])} |")
    worst = max(max(c["worse"]["rate"] for c in null["cells"].values()), null["suite_failing"]["rate"])
    lines += ["", f"The false-alarm rate is at most {100 * worst:.1f}% a cell and for the suite "
                  f"(target: at most 5%)."]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--suite", type=Path, default=ROOT / "tasks" / "ci")
    parser.add_argument("--pool-seeds", type=int, default=250)
    parser.add_argument("--pool-dir", type=Path, default=ROOT / "out" / "gate-pool")
    parser.add_argument("--from-pool", action="store_true", help="reuse results/gate/pool.csv, run nothing")
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--null", type=int, default=1000, help="false-alarm comparisons")
    parser.add_argument("--detect", type=int, default=1000, help="comparisons per degradation")
    parser.add_argument("--pct", type=float, default=10.0, help="the gate's --fail-worse")
    parser.add_argument("--out", type=Path, default=ROOT / "results" / "gate")
    parser.add_argument("--doc", type=Path, default=ROOT / "docs" / "gate-error-rates.md")
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    pool_csv = args.out / "pool.csv"
    if not args.from_pool:
        run_pool(args.suite, args.pool_seeds, args.pool_dir, args.jobs, pool_csv)
    cells = read_pool(args.suite, pool_csv)
    results = {key: simulate(cells, key, args.null if key == "none" else args.detect, args.pct, seed)
               for seed, key in enumerate(DEGRADATIONS)}
    atomic_write(args.out / "error-rates.json", json.dumps(
        {"suite": str(args.suite.relative_to(ROOT)) if args.suite.is_relative_to(ROOT) else str(args.suite),
         "pct": args.pct, "cells": {c.name: {"seeds": c.seeds, "max_trials": c.max_trials, "pool": len(c.pool)}
                                    for c in cells}, "results": results}, indent=2) + "\n")
    atomic_write(args.doc, markdown(cells, results, args.pct))
    print(args.doc.read_text())
    return 0


if __name__ == "__main__":
    sys.exit(main())
