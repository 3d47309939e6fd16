"""Speed of the simulated rig's trial cycle with learning, against real time.

Not part of the default run (pyproject ignores tests/benchmarks). Run with

    ./run-tests benchmarks tests/benchmarks/test_rig_cycle_speed.py -s

Case `rig-cycle`: a whole harness run (`execute`) of `ase-ace` with table D.3's `864` decoder and
the bang-bang torque of section 5.2.1 (0.08 N m) on `rig` from its default start, the trial
cycle of section 5.3.1 (hang, kick, swing, catch, the learner, park, pause; every imperfection on
at its defaults), for `SAMPLES` learner samples (`max_samples`). The rate is the rig's simulated
seconds (every phase, `rig_s`) per wall second, reported as a multiple of real time; the
learner's seconds (`learning_s`) per wall second beside it. The target: at least 1000x.
The process's CPU seconds are reported too (a shared machine's load shows as wall > CPU); the
first run, which compiles, is outside the timing.
"""

from __future__ import annotations

import time

import pytest

from poleharness.budget import Budget
from poleharness.engine.run import execute
from poleharness.engine.setup import RunSpec
from poleharness.registry.manager import Registry

SAMPLES = 20_000  # learner samples a round (400 s of learning; several thousand s of rig time)
PARAMS = {"decoder": "864", "force": 0.08}


@pytest.fixture(scope="module")
def registry() -> Registry:
    return Registry.load(strict=False, warn=lambda m: None)


def cycle_run(registry: Registry, samples: int, seed: int = 0) -> dict:
    spec = RunSpec("rig", "ase-ace", Budget(max_trials=100_000, max_steps=100_000, max_samples=samples), seed=seed,
                   learner_params=PARAMS)
    return execute(spec, registry, ["benchmark"])


def test_rig_cycle_with_learning_against_real_time(benchmark, registry):
    cycle_run(registry, 200)  # compiled outside the timing
    cpu: list[float] = []
    docs: list[dict] = []

    def timed(seed: int) -> None:
        start = time.process_time()
        docs.append(cycle_run(registry, SAMPLES, seed))
        cpu.append(time.process_time() - start)

    seeds = iter(range(100))
    benchmark.pedantic(lambda: timed(next(seeds)), rounds=3, iterations=1)
    rig_s = [d["metrics"]["rig_s"] for d in docs]
    learning_s = [d["metrics"]["learning_s"] for d in docs]
    wall = [d["metrics"]["wall_s"] for d in docs]
    assert all(d["stop_reason"] == "samples" and d["metrics"]["total_steps"] == SAMPLES for d in docs)
    times_real = [r / w for r, w in zip(rig_s, wall, strict=True)]
    times_cpu = [r / c for r, c in zip(rig_s, cpu, strict=True)]
    benchmark.extra_info.update({
        "case": "rig-cycle", "learner_samples": SAMPLES, "rig_s": rig_s, "learning_s": learning_s, "wall_s": wall,
        "cpu_s": cpu, "trials": [d["metrics"]["trials"] for d in docs],
        "times_real_time_wall": times_real, "times_real_time_cpu": times_cpu,
        "learning_times_real_time_wall": [s / w for s, w in zip(learning_s, wall, strict=True)],
    })
    for d, c, x, y in zip(docs, cpu, times_real, times_cpu, strict=True):
        m = d["metrics"]
        print(f"\nseed {d['seed']}: {m['trials']} trials, {m['learning_s']:.0f} s learning, {m['rig_s']:.0f} s of rig "
              f"time in {m['wall_s']:.2f} s wall ({c:.2f} s CPU): {x:,.0f} x real time by wall, {y:,.0f} x by CPU "
              f"(target 1000 x)")
