"""Steps per second of the `lqr` and `lorry` plants' compiled trials beside the `barto` plant's.

Not part of the default run. Run with

    ./run-tests benchmarks tests/benchmarks/test_model_based_speed.py

Both sides run table B.4's linear regulator u = k.s (k = (-19, -7, 1, 2)) from the same start,
one trial of 100,000 steps held upright (no collapse on either plant), in the compiled loops
the harness uses: `linear_trial` on `barto` (a survival plant without its own reward) and
`linear_goal_trial` on `lqr` (which also sums the plant's reward, minus eq 4.11's cost, and asks
the goal predicate every step). `lorry`: the same loop, `linear_goal_trial`, with zero gains
from (150, 0, 0, 0): the lorry backs straight (the kinematics' trigonometry is computed all the
same) at 0.2 a step and reaches the dock after about 745 steps; the trial is repeated to make
up 100,000 steps. The ratios lqr / barto and lorry / barto are in the terminal summary and
extra_info; no wall time is asserted.
"""

from __future__ import annotations

import math

import numpy as np

from poleharness.engine.trials import linear_goal_trial
from poleharness.plugins.plants.barto import Barto
from poleharness.plugins.plants.lorry import Lorry
from poleharness.plugins.plants.lqr import Lqr
from poleharness.regulator import linear_trial

GAINS = np.array([-19.0, -7.0, 1.0, 2.0])
START = (math.radians(1.0), 0.0, 0.0, 0.0)
STEPS = 100_000
CASE = "lqr"


def barto_trial(plant: Barto) -> int:
    steps, collapsed, _ = linear_trial(type(plant).step_one, plant.p, plant.bounds, GAINS, 0.0, 0.0, START, STEPS)
    assert not collapsed
    return steps


def lqr_trial(plant: Lqr) -> int:
    steps, collapsed, goal, ret = linear_goal_trial(type(plant).step_one, plant.goal_fn, plant.reward_fn, plant.p,
                                                    plant.bounds, GAINS, 0.0, START, STEPS)
    assert not collapsed and not goal and ret < 0
    return steps


def test_barto_linear_trial(benchmark, record_rate):
    plant = Barto()
    barto_trial(plant)  # compile
    assert benchmark.pedantic(barto_trial, args=(plant,), rounds=5, iterations=1) == STEPS
    record_rate(benchmark, CASE, "barto", STEPS, reference="barto")


def test_lqr_linear_goal_trial(benchmark, record_rate):
    plant = Lqr()
    lqr_trial(plant)
    assert benchmark.pedantic(lqr_trial, args=(plant,), rounds=5, iterations=1) == STEPS
    record_rate(benchmark, CASE, "lqr", STEPS, reference="barto")


LORRY_GAINS = np.zeros(4)
LORRY_START = (150.0, 0.0, 0.0, 0.0)


def lorry_trials(plant: Lorry) -> int:
    done = 0
    while done < STEPS:
        steps, collapsed, goal, _ = linear_goal_trial(type(plant).step_one, plant.goal_fn, plant.reward_fn, plant.p,
                                                      plant.bounds, LORRY_GAINS, 0.0, LORRY_START, STEPS - done)
        assert not collapsed and (goal or steps == STEPS - done)
        done += steps
    return done


def test_lorry_linear_goal_trial(benchmark, record_rate):
    plant = Lorry()
    lorry_trials(plant)
    assert benchmark.pedantic(lorry_trials, args=(plant,), rounds=5, iterations=1) == STEPS
    record_rate(benchmark, CASE, "lorry", STEPS, reference="barto")
