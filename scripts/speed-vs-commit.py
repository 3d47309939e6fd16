#!/usr/bin/env python3
"""Speed of every compiled kernel family against an older commit's, through the CLI both share.

    .venv/bin/python scripts/speed-vs-commit.py OLD_POLEHARNESS [NEW_POLEHARNESS] [--rounds 3]

OLD_POLEHARNESS and NEW_POLEHARNESS are the `poleharness` console scripts of two checkouts (each
in its own virtual environment with the same packages, e.g. `git worktree add /tmp/old REV`,
then `python -m venv /tmp/old/.venv && /tmp/old/.venv/bin/pip install -c constraints.txt -e
/tmp/old`); NEW defaults to this checkout's. Each workload below is a `run` or `train` that
spends its time in one compiled kernel (a learner's trial kernel, the regulator's compiled trial,
the predictor's search, the network library's gradients); the two versions run it in turn, round
after round, so the machine's load falls on both alike, and the script prints each one's best
marginal rate and new/old: the work (steps; trials for the predictors, whose cost is each
trial's training and search; flops for training) of the workload less that of
the same workload at a quarter of its budget (its last argument), over the difference of the two
runs' own `wall_s`, so that what a run costs once (loading numba's cache, building the learner)
cancels and the rate is the kernel's. A workload whose two versions did different work (other
steps or flops) is marked: its rates are then not comparable. Only learners and tasks that
existed at the older commit can be compared.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CONTROL = ["run", "--plant", "barto", "--seed", "0", "--keep-going"]
WORKLOADS: dict[str, list[str]] = {  # name -> CLI arguments (the budget last); kernel family in the name
    "plant+ase-ace (boxes)": [*CONTROL, "--learner", "ase-ace", "--max-trials", "200"],
    "q-boxes (boxes)": [*CONTROL, "--learner", "q-boxes", "--max-trials", "600"],
    "watkins-q (boxes)": [*CONTROL, "--learner", "watkins-q", "--max-trials", "600"],
    "random-boxes (boxes)": [*CONTROL, "--learner", "random-boxes", "--max-trials", "3000"],
    "linear (regulator)": [*CONTROL, "--learner", "linear", "--max-trials", "400"],
    "random-search (regulator)": [*CONTROL, "--learner", "random-search", "--max-trials", "300"],
    "predictor (search)": [*CONTROL, "--learner", "predictor", "--max-trials", "60"],
    "predictor-eb (search)": [*CONTROL, "--learner", "predictor-eb", "--max-trials", "60"],
    "train sin scg (network)": ["train", "--task", "sin", "--optimizer", "scg", "--max-flops", "3e8"],
    "train xor qp (network)": ["train", "--task", "xor", "--optimizer", "qp", "--max-flops", "3e8"],
}


def measure(command: str, args: list[str], out: Path) -> tuple[float, float]:
    """(work, wall_s) of one run: flops for `train`, trials for the predictors (whose cost is the
    search and the training of each trial, not its steps), steps otherwise."""
    done = subprocess.run([command, *args, "--out", str(out), "--json"], capture_output=True, text=True, check=True)
    metrics = json.loads(done.stdout)["metrics"]
    unit = "flops" if args[0] == "train" else "trials" if "predictor" in " ".join(args) else "total_steps"
    return metrics[unit], metrics["wall_s"]


def marginal(command: str, args: list[str], out: Path) -> tuple[float, float]:
    """(marginal work per second, work) of `args` against `args` at a quarter of its budget."""
    quarter = [*args[:-1], f"{float(args[-1]) / 4:g}" if "e" in args[-1] else str(int(args[-1]) // 4)]
    work, wall = measure(command, args, out)
    small_work, small_wall = measure(command, quarter, out)
    return (work - small_work) / (wall - small_wall), work


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("old", help="the older checkout's poleharness console script")
    parser.add_argument("new", nargs="?", default=str(ROOT / ".venv" / "bin" / "poleharness"))
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--only", action="append", help="the workloads whose names contain this (repeatable)")
    args = parser.parse_args(argv)
    print(f"{'workload':<28} {'old /s':>12} {'new /s':>12} {'new/old':>8}  work")
    with tempfile.TemporaryDirectory(prefix="speed-vs-commit-") as tmp:
        for name, cli in WORKLOADS.items():
            if args.only and not any(part in name for part in args.only):
                continue
            best = {"old": 0.0, "new": 0.0}
            work = {}
            for side in ("old", "new"):  # compile (or load numba's cache) outside the timing
                marginal(getattr(args, side), cli, Path(tmp) / side)
            for _ in range(args.rounds):
                for side in ("old", "new"):
                    rate, work[side] = marginal(getattr(args, side), cli, Path(tmp) / side)
                    best[side] = max(best[side], rate)
            same = "same" if work["old"] == work["new"] else f"DIFFERENT ({work['old']:,} vs {work['new']:,})"
            print(f"{name:<28} {best['old']:>12,.0f} {best['new']:>12,.0f} {best['new'] / best['old']:>8.2f}  {same}",
                  flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
