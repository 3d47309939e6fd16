"""Speed of the `ase-ace` learner: learning steps per second, and per-sample update times.

Not part of the default run (pyproject ignores tests/benchmarks). Run with

    python -m pytest tests/benchmarks/test_ase_ace_speed.py -p no:cacheprovider -o addopts=""

(a) case `ase-162`: learning steps per second with `barto162` on `barto` from the `barto` start,
    a fresh learner each round. `poleharness`: the learner's compiled trial kernel, called trial
    after trial as the harness does; `python`: `reference_run` below, the same equations in the
    same order with the same arithmetic, in plain Python and `math` (lists, no NumPy per step;
    the N(0, 1) draws come from the same generator in the same blocks). A separate test checks
    that the two give the same trials and weights. Both rates and the ratio poleharness / python
    are in extra_info and the terminal summary. The target, reported and never asserted:
    500,000 learning steps per second on one core.
(b) the per-sample update time with the 1296-box decoder (a real-time view: the thesis's
    transputer updated about 350 boxes within its 20 ms sample), p50 and p99 in microseconds over
    100,000 samples of a learning run on `barto`: `python`, the learner's `act` + `learn` calls
    (decoding included) timed one by one with perf_counter_ns; `compiled`, the same step's
    compiled functions (`find_box` + `act_step`, `find_box` + `learn_step`) called directly from
    Python, so still including numba's call overhead; and, for scale, the mean step time inside
    the compiled trial kernel with 1296 boxes. In extra_info and printed.
"""

from __future__ import annotations

import math
import time

import numpy as np
import pytest

from poleharness.budget import FlopCounter
from poleharness.decoder import find_box
from poleharness.plant import outside
from poleharness.plugins.learners import ase_ace
from poleharness.plugins.learners.ase_ace import TINY, AseAce, act_step, learn_step
from poleharness.plugins.plants.barto import Barto
from poleharness.registry.manager import Registry

SEED = 2024
KERNEL_STEPS = 200_000  # learning steps per timed call, compiled
PYTHON_STEPS = 10_000  # learning steps per timed call, plain Python
SAMPLES = 100_000  # per-sample timings in (b)
START = (0.0, 0.0, 0.0, 0.0)  # the `barto` start


@pytest.fixture(scope="module")
def registry() -> Registry:
    return Registry.load(strict=False, warn=lambda m: None)


def learner(registry, decoder="barto162") -> AseAce:
    return AseAce(Barto(), np.random.default_rng(SEED), FlopCounter(), registry, decoder=decoder)


# --- the plain-Python reference -------------------------------------------------------------


def py_step(s, u, p):
    """`cartpole_step` with the thesis's friction (eqs B.23-B.24), the same operations in order."""
    theta, theta_dot, x, x_dot = s
    g, length, mu_r = p[0], p[3], p[6]
    inv_total, ml, mup_ml, l_inertia, m_frac = p[9], p[10], p[11], p[12], p[13]
    sin, cos = math.sin(theta), math.cos(theta)
    w2 = theta_dot * theta_dot
    sign = 1.0 if x_dot > 0.0 else (-1.0 if x_dot < 0.0 else 0.0)
    push = u - mu_r * sign
    theta_acc = (-mup_ml * theta_dot + g * sin + cos * inv_total * (push - ml * w2 * sin)) / (
        l_inertia - length * m_frac * cos * cos
    )
    x_acc = (push + ml * (theta_acc * cos - w2 * sin)) * inv_total
    dt = p[7]
    return (theta + dt * theta_dot, theta_dot + dt * theta_acc, x + dt * x_dot, x_dot + dt * x_acc)


def py_outside(s, bounds):
    """`poleharness.plant.outside` in plain Python."""
    for j in range(len(s)):
        if not (bounds[j][0] < s[j] < bounds[j][1]):
            return True
    return False


def py_box(s, edges, offsets, strides, low, high):
    """`poleharness.decoder.find_box` in plain Python."""
    box = 0
    for j in range(len(offsets) - 1):
        v = s[j]
        if not (low[j] < v < high[j]):
            return -1
        k = 0
        for e in range(offsets[j], offsets[j + 1]):
            if v >= edges[e]:
                k += 1
            else:
                break
        box += k * strides[j]
    return box


