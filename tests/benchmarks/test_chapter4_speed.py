"""Speed of the chapter-4 online learners' compiled trial kernels against their own step-by-step
Python paths: learning steps per second, side by side in one run.

Not part of the default run (pyproject ignores tests/benchmarks). Run with

    nice -n 10 ./run-tests benchmarks tests/benchmarks/test_chapter4_speed.py

For each learner (`forward-model`, and `brody`'s online phase with a small pre-trained world
model, its pre-training outside the timing): `poleharness`, `total` learning steps through the
learner's `trial_kernel`, trial after trial from the random start as the harness runs them;
`python`, the same steps through the learner's `act`/`learn` and the plant's session, as the
harness's step-by-step path drives them (both call the same compiled update functions, and a
test checks they give the same trials). The ratio poleharness / python is in extra_info and the
terminal summary; no wall time is asserted.
"""

from __future__ import annotations

import numpy as np
import pytest

from poleharness.budget import FlopCounter
from poleharness.plugins.learners.brody import Brody
from poleharness.plugins.learners.forward_model import ForwardModel
from poleharness.plugins.plants.barto import Barto
from poleharness.registry.manager import Registry

SEED = 2024
KERNEL_STEPS = 200_000
PYTHON_STEPS = 20_000
SMALL_WORLD = {"model_samples": 300, "model_flops": 3e6, "model_hidden": 6}


@pytest.fixture(scope="module")
def registry() -> Registry:
    return Registry.load(strict=False, warn=lambda m: None)


def make(registry, name: str):
    if name == "forward-model":
        return ForwardModel(Barto(), np.random.default_rng(SEED), FlopCounter(), registry)
    return Brody(Barto(), np.random.default_rng(SEED), FlopCounter(), registry, **SMALL_WORLD)


def starts(n: int) -> np.ndarray:
    return np.random.default_rng(SEED + 1).uniform(-0.05, 0.05, (n, 4))


def kernel_run(learner, total: int) -> list[int]:
    run = learner.trial_kernel(learner.plant).run
    trials, done, s = [], 0, starts(total)
    while done < total:
        learner.start_trial(s[len(trials)])
        steps, collapsed = run(s[len(trials)], total - done)
        done += steps
        trials.append(steps)
    return trials


def python_run(learner, total: int) -> list[int]:
    session = learner.plant.session()
    trials, done, s = [], 0, starts(total)
    while done < total:
        state = session.reset(s[len(trials)])
        learner.start_trial(state)
        steps = 0
        while done < total:
            state, failed = session.apply(learner.act(state))
            learner.learn(-1.0 if failed else 0.0, state, failed)
            steps += 1
            done += 1
            if failed:
                break
        trials.append(steps)
    return trials


@pytest.mark.parametrize("name", ["forward-model", "brody"])
def test_the_python_path_equals_the_kernel(registry, name):
    assert kernel_run(make(registry, name), 5000) == python_run(make(registry, name), 5000)


@pytest.mark.parametrize("name", ["forward-model", "brody"])
def test_kernel_steps_per_second(benchmark, registry, record_rate, name):
    kernel_run(make(registry, name), 1000)  # compile outside the timing
    trials = benchmark.pedantic(kernel_run, setup=lambda: ((make(registry, name), KERNEL_STEPS), {}), rounds=5,
                                iterations=1, warmup_rounds=1)
    assert sum(trials) == KERNEL_STEPS
    record_rate(benchmark, name, "poleharness", KERNEL_STEPS, reference="python")


@pytest.mark.parametrize("name", ["forward-model", "brody"])
def test_python_steps_per_second(benchmark, registry, record_rate, name):
    trials = benchmark.pedantic(python_run, setup=lambda: ((make(registry, name), PYTHON_STEPS), {}), rounds=3,
                                iterations=1)
    assert sum(trials) == PYTHON_STEPS
    record_rate(benchmark, name, "python", PYTHON_STEPS, reference="python")
