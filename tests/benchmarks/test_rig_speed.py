"""Speed of the simulated rig (the real-time link's latency: test_rig_link.py).

Not part of the default run (pyproject ignores tests/benchmarks). Run with

    ./run-tests benchmarks tests/benchmarks/test_rig_speed.py -s

(a) case `rig-step`: steps per second of table E.1's linear feedback in the compiled
    `linear_trial`, on `rig` (every imperfection on: 10 RK4 steps of eqs E.1-E.2 a sample, the
    friction table, noise, drift, ADC) beside `barto` (one Euler step of eqs B.23-B.24) with
    table B.4's gains; the ratio rig / barto.
(b) case `rig-learn`: learning steps per second of `ase-ace` (its compiled trial kernel, the
    bang-bang torque 0.08 N m of section 5.2.1, the 162-box decoder) on `rig`, and that rate over
    real time (50 samples/s): the target is at least 1000x faster than real time.
"""

from __future__ import annotations

import numpy as np
import pytest

from poleharness.budget import FlopCounter
from poleharness.plugins.learners.ase_ace import AseAce
from poleharness.plugins.plants.barto import Barto
from poleharness.plugins.rig.physics import TABLE_E1
from poleharness.plugins.rig.rig import Rig
from poleharness.registry.manager import Registry
from poleharness.regulator import linear_trial

RIG_STEPS, BARTO_STEPS, LEARN_STEPS = 30_000, 1_000_000, 100_000
REAL_TIME = 50.0  # samples per second on the rig


@pytest.fixture(scope="module")
def registry() -> Registry:
    return Registry.load(strict=False, warn=lambda m: None)


def hold(plant, gains, steps: int) -> int:
    done, collapsed, _ = linear_trial(type(plant).step_one, plant.p, plant.bounds, np.asarray(gains), 0.0, 0.0,
                                      (0.0, 0.0, 0.0, 0.0), steps)
    assert not collapsed
    return done


@pytest.mark.parametrize("side", ["barto", "rig"])
def test_step_speed_rig_beside_barto(benchmark, record_rate, side):
    plant, gains, steps = ((Rig(), TABLE_E1, RIG_STEPS) if side == "rig"
                           else (Barto(), (-19.0, -7.0, 1.0, 2.0), BARTO_STEPS))
    hold(plant, gains, 10)  # compiled outside the timing
    done = benchmark.pedantic(hold, args=(plant, gains, steps), rounds=5, iterations=1)
    assert done == steps
    record_rate(benchmark, "rig-step", side, steps, reference="barto")


def learn(ase: AseAce, total: int) -> int:
    run = ase.trial_kernel(ase.plant).run
    done = 0
    while done < total:
        steps, _ = run(np.zeros(4), total - done)
        done += steps
    return done


def test_rig_learning_steps_against_real_time(benchmark, registry, record_rate):
    def make():
        return AseAce(Rig(), np.random.default_rng(0), FlopCounter(), registry, force=0.08)
    learn(make(), 1000)
    benchmark.pedantic(learn, setup=lambda: ((make(), LEARN_STEPS), {}), rounds=5, iterations=1)
    rate = record_rate(benchmark, "rig-learn", "poleharness", LEARN_STEPS, reference="poleharness")
    if rate is not None:
        benchmark.extra_info["times_real_time"] = rate / REAL_TIME
        print(f"\nrig with ase-ace learning: {rate:,.0f} steps/s = {rate / REAL_TIME:,.0f} x real time (target 1000 x)")