def reference_run(ase: AseAce, total: int):
    """`total` learning steps of eqs 2.11-2.18 in `ase_ace`'s update order (default parameters:
    ASE and ACE traces reset at a collapse) from the `barto` start, restarting after each
    collapse: (lengths of the collapsed trials, w, v). Reads only `ase`'s configuration and
    generator, so a fresh learner reproduces what its kernel does."""
    q, plant = ase.params, ase.plant
    assert q["reset_ace_traces"] and plant.params["friction"] == "thesis"
    force, sigma, alpha, beta, gamma = q["force"], q["noise"], q["alpha"], q["beta"], q["gamma"]
    delta, lam = q["delta"], q["lambda"]
    one_minus_delta, one_minus_lambda = 1.0 - delta, 1.0 - lam
    p, bounds = plant.p.tolist(), plant.bounds.tolist()
    dec = [a.tolist() for a in ase.decoder.arrays]
    n = ase.n_boxes
    w, v, e, xbar = ase.w.tolist(), [0.0] * n, [0.0] * n, [0.0] * n
    rng, noise, cursor = ase.rng, [], 0
    state, trials, steps = START, [], 0
    box = py_box(state, *dec)
    for _ in range(total):
        if cursor == len(noise):
            noise, cursor = rng.standard_normal(ase_ace.NOISE_BLOCK).tolist(), 0
        s = sigma * noise[cursor]  # eqs 2.11-2.12
        cursor += 1
        if box >= 0:
            s += w[box]
        y = 1.0 if s >= 0.0 else -1.0
        p_prev = 0.0
        if box >= 0:  # this step's terms of eqs 2.18 and 2.15
            e[box] += one_minus_delta * y
            xbar[box] += one_minus_lambda
            p_prev = v[box]
        state = py_step(state, y * force, p)
        steps += 1
        failed = py_outside(state, bounds)
        box = py_box(state, *dec)
        collapsed = failed or box < 0
        p_now = 0.0 if collapsed else v[box]  # eq 2.13, 0 at a collapse
        r_hat = (-1.0 if collapsed else 0.0) + gamma * p_now - p_prev  # eq 2.16
        a, b = alpha * r_hat, beta * r_hat
        if collapsed:  # eqs 2.17, 2.14, then the traces reset
            for i in range(n):
                w[i] += a * e[i]
                v[i] += b * xbar[i]
                e[i] = 0.0
                xbar[i] = 0.0
        else:  # eqs 2.17, 2.14, then the decay halves of eqs 2.18, 2.15
            for i in range(n):
                w[i] += a * e[i]
                v[i] += b * xbar[i]
                e[i] *= delta
                if abs(e[i]) < TINY:  # the flush of subnormal traces, as the learner does
                    e[i] = 0.0
                xbar[i] *= lam
                if xbar[i] < TINY:
                    xbar[i] = 0.0
        if failed:
            trials.append(steps)
            state, steps = START, 0
            box = py_box(state, *dec)
    return trials, w, v


def kernel_run(ase: AseAce, total: int):
    """`total` learning steps through the learner's compiled trial kernel, as `reference_run`."""
    run = ase.trial_kernel(ase.plant).run
    start = np.array(START)
    trials, done = [], 0
    while done < total:
        steps, collapsed = run(start, total - done)
        done += steps
        if collapsed:
            trials.append(steps)
    return trials, ase.w, ase.v


