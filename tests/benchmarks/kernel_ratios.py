"""Speed that cannot silently fall: each compiled kernel family's speed as a ratio to a hand-written
reference loop of the same arithmetic (tests/benchmarks/references.py), both run in this process,
interleaved round by round, so that the machine's load cancels out.

A case builds a `Pair`: the kernel's side (the harness's compiled path, called as the harness calls
it: an online learner's `trial_kernel(plant)`, `start_trial`, `run` trial after trial), the
reference's side, both doing the same work (`work` steps, evaluations or iterations), and a check
that the two computed the same thing (the same trials and weights where the reference gives the
kernel's floats; the references' docstrings say where they only do the same work). `measure`
compiles both, checks them, then times them alternately for `rounds` rounds, best round of each:
ratio = kernel rate / reference rate = best reference time / best kernel time.

The stored baseline (tests/benchmarks/baseline.json) holds every case's ratio and the fingerprint of
the machine it was recorded on; `check` compares fresh measurements with it and fails a case whose
ratio fell by more than the tolerance. Used by tests/benchmarks/test_kernel_ratios.py,
scripts/check-speed and tests/project/test_speed_floors.py: one measurement, no copies.
"""

from __future__ import annotations

import gc
import json
import math
import os
import platform
import tempfile
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from datetime import UTC, datetime
from functools import cache
from pathlib import Path
from typing import Any, TextIO

# poleharness first: importing it pins the floating-point environment before numpy loads.
from poleharness import numerics
from poleharness.bench.code_hash import code_hash
from poleharness.budget import FlopCounter, dot
from poleharness.learner import OnlineLearner
from poleharness.nn import compiled
from poleharness.nn.network import Network
from poleharness.plant import outside
from poleharness.plugins.learners.anderson_ac import AndersonAC
from poleharness.plugins.learners.anderson_q import AndersonQ
from poleharness.plugins.learners.ase_ace import AseAce
from poleharness.plugins.learners.brody import Brody
from poleharness.plugins.learners.forward_model import ForwardModel
from poleharness.plugins.learners.linear import Linear
from poleharness.plugins.learners.model_based import ModelBased
from poleharness.plugins.learners.predictor import Predictor, RegularisedQuality
from poleharness.plugins.learners.predictor_kernels import input_derivative_flops
from poleharness.plugins.learners.q_boxes import QBoxes
from poleharness.plugins.learners.random_boxes import RandomBoxes
from poleharness.plugins.learners.supervised import Supervised
from poleharness.plugins.optimizers.qp import gradient_flops, quickprop_flops
from poleharness.plugins.plants.barto import Barto
from poleharness.plugins.plants.lorry import Lorry
from poleharness.registry.manager import Registry
from poleharness.regulator import Regulator

# isort: split
# numpy and what imports it after poleharness (as above)
import numpy as np
from numba import njit

from benchmarks import references

SEED = 2024
#: Timed rounds of each side (the best of each is kept).
ROUNDS = 7
#: A ratio may fall by this fraction of its baseline before `check` fails it.
TOLERANCE = 0.3
BASELINE = Path(__file__).with_name("baseline.json")
BARTO, PERTURBED = np.zeros(4), np.array(Barto.starts["perturbed-barto"].state)
#: Table B.4's regulator (the `linear` learner's default gains) and no bias.
TABLE_B4 = np.array([-19.0, -7.0, 1.0, 2.0, 0.0])

Runner = Callable[[], Callable[[], Any]]


@dataclass(frozen=True)
class Pair:
    """The two sides of a case: each a runner that prepares fresh state (untimed) and returns the
    call to time; `agree(kernel_result, reference_result)` raises AssertionError when the two did
    not compute the same thing; `work` is what one call does, in `unit`."""

    kernel: Runner
    reference: Runner
    agree: Callable[[Any, Any], None]
    work: int
    unit: str = "steps"


@dataclass(frozen=True)
class Case:
    name: str
    family: str
    description: str
    build: Callable[[], Pair]


@dataclass(frozen=True)
class Measurement:
    case: str
    ratio: float
    kernel_rate: float
    reference_rate: float
    unit: str
    rounds: int


@cache
def registry() -> Registry:
    return Registry.load(strict=False, warn=lambda m: None)


