"""Speed of `anderson-ac` (and `anderson-q`): learning steps per second, the compiled trial kernel
against the learner's own step-by-step Python path, side by side in one run.

Not part of the default run. Run with

    ./run-tests benchmarks tests/benchmarks/test_anderson_speed.py

Cases `anderson-ac` and `anderson-q`: learning from scratch in Anderson's setting (frictionless
`pole-anderson`, restarts from `anderson-random`), a fresh learner each round. `poleharness`: the
learner's trial kernel, called trial after trial as the harness calls it; `python`: the same
learner's `start_trial`/`act`/`learn` with the plant's session stepping in between (`python_run`),
the path the harness takes for a live plant. Early trials last ~10 steps, so the kernel's rate
here includes a call per trial. Case `anderson-ac-balancing`: the same learner after it has
learnt to balance (trained once per session, seed 5 of the authors'-setting task, until its first
100,000-step trial), each round one 100,000-step trial from `barto`'s start, still learning at
every step: the kernel's own rate. A test checks that the two paths give the same trials and
weights. Rates and the ratio poleharness / python are in extra_info and the terminal summary.
The target, reported and never asserted: 200,000 learning steps per second on one core.
"""

from __future__ import annotations

import numpy as np
import pytest

from poleharness.budget import FlopCounter
from poleharness.plugins.learners.anderson_ac import AndersonAC, BartoAnderson
from poleharness.plugins.learners.anderson_q import AndersonQ
from poleharness.registry.manager import Registry

SEED = 2024
KERNEL_STEPS = 200_000
PYTHON_STEPS = 20_000
FRICTIONLESS = {"mu_p": 0.0, "mu_r": 0.0}


@pytest.fixture(scope="module")
def registry() -> Registry:
    return Registry.load(strict=False, warn=lambda m: None)


def make(registry, cls=AndersonAC):
    return cls(BartoAnderson(**FRICTIONLESS), np.random.default_rng(SEED), FlopCounter(), registry)


def starts(learner, n: int):
    """Up to n start states from `anderson-random`, drawn as the harness draws them (one a trial)."""
    start, rng = learner.plant.start("anderson-random"), np.random.default_rng(SEED + 1)
    for _ in range(n):
        yield start.draw(rng, 4)


def kernel_run(learner, total: int):
    run = learner.trial_kernel(learner.plant).run
    trials, done = [], 0
    for start in starts(learner, total):
        if done >= total:
            break
        if learner.plant.failed(start):
            continue
        learner.start_trial(start)
        steps, collapsed = run(start, total - done)
        done += steps
        trials.append(steps)
    return trials


def python_run(learner, total: int):
    session = learner.plant.session()
    trials, done = [], 0
    for start in starts(learner, total):
        if done >= total:
            break
        state = session.reset(start)
        if learner.plant.failed(state):
            continue
        learner.start_trial(state)
        steps = 0
        while done + steps < total:
            u = learner.act(state)
            state, failed = session.apply(u)
            learner.learn(-1.0 if failed else 0.0, state, failed)
            steps += 1
            if failed:
                break
        done += steps
        trials.append(steps)
    return trials


@pytest.mark.parametrize("cls", [AndersonAC, AndersonQ])
def test_the_python_path_equals_the_kernel(registry, cls):
    fast, slow = make(registry, cls), make(registry, cls)
    assert kernel_run(fast, PYTHON_STEPS) == python_run(slow, PYTHON_STEPS)
    for name in ("wc", "wa") if cls is AndersonAC else ("w",):
        assert np.array_equal(getattr(fast, name), getattr(slow, name))


@pytest.fixture(scope="module")
def balancing(registry):
    """An `anderson-ac` learner that has just balanced for 100,000 steps (seed 5, authors' setting)."""
    learner = AndersonAC(BartoAnderson(**FRICTIONLESS), np.random.default_rng(5), FlopCounter(), registry)
    run, start = learner.trial_kernel(learner.plant).run, learner.plant.start("anderson-random")
    rng = np.random.default_rng(6)
    for _ in range(40_000):
        state = start.draw(rng, 4)
        if learner.plant.failed(state):
            continue
        learner.start_trial(state)
        if run(state, 100_000) == (100_000, False):
            return learner
    pytest.skip("no 100,000-step trial within 40,000 trials")


def balancing_copy(learner):
    twin = AndersonAC(learner.plant, np.random.default_rng(SEED), FlopCounter())
    twin.wc[:], twin.wa[:] = learner.wc, learner.wa
    twin.start_trial(np.zeros(4))
    return twin


def test_anderson_ac_balancing_kernel_steps_per_second(benchmark, balancing, record_rate):
    def run(twin):
        return twin.trial_kernel(twin.plant).run(np.zeros(4), 100_000)
    steps, _ = benchmark.pedantic(run, setup=lambda: ((balancing_copy(balancing),), {}), rounds=5, iterations=1)
    benchmark.extra_info["target_steps_per_second"] = 200_000
    record_rate(benchmark, "anderson-ac-balancing", "poleharness", steps, reference="python")


def test_anderson_ac_balancing_python_steps_per_second(benchmark, balancing, record_rate):
    def run(twin):
        session = twin.plant.session()
        state = session.reset(np.zeros(4))
        for _ in range(PYTHON_STEPS):
            u = twin.act(state)
            state, failed = session.apply(u)
            twin.learn(-1.0 if failed else 0.0, state, failed)
            assert not failed
    benchmark.pedantic(run, setup=lambda: ((balancing_copy(balancing),), {}), rounds=3, iterations=1)
    record_rate(benchmark, "anderson-ac-balancing", "python", PYTHON_STEPS, reference="python")


def test_anderson_q_kernel_steps_per_second(benchmark, registry, record_rate):
    kernel_run(make(registry, AndersonQ), 1000)
    trials = benchmark.pedantic(kernel_run, setup=lambda: ((make(registry, AndersonQ), KERNEL_STEPS), {}), rounds=3,
                                iterations=1, warmup_rounds=1)
    assert sum(trials) == KERNEL_STEPS
    record_rate(benchmark, "anderson-q", "poleharness", KERNEL_STEPS, reference="python")


def test_anderson_q_python_steps_per_second(benchmark, registry, record_rate):
    trials = benchmark.pedantic(python_run, setup=lambda: ((make(registry, AndersonQ), PYTHON_STEPS), {}), rounds=3,
                                iterations=1)
    assert sum(trials) == PYTHON_STEPS
    record_rate(benchmark, "anderson-q", "python", PYTHON_STEPS, reference="python")


def test_anderson_ac_kernel_steps_per_second(benchmark, registry, record_rate):
    kernel_run(make(registry), 1000)  # compile outside the timing
    trials = benchmark.pedantic(kernel_run, setup=lambda: ((make(registry), KERNEL_STEPS), {}), rounds=3,
                                iterations=1, warmup_rounds=1)
    assert sum(trials) == KERNEL_STEPS
    benchmark.extra_info["target_steps_per_second"] = 200_000
    record_rate(benchmark, "anderson-ac", "poleharness", KERNEL_STEPS, reference="python")


def test_anderson_ac_python_steps_per_second(benchmark, registry, record_rate):
    trials = benchmark.pedantic(python_run, setup=lambda: ((make(registry), PYTHON_STEPS), {}), rounds=3, iterations=1)
    assert sum(trials) == PYTHON_STEPS
    record_rate(benchmark, "anderson-ac", "python", PYTHON_STEPS, reference="python")