def test_the_reference_loop_equals_the_kernel(registry):
    """Same trials, same weights: the two sides of (a) do the same work."""
    fast = kernel_run(learner(registry), PYTHON_STEPS)
    slow = reference_run(learner(registry), PYTHON_STEPS)
    assert len(fast[0]) > 20 and fast[0] == slow[0]
    np.testing.assert_allclose(fast[1], slow[1], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(fast[2], slow[2], rtol=1e-12, atol=1e-12)


# --- (a) learning steps per second ---------------------------------------------------------------


def test_ase_ace_kernel_steps_per_second(benchmark, registry, record_rate):
    kernel_run(learner(registry), 1000)  # compile outside the timing
    trials, _, _ = benchmark.pedantic(
        kernel_run, setup=lambda: ((learner(registry), KERNEL_STEPS), {}), rounds=10, iterations=1, warmup_rounds=1
    )
    assert sum(trials) <= KERNEL_STEPS and len(trials) > 20
    benchmark.extra_info["target_steps_per_second"] = 500_000
    record_rate(benchmark, "ase-162", "poleharness", KERNEL_STEPS, reference="python")


def test_ase_ace_python_steps_per_second(benchmark, registry, record_rate):
    trials, _, _ = benchmark.pedantic(
        reference_run, setup=lambda: ((learner(registry), PYTHON_STEPS), {}), rounds=3, iterations=1
    )
    assert sum(trials) <= PYTHON_STEPS and len(trials) > 20
    record_rate(benchmark, "ase-162", "python", PYTHON_STEPS, reference="python")


# --- (b) per-sample update time, 1296 boxes -------------------------------------------------------


def python_sample_times(ase: AseAce, samples: int) -> np.ndarray:
    """ns of `act` + `learn` for each of `samples` steps of a learning run (the plant untimed)."""
    session = ase.plant.session()
    state = session.reset(np.array(START))
    out = np.empty(samples, dtype=np.int64)
    clock = time.perf_counter_ns
    for i in range(samples):
        t0 = clock()
        u = ase.act(state)
        t1 = clock()
        state, failed = session.apply(u)
        t2 = clock()
        ase.learn(-1.0 if failed else 0.0, state, failed)
        out[i] = t1 - t0 + clock() - t2
        if failed:
            state = session.reset(np.array(START))
    return out


def compiled_sample_times(ase: AseAce, samples: int) -> np.ndarray:
    """ns of the compiled per-step functions for each step, called directly (the plant untimed)."""
    step_one, p, bounds = type(ase.plant).step_one, ase.plant.p, ase.plant.bounds
    dec = ase.decoder.arrays
    w, v, e, xbar, k, queue, mem = ase.w, ase.v, ase.e, ase.xbar, ase.k, ase.queue, ase.mem
    z = ase.rng.standard_normal(samples)
    out = np.empty(samples, dtype=np.int64)
    clock = time.perf_counter_ns
    state = START
    for i in range(samples):
        t0 = clock()
        y, p_prev = act_step(find_box(state, *dec), z[i], w, v, e, xbar, k, queue, mem)
        t1 = clock()
        state = step_one(state, y * k[ase_ace.FORCE], p)
        failed = outside(state, bounds)
        t2 = clock()
        box = find_box(state, *dec)
        collapsed = failed or box < 0
        learn_step(p_prev, box, collapsed, failed, -1.0 if collapsed else 0.0, w, v, e, xbar, k, queue, mem)
        out[i] = t1 - t0 + clock() - t2
        if failed:
            state = START
    return out


def report(benchmark, capsys, label: str, ns: np.ndarray) -> None:
    p50, p99 = np.percentile(ns, [50, 99]) / 1000.0
    benchmark.extra_info[f"{label}_p50_us"] = p50
    benchmark.extra_info[f"{label}_p99_us"] = p99
    with capsys.disabled():
        print(f"\nase-ace 1296 boxes, {label:<8} per-sample update: p50 {p50:8.2f} us, p99 {p99:8.2f} us"
              f" ({len(ns):,} samples; the thesis's 20 ms sample held ~350 boxes)")


@pytest.mark.parametrize("side", ["python", "compiled"])
def test_ase_ace_1296_per_sample_update_time(benchmark, registry, capsys, side):
    times = python_sample_times if side == "python" else compiled_sample_times
    times(learner(registry, "1296"), 1000)  # compile outside the timing
    ns = benchmark.pedantic(times, setup=lambda: ((learner(registry, "1296"), SAMPLES), {}), rounds=1, iterations=1)
    assert ns.shape == (SAMPLES,) and np.all(ns > 0)
    report(benchmark, capsys, side, ns)


def test_ase_ace_1296_kernel_step_time(benchmark, registry, capsys):
    kernel_run(learner(registry, "1296"), 1000)  # compile outside the timing
    benchmark.pedantic(kernel_run, setup=lambda: ((learner(registry, "1296"), KERNEL_STEPS // 4), {}), rounds=5,
                       iterations=1)
    mean_us = benchmark.stats.stats.mean / (KERNEL_STEPS // 4) * 1e6 if getattr(benchmark, "stats", None) else None
    benchmark.extra_info["kernel_mean_step_us"] = mean_us
    if mean_us is not None:
        with capsys.disabled():
            print(f"\nase-ace 1296 boxes, in the compiled kernel: mean {mean_us:.3f} us per step (plant included)")