def _blocks(draw: Callable[[int], np.ndarray], block: int, total: int) -> np.ndarray:
    """The draws a learner takes `block` at a time from its generator for `total` of them."""
    return np.concatenate([draw(block) for _ in range(-(-total // block))])


def _equal(what: str, kernel: Any, reference: Any) -> None:
    assert np.array_equal(np.asarray(kernel), np.asarray(reference)), \
        f"{what}: kernel {kernel!r}, reference {reference!r}"


def harness_trial(learner: OnlineLearner, start: np.ndarray, max_steps: int) -> tuple[int, bool]:
    """One trial of an online learner's compiled kernel as the harness runs it (`trial_kernel`,
    `start_trial`, `run`): (steps, collapsed)."""
    kernel = learner.trial_kernel(learner.plant)
    state = start.copy()
    learner.start_trial(state)
    steps, collapsed = kernel.run(state, max_steps)[:2]
    return int(steps), bool(collapsed)


def online_steps(learner: OnlineLearner, start: np.ndarray, total: int) -> int:
    """`total` steps of `harness_trial`s from `start`: the collapses."""
    done = collapses = 0
    while done < total:
        steps, collapsed = harness_trial(learner, start, total - done)
        done += steps
        collapses += collapsed
    return collapses


# --- plants ---------------------------------------------------------------------------------------


@njit  # not cached: it takes the plant's `step_one`
def cartpole_loop(step_one, p, steps):
    """`references.plant_steps` through the plant's compiled `step_one`."""
    state = (0.0, 0.0, 0.0, 0.0)
    for _ in range(steps):
        state = step_one(state, 10.0 if state[0] + 0.1 * state[1] > 0.0 else -10.0, p)
        if abs(state[0]) > 0.2094:
            state = (0.0, 0.0, 0.0, 0.0)
    return state[0]


@njit  # not cached: it takes the plant's `step_one`
def lorry_loop(step_one, p, bounds, start, steps):
    """`references.lorry_steps` through the plant's compiled `step_one` and `outside`."""
    first = (start[0], start[1], start[2], start[3])
    state = first
    for _ in range(steps):
        state = step_one(state, 0.5 if state[3] < 0.3 else -0.5, p)
        if outside(state, bounds):
            state = first
    return state[0]


def _plant_barto() -> Pair:
    plant, steps = Barto(), 1_000_000
    step_one = type(plant).step_one
    return Pair(lambda: lambda: cartpole_loop(step_one, plant.p, steps),
                lambda: lambda: references.plant_steps(plant.p, steps),
                lambda k, r: _equal("last angle", k, r), steps)


def _plant_lorry() -> Pair:
    plant, steps = Lorry(), 200_000
    step_one, start = type(plant).step_one, np.array(Lorry.starts["straight"].state)
    return Pair(lambda: lambda: lorry_loop(step_one, plant.p, plant.bounds, start, steps),
                lambda: lambda: references.lorry_steps(plant.p, plant.bounds, start, steps),
                lambda k, r: _equal("last x", k, r), steps)


# --- online learners --------------------------------------------------------------------------------


def _online(cls: type, steps: int, reference: Callable, data: Callable[[Any], np.ndarray],
            weights: Callable[[Any], tuple] = lambda learner: (), results: Callable[[Any], tuple] = lambda learner: (),
            decoder: bool = False) -> Pair:
    """An online learner `cls` (its defaults, on `barto`, from the `barto` start) against
    `reference(p, bounds, [decoder arrays,] *weights, draws, steps)`. A twin learner of the same
    seed gives the reference its initial `weights` (copied: the reference updates them in place)
    and, from its generator, the `draws` the learner will take (`data`). The reference returns the
    collapses, then what `results(learner)` reads; both must end with the same of each, and with
    the same weights."""
    plant = Barto()

    def make():
        return cls(plant, np.random.default_rng(SEED), FlopCounter(), registry())

    twin = make()
    initial = tuple(np.array(a, dtype=np.float64) for a in weights(twin))
    draws = data(twin)
    fixed = (plant.p, plant.bounds, *(twin.decoder.arrays if decoder else ()))

    def kernel():
        learner = make()
        return lambda: (online_steps(learner, BARTO, steps), results(learner), weights(learner))

    def ref():
        arrays = tuple(a.copy() for a in initial)

        def go():
            out = reference(*fixed, *arrays, draws, steps)
            out = out if isinstance(out, tuple) else (out,)
            return out[0], out[1:], arrays

        return go

    def agree(k, r):
        _equal("collapses", k[0], r[0])
        assert k[0] > 5, f"only {k[0]} collapses: the kernel's trial loop is hardly exercised"
        for i, (a, b) in enumerate(zip((*k[1], *k[2]), (*r[1], *r[2]), strict=True)):
            _equal(f"{cls.name} state {i}", a, b)

    return Pair(kernel, ref, agree, steps)


def _ase_ace() -> Pair:
    steps = 50_000
    return _online(AseAce, steps, references.ase_ace, lambda twin: _blocks(twin.rng.standard_normal, 16384, steps),
                   results=lambda learner: (learner.w, learner.v), decoder=True)


def _q_boxes() -> Pair:
    steps = 30_000  # the draws: a seed for the ties each trial
    return _online(QBoxes, steps, references.q_boxes, lambda twin: twin.rng.integers(2**32, size=steps // 4),
                   results=lambda learner: (learner.merit,), decoder=True)


def _random_boxes() -> Pair:
    steps = 10_000

    def tables(twin):  # one policy a trial, drawn as `start_trial` draws it
        return np.array([10.0 * (2.0 * twin.rng.integers(0, 2, twin.n_boxes + 1) - 1.0) for _ in range(steps // 4)])

    return _online(RandomBoxes, steps, references.random_boxes, tables, decoder=True)


def _anderson_ac() -> Pair:
    steps = 15_000
    return _online(AndersonAC, steps, references.anderson_ac, lambda twin: _blocks(twin.rng.random, 16384, steps),
                   weights=lambda learner: (learner.wc, learner.wa))


def _anderson_q() -> Pair:
    steps = 10_000  # five draws a step
    return _online(AndersonQ, steps, references.anderson_q, lambda twin: _blocks(twin.rng.random, 5 * 4096, 5 * steps),
                   weights=lambda learner: (learner.w,), results=lambda learner: (learner.restarts,))


def _forward_model() -> Pair:
    steps = 20_000
    return _online(ForwardModel, steps, references.forward_model,
                   lambda twin: _blocks(twin.rng.standard_normal, 16384, steps),
                   weights=lambda learner: (learner.w1, learner.w2), results=lambda learner: (learner.cw,))


def _brody() -> Pair:
    steps = 30_000
    return _online(Brody, steps, references.brody, lambda twin: _blocks(twin.rng.standard_normal, 16384, steps),
                   weights=lambda learner: (learner.w1, learner.w2, learner.w3, learner.e1, learner.e2),
                   results=lambda learner: (learner.cw,))


# --- regulators ---------------------------------------------------------------------------------------


def _regulator(kernel: Callable[[], Any], reference: Callable[[], Any], steps: int) -> Pair:
    """A fixed regulator's trial of at most `steps` steps from `perturbed-barto`, each side's call
    giving (steps, collapsed): the same, and balanced throughout, so that the case times the
    trial's loop rather than its call."""

    def agree(k, r):
        _equal("trial (steps, collapsed)", tuple(k), tuple(r))
        assert tuple(k) == (steps, False), f"the regulator collapsed after {k[0]} steps"

    return Pair(lambda: kernel, lambda: reference, agree, steps)


def _linear() -> Pair:
    plant, steps = Barto(), 300_000
    learner = Linear(plant, np.random.default_rng(SEED), FlopCounter(), registry())
    return _regulator(lambda: harness_trial(learner, PERTURBED, steps),
                      lambda: references.linear_regulator(plant.p, plant.bounds, learner.gains, learner.params["b"],
                                                          PERTURBED, steps), steps)


def _regulator_linear() -> Pair:
    plant, steps = Barto(), 300_000
    regulator = Regulator.for_plant("linear", 5, plant.state_names)
    return _regulator(lambda: regulator.trial(plant, TABLE_B4, PERTURBED, steps),
                      lambda: references.linear_regulator(plant.p, plant.bounds, TABLE_B4[:4], TABLE_B4[4], PERTURBED,
                                                          steps), steps)


def _supervised() -> Pair:
    plant, steps = Barto(), 200_000
    learner = Supervised(plant, np.random.default_rng(SEED), FlopCounter(), registry())
    w1, w2 = learner.w1, np.ascontiguousarray(learner.w2[0])
    return _regulator(lambda: harness_trial(learner, PERTURBED, steps),
                      lambda: references.mlp_regulator(plant.p, plant.bounds, w1, w2, PERTURBED, steps), steps)


def _model_based() -> Pair:
    """`model-based` once a regulator it derived (LQR on the linear model of what it saw) balances
    a trial of 1000 steps (exploring trials step by step, regulated ones in its kernel, as the
    harness runs them); its kernel is the recorded regulated trial with that regulator."""
    plant, steps = Barto(), 200_000
    learner = ModelBased(plant, np.random.default_rng(SEED), FlopCounter(), registry())
    session = plant.session()
    for _ in range(20):
        kernel = learner.trial_kernel(plant)
        learner.start_trial(PERTURBED.copy())
        if kernel is not None and not kernel.run(PERTURBED.copy(), 1000)[1]:
            break
        if kernel is None:  # an exploring trial
            state, failed = session.reset(PERTURBED), False
            while not failed:
                state, failed = session.apply(learner.act(state))
                learner.learn(-1.0 if failed else 0.0, state, failed)
    gains, bias = learner.U.copy(), learner.bias
    return _regulator(lambda: kernel.run(PERTURBED.copy(), steps),
                      lambda: references.recorded_linear_regulator(plant.p, plant.bounds, gains, bias, PERTURBED,
                                                                   steps)[:2], steps)


# --- the network library and the predictor's search -------------------------------------------------------


@njit(cache=True)
def sse_descent(w, x, t, eta, times, z, o, e, g):
    """`references.mlp_sse_descent` with the library's compiled passes (`sse_value`, `sse_gradient`)."""
    f = 0.0
    for _ in range(times):
        f = compiled.sse_value(w, x, t, 0.0, z, o, e)
        compiled.sse_gradient(w, x, 0.0, z, e, g)
        for k in range(w.shape[0]):
            w[k] -= eta * g[k]
    return f


def _nn_sse_gradient() -> Pair:
    """The predictor's training shape: 36 patterns of 5 inputs, 5 log-sigmoid hidden nodes, one
    linear output, plain sum of squares."""
    assert compiled.BLAS is not None, "numpy's OpenBLAS was not found: the library's passes cannot run here"
    rng, net, times = np.random.default_rng(SEED), Network(5, 5, 1, "logsig"), 5000
    x, t = rng.normal(0.0, 1.0, (36, 5)), rng.uniform(0.0, 11.0, 36)
    w0, eta = net.initial_weights(rng), 1e-3

    def kernel():
        w, z, o, e, g = w0.copy(), np.empty((36, 5)), np.empty(36), np.empty(36), np.empty(w0.size)
        return lambda: (sse_descent(w, x, t, eta, times, z, o, e, g), w)

    def reference():
        w = w0.copy()
        return lambda: (references.mlp_sse_descent(w, x, t, 5, eta, times), w)

    def agree(k, r):  # BLAS sums in another order: the same values to rounding
        np.testing.assert_allclose(k[0], r[0], rtol=1e-9)
        np.testing.assert_allclose(k[1], r[1], rtol=1e-9, atol=1e-12)

    return Pair(kernel, reference, agree, times, "evaluations")


def search_iterations(learner: Predictor, budget: float) -> int:
    """The quickprop iterations `Predictor`'s compiled search completes within `budget` flops (its
    charges: the first evaluation, the default step and eta, then per iteration the quickprop step,
    the gradient term, the move and an evaluation)."""
    n, net = learner.n_params, learner.net
    evaluation = net.forward_flops(1) + input_derivative_flops(net) + RegularisedQuality.penalty_flops(n, True) + 1
    first = evaluation + dot(n) + 2 + 1
    return int((budget - first) // (quickprop_flops(n) + gradient_flops(n) + n + evaluation))


def _predictor_search() -> Pair:
    """Searches of the default budget (`search_flops`) with the initial predictor, all from one policy
    drawn from N(0, 1); the reference's gradient step eta is fixed (the search's is eq 3.17's)."""
    plant, searches = Barto(), 100
    learner = Predictor(plant, np.random.default_rng(SEED), FlopCounter(), registry())
    budget = learner.params["search_flops"]
    iterations = search_iterations(learner, budget)
    start = np.random.default_rng(SEED).normal(0.0, 1.0, learner.n_params)
    w1, w2, _ = learner.net.unpack(learner.weights)
    w1, w2 = np.ascontiguousarray(w1), np.ascontiguousarray(w2[0])
    gamma, mu, eta = learner.params["gamma"], learner.search_optimizer.params["mu"], 1e-3

    def kernel():
        counters = [FlopCounter(budget) for _ in range(searches)]
        return lambda: [(learner._compiled_search(start, c), c.spent) for c in counters]

    def reference():
        return lambda: [references.quickprop_search(w1, w2, start, gamma, mu, eta, iterations) for _ in range(searches)]

    def agree(k, r):  # the same work, not the same floats (references.quickprop_search)
        assert all(best is not None and np.all(np.isfinite(best)) for best, _ in k), "a search found no finite point"
        assert len({spent for _, spent in k}) == 1, "the searches did not all do the same work"
        assert np.all(np.isfinite(r)), "the reference's search overflowed"

    return Pair(kernel, reference, agree, searches * iterations, "iterations")


CASES: dict[str, Case] = {case.name: case for case in (
    Case("plant-barto", "plants", "the barto cart-pole's compiled step_one in a loop", _plant_barto),
    Case("plant-lorry", "plants", "the lorry's compiled step_one in a loop", _plant_lorry),
    Case("ase-ace", "boxes", "ase-ace's trial kernel, barto162", _ase_ace),
    Case("q-boxes", "boxes", "q-boxes's trial kernel, barto162", _q_boxes),
    Case("random-boxes", "boxes", "random-boxes's trial kernel, barto162 (trials of a few steps)", _random_boxes),
    Case("anderson-ac", "networks", "anderson-ac's trial kernel", _anderson_ac),
    Case("anderson-q", "networks", "anderson-q's trial kernel", _anderson_q),
    Case("forward-model", "networks", "forward-model's trial kernel", _forward_model),
    Case("brody", "networks", "brody's trial kernel (the world model pre-trained untimed)", _brody),
    Case("linear", "regulators", "the linear learner's trial kernel (table B.4)", _linear),
    Case("regulator-linear", "regulators", "the linear regulator's compiled trial (policy search)", _regulator_linear),
    Case("supervised", "regulators", "supervised's clone, the mlp regulator's compiled trial", _supervised),
    Case("model-based", "regulators", "model-based's recorded LQR trial", _model_based),
    Case("nn-sse-gradient", "nn", "poleharness.nn.compiled's sum-of-squares value and gradient", _nn_sse_gradient),
    Case("predictor-search", "predictor", "the predictor's compiled quickprop search", _predictor_search),
)}


# --- measuring -----------------------------------------------------------------------------------------


def _timed(runner: Runner) -> tuple[float, Any]:
    """Seconds of one call of a side (its state prepared untimed, the garbage collector held off:
    the calls allocate little, so `measure` collects once before the rounds)."""
    call = runner()
    gc.disable()
    try:
        t0 = time.perf_counter()
        out = call()
        return time.perf_counter() - t0, out
    finally:
        gc.enable()


def measure(name: str, rounds: int = ROUNDS) -> Measurement:
    """Case `name`: built, both sides compiled and checked against each other by a first call each,
    then timed `rounds` times each, alternately (which goes first alternating too); the ratio of
    the best rounds."""
    pair = CASES[name].build()
    pair.agree(_timed(pair.kernel)[1], _timed(pair.reference)[1])
    gc.collect()
    best = {"kernel": math.inf, "reference": math.inf}
    for i in range(rounds):
        for side in ("kernel", "reference") if i % 2 == 0 else ("reference", "kernel"):
            best[side] = min(best[side], _timed(getattr(pair, side))[0])
    return Measurement(name, best["reference"] / best["kernel"], pair.work / best["kernel"],
                       pair.work / best["reference"], pair.unit, rounds)


def machine() -> dict[str, Any]:
    """The fingerprint of this machine: the harness's floating-point environment
    (`poleharness.numerics.environment`), the CPU, its count and Python's version."""
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {**numerics.environment(), "cpu": cpu, "cpus": os.cpu_count(), "python": platform.python_version()}


def read_baseline(path: Path = BASELINE) -> dict[str, Any]:
    """The stored baseline (OSError when it cannot be read, ValueError when it is not one)."""
    doc = json.loads(path.read_text())
    if not isinstance(doc, dict) or not isinstance(doc.get("cases"), dict) or not all(
            isinstance(c, dict) and isinstance(c.get("ratio"), (int, float)) for c in doc["cases"].values()):
        raise ValueError(f"{path} is not a speed baseline (a 'cases' object of ratios)")
    return doc


def write_baseline(measurements: Iterable[Measurement], path: Path = BASELINE) -> None:
    """Record `measurements` in the baseline at `path` (other cases kept), with this machine's
    fingerprint and the harness's code hash (`code_hash`, for the record), atomically:
    a temporary file beside it, then os.replace."""
    try:
        cases = read_baseline(path)["cases"]
    except (OSError, ValueError):
        cases = {}
    for m in measurements:
        cases[m.case] = {"ratio": round(m.ratio, 4), "kernel_rate": round(m.kernel_rate), "reference_rate":
                         round(m.reference_rate), "unit": m.unit, "rounds": m.rounds}
    doc = {"recorded": datetime.now(UTC).isoformat(timespec="seconds"), "machine": machine(),
           "harness": code_hash(), "cases": {name: cases[name] for name in sorted(cases, key=_order)}}
    fd, tmp = tempfile.mkstemp(prefix=path.name + ".", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "w") as out:
            json.dump(doc, out, indent=2)
            out.write("\n")
        os.replace(tmp, path)
    except BaseException:
        os.unlink(tmp)
        raise


def _order(name: str) -> tuple[int, str]:
    return (list(CASES).index(name), name) if name in CASES else (len(CASES), name)


@dataclass(frozen=True)
class Row:
    case: str
    baseline: float | None
    measured: float

    @property
    def change(self) -> float | None:
        return None if self.baseline is None else self.measured / self.baseline - 1.0

    def fell(self, tolerance: float) -> bool:
        return self.change is not None and self.change < -tolerance


def table(rows: Iterable[Row], tolerance: float) -> str:
    """The comparison as text: case, baseline ratio, measured ratio, change, and FELL where the
    ratio fell by more than `tolerance`."""
    lines = [f"{'case':<18} {'baseline':>9} {'measured':>9} {'change':>8}"]
    for row in rows:
        base = "-" if row.baseline is None else f"{row.baseline:.3f}"
        change = "new" if row.change is None else f"{row.change:+.0%}"
        lines.append(f"{row.case:<18} {base:>9} {row.measured:>9.3f} {change:>8}"
                     + (f"  FELL (more than {tolerance:.0%})" if row.fell(tolerance) else ""))
    return "\n".join(lines)


def check(baseline: dict[str, Any], names: Iterable[str], tolerance: float = TOLERANCE, rounds: int = ROUNDS,
          retries: int = 1, measure: Callable[[str, int], Measurement] = measure, out: TextIO | None = None) -> int:
    """Measure cases `names` and compare them with `baseline` (a `read_baseline` document), printing
    the table to `out`: 1 when any ratio fell by more than `tolerance` (a case that fell is measured
    again up to `retries` times first, its best ratio kept), 0 otherwise. A case the baseline lacks
    is shown as new and fails nothing; a case whose kernel and reference disagree fails."""
    recorded, here = baseline["cases"], machine()
    if baseline.get("machine") not in (None, here):
        theirs = baseline["machine"]
        differ = sorted(k for k in set(theirs) | set(here) if theirs.get(k) != here.get(k))
        print(f"note: the baseline was recorded on another machine ({', '.join(differ)} differ)", file=out)
    rows, failed = [], []
    for name in names:
        try:
            ratio = measure(name, rounds).ratio
            for _ in range(retries):
                if not Row(name, recorded.get(name, {}).get("ratio"), ratio).fell(tolerance):
                    break
                ratio = max(ratio, measure(name, rounds).ratio)
        except AssertionError as err:
            failed.append(name)
            print(f"{name}: the kernel and its reference disagree: {err}", file=out)
            continue
        rows.append(Row(name, recorded.get(name, {}).get("ratio"), ratio))
    print(table(rows, tolerance), file=out)
    failed += [row.case for row in rows if row.fell(tolerance)]
    if failed:
        print(f"failed: {', '.join(failed)}", file=out)
    return 1 if failed else 0
