"""The real-time rig link under a learning learner: decision latency and deadline misses.

Not part of the default run (pyproject ignores tests/benchmarks). Run with

    ./run-tests benchmarks tests/benchmarks/test_rig_link.py -s

A loopback session (127.0.0.1) of `POLEHARNESS_LINK_SECONDS` seconds (60 by default; e.g. 2 for
a smoke test) at 50 Hz: `poleharness rig serve` in its own process, in real time, and a run of
`ase-ace` on the `rig-link` plant through the harness (`poleharness.engine.run.execute`, as
`poleharness run` drives it): the rig's bang-bang torque of +-0.08 N m (section 5.2.1) over the
864-box decoder of table D.3, learning within each 20 ms period (section 5.3.1), the learner
warmed up before the first trial; trials until the session's time is up (the wall budget,
checked between trials). From the run's `link` record: the client's decision latency (a sample's
arrival to its torque: the learner's learn and act and the harness between) p50, p99 and max,
the deadline misses (target: none) and the other faults, each of which aborts its trial (the
session goes on in the next). Printed and in extra_info. Taken on a machine shared with other
work, these figures are noisy: measure again alone.
"""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from poleharness.budget import Budget
from poleharness.engine.run import execute
from poleharness.engine.setup import RunSpec
from poleharness.registry.manager import Registry
from poleharness.results import validate

SECONDS = float(os.environ.get("POLEHARNESS_LINK_SECONDS", "60"))
RATE = 50  # samples per second on the rig (section 5.2.1)
FAULTS = ("deadline_misses", "late_samples", "missing_samples", "garbled_lines", "rig_parked", "link_losses")


@pytest.fixture(scope="module")
def registry() -> Registry:
    return Registry.load(strict=False, warn=lambda m: None)


@pytest.fixture
def rig_address():
    """`poleharness rig serve` on a free port of 127.0.0.1, in real time, for one controller."""
    server = subprocess.Popen([sys.executable, "-m", "poleharness", "rig", "serve", "--port", "0", "--connections",
                               "1"], stderr=subprocess.PIPE, text=True)
    try:
        banner = server.stderr.readline()
        yield banner.split(" on ")[1].split(" ")[0]
    finally:
        server.wait(timeout=10)


def test_loopback_session_latency_with_ase_ace_learning(benchmark, registry, rig_address):
    assert SECONDS > 0, "POLEHARNESS_LINK_SECONDS must be positive"
    spec = RunSpec("rig-link", "ase-ace", Budget(max_trials=10**6, max_steps=int(SECONDS * RATE), max_wall_s=SECONDS),
                   start="upright", plant_params={"address": rig_address},
                   learner_params={"decoder": "864", "force": 0.08})
    document = benchmark.pedantic(execute, args=(spec, registry, ["benchmark"]), rounds=1, iterations=1)
    validate(document)
    link, metrics, tried = document["link"], document["metrics"], document["trials"]
    ended = {kind: sum(t["ended"] == kind for t in tried) for kind in ("collapse", "aborted", "max_steps")}
    lat = link["latency_ms"]
    faults = {k: link[k] for k in FAULTS}
    benchmark.extra_info.update({"seconds": SECONDS, "samples": link["samples"],
                                 "learner_steps": metrics["total_steps"], "trials": metrics["trials"], **ended,
                                 **faults, **{f"latency_{k}_ms": v for k, v in lat.items()}})
    print(f"\n{SECONDS:g} s loopback session at {RATE} Hz, ase-ace (864 boxes, +-0.08 N m) learning: "
          f"{metrics['total_steps']} learner steps in {metrics['trials']} trials {ended}, best "
          f"{metrics['best_duration_s']:.2f} s; decision latency p50 {lat['p50']:.3f} ms, p99 {lat['p99']:.3f} ms, "
          f"max {lat['max']:.3f} ms; faults {faults}")
    assert document["stop_reason"] in ("wall", "success") and ended["collapse"] > 0
    assert link["samples"] >= metrics["total_steps"]
