#!/usr/bin/env python
"""Learning steps per second of `ase-ace` at several commits, side by side in one process.

    .venv/bin/python scripts/ase-ace-speed-history.py [--rev REV ...] [--rounds N] [--seeds N] [--trials N]

Each REV's `ase_ace.py` (`git show REV:PATH`, PATH `harness/plugins/learners/ase_ace.py`, or
`plugins/learners/ase_ace.py` before the built-in plugins moved into harness/; `WORKTREE` is the
file as it stands) is written into a temporary folder and imported as a module of its own
beside today's harness (the decoder, the plant, the boxes base class and the rest are today's), so
only the learner's own compiled code differs between the columns. Each version runs the same
work: 162 boxes (`barto162`) on `barto`, from the `barto` start, for each of `--seeds` seeds
(generator `default_rng(seed)`) `--trials` trials of at most 100,000 steps through the learner's
compiled trial kernel, as the harness calls it. The versions are timed in turn, round after
round (`--rounds`), so that the machine's load falls on all of them alike; the script prints each
version's best and median rate in million learning steps per second and whether every version
gave the same trials and the same final weights as the first.

The default revisions (DEFAULT_REVS) are the commit before the one that gave `ase-ace` the rig's
options of chapter 5 ("ase-ace: the rig's options of chapter 5"), that commit, and the working
tree. Exits 1 when the trials differ. Timing is honest only as ratios within one run: on a loaded
machine the absolute rates move together.
"""

from __future__ import annotations

import argparse
import importlib.util
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
MODULE = "harness/plugins/learners/ase_ace.py"
OLD_MODULE = "plugins/learners/ase_ace.py"  # its path before the move into harness/
DEFAULT_REVS = ("b32c47e~1", "b32c47e", "WORKTREE")
MAX_STEPS = 100_000


def source(rev: str) -> str:
    if rev == "WORKTREE":
        return (ROOT / MODULE).read_text()
    for path in (MODULE, OLD_MODULE):
        shown = subprocess.run(["git", "-C", str(ROOT), "show", f"{rev}:{path}"], capture_output=True, text=True)
        if shown.returncode == 0:
            return shown.stdout
    raise SystemExit(f"ase-ace-speed-history: {rev} has neither {MODULE} nor {OLD_MODULE}")


def load(rev: str, folder: Path, index: int):
    """The module of `rev` under a name of its own (numba caches it beside the temporary file)."""
    name = f"ase_ace_v{index}"
    path = folder / f"{name}.py"
    path.write_text(source(rev))
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module


def run(module, registry, seeds: int, trials: int):
    """The work of one round: (learning steps, per-seed trial lengths, per-seed final (w, v))."""
    from poleharness.budget import FlopCounter
    from poleharness.plugins.plants.barto import Barto

    total, lengths, weights = 0, [], []
    start = np.zeros(4)  # the barto start
    for seed in range(seeds):
        plant = Barto()
        ase = module.AseAce(plant, np.random.default_rng(seed), FlopCounter(), registry, decoder="barto162")
        kernel = ase.trial_kernel(plant)
        got = []
        for _ in range(trials):
            steps, _ = kernel.run(start, MAX_STEPS)
            got.append(steps)
            total += steps
        lengths.append(got)
        weights.append((ase.w.copy(), ase.v.copy()))
    return total, lengths, weights


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--rev", action="append", help="a revision (repeatable; WORKTREE = the file as it stands)")
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--trials", type=int, default=100)
    args = parser.parse_args(argv)
    revs = tuple(args.rev or DEFAULT_REVS)

    from poleharness.registry.manager import Registry

    registry = Registry.load(strict=False, warn=lambda m: None)
    with tempfile.TemporaryDirectory(prefix="ase-ace-speed-") as tmp:
        modules = [load(rev, Path(tmp), i) for i, rev in enumerate(revs)]
        results = []
        for module in modules:  # compile outside the timing, and keep what each gives
            results.append(run(module, registry, args.seeds, args.trials))
        rates: list[list[float]] = [[] for _ in revs]
        for _ in range(args.rounds):
            for i, module in enumerate(modules):
                t0 = time.perf_counter()
                steps, _, _ = run(module, registry, args.seeds, args.trials)
                rates[i].append(steps / (time.perf_counter() - t0))

    steps0, lengths0, weights0 = results[0]
    identical = True
    print(f"ase-ace, barto162 on barto from the barto start, {args.seeds} seeds x {args.trials} trials "
          f"({steps0:,} learning steps a round), {args.rounds} rounds, versions interleaved")
    print(f"{'revision':<14} {'best M/s':>9} {'median M/s':>11} {'vs ' + revs[0]:>16}  trials and weights")
    best0 = max(rates[0])
    for rev, r, (_steps, lengths, weights) in zip(revs, rates, results, strict=True):
        same = lengths == lengths0 and all(np.array_equal(w, w0) and np.array_equal(v, v0)
                                           for (w, v), (w0, v0) in zip(weights, weights0, strict=True))
        identical &= same
        print(f"{rev:<14} {max(r) / 1e6:>9.3f} {statistics.median(r) / 1e6:>11.3f} {max(r) / best0:>15.2f}x  "
              f"{'identical' if same else 'DIFFERENT'}")
    return 0 if identical else 1


if __name__ == "__main__":
    sys.exit(main())
