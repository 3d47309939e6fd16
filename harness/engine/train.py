"""A training run: task + network + optimizer + seed + budgets -> a result document.

The objective minimised is the task's (eqs 3.4-3.5, its misfit or log-probability form); the
reported `final_error` and the curve's `training_error` are the error as the thesis reports it
(section 3.9.4); both are recorded. The initial weights are drawn from N(0, 0.04) with the run's
seed; the data are the task's own (fixed by the task's parameters), so seeds vary only the start.

Budgets: flops (always; the task's default unless given), and optionally iterations and wall
seconds, recorded under `budget` only when set (so the run ids of runs without them do not
change); `poleharness.optimizer.Progress` checks them after every iteration.

Failures stay contained: an exception from the optimizer's code (its `iterate`, or a budget it
broke: `BudgetViolation`) or from the task's `extras` ends the run with stop_reason "error" and an
`error` object naming the entry, its plugin, distribution and version, and the exception; the
document keeps what was recorded until then, and `train` returns it (raising nothing). A plugin
that fails while the run is being defined (the task's constructor and data, its network or
objective, the optimizer's constructor) leaves no run to record: `prepare` raises `PluginFailure`,
the same for every seed. User errors raise `HarnessError` before any work.
"""

from __future__ import annotations

import contextlib
import math
import time
from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from poleharness import preset
from poleharness.budget import BudgetViolation, FlopCounter
from poleharness.engine.envelope import TRAINING_KEYS, envelope, run_id, started_at
from poleharness.errors import HarnessError
from poleharness.nn.network import Network
from poleharness.nn.objective import Objective
from poleharness.optimizer import Optimizer, Progress
from poleharness.registry.failure import PluginFailure, contained
from poleharness.registry.manager import Registry
from poleharness.task import TrainingTask


@dataclass(frozen=True)
class TrainSpec:
    """Everything that defines a training run (plain data)."""

    task: str
    optimizer: str
    seed: int = 0
    hidden: int = 5
    activation: str = "tanh"
    connectivity: str | None = None  # the task's default when None
    output: str | None = None  # the task's loss decides; giving the other one is an error
    max_flops: float | None = None  # the task's default budget when None
    task_params: Mapping[str, Any] = field(default_factory=dict)
    optimizer_params: Mapping[str, Any] = field(default_factory=dict)
    max_wall_s: float | None = None
    max_iterations: int | None = None
    #: A preset of the optimizer's (`poleharness.preset`), beneath `optimizer_params`.
    preset: str | None = None


def _check_limits(spec: TrainSpec) -> None:
    if isinstance(spec.seed, bool) or not isinstance(spec.seed, int) or spec.seed < 0:
        raise HarnessError(f"--seed must be a non-negative integer, got {spec.seed!r}")
    wall, iterations = spec.max_wall_s, spec.max_iterations
    if wall is not None and (isinstance(wall, bool) or not isinstance(wall, (int, float)) or not 0 < wall < math.inf):
        raise HarnessError(f"--max-wall-s must be a positive number of seconds, got {wall!r}")
    if iterations is not None and (isinstance(iterations, bool) or not isinstance(iterations, int) or iterations < 1):
        raise HarnessError(f"--max-iterations must be a positive whole number, got {iterations!r}")


@dataclass(frozen=True)
class TrainingSetup:
    """A training run set up: its task and optimizer configured, the network, the objective that
    charges the flop budget, and the budget itself."""

    task: TrainingTask
    optimizer: Optimizer
    net: Network
    objective: Objective
    budget: float


def prepare(spec: TrainSpec, registry: Registry) -> TrainingSetup:
    """Resolve names, parameters and the network; check the budgets (flops pay for one evaluation).
    An exception of the task's or optimizer's code is a `PluginFailure` naming the entry."""
    _check_limits(spec)
    task_cls, optimizer_cls = registry.get("tasks", spec.task), registry.get("optimizers", spec.optimizer)
    optimizer_params = preset.apply(optimizer_cls, spec.preset, spec.optimizer_params, "optimizer")
    try:
        task = contained("task", lambda: task_cls(**spec.task_params))
        optimizer = contained("optimizer", lambda: optimizer_cls(**optimizer_params))
        net = contained("task", task.network, spec.hidden, spec.activation, spec.connectivity, spec.output)
        budget = float(spec.max_flops if spec.max_flops is not None else task.default_max_flops)
        if not budget > 0:
            raise HarnessError(f"--max-flops must be positive, got {budget:g}")
        objective = contained("task", task.objective, net, FlopCounter(budget))
    except PluginFailure as failure:
        raise failure.attribute(registry, spec.task if failure.kind == "task" else spec.optimizer) from failure.error
    one = objective.f_flops() + objective.grad_flops()
    if budget < one:
        raise HarnessError(
            f"--max-flops {budget:g} is too small for one evaluation of task {spec.task!r} on a "
            f"{net.n_in}-{net.n_hidden}-{net.n_out} network (f and gradient need {one:,} flops)"
        )
    return TrainingSetup(task, optimizer, net, objective, budget)


def identity(spec: TrainSpec, s: TrainingSetup) -> dict[str, Any]:
    """The fields that define a training run (`TRAINING_KEYS`); its run id is a hash of them."""
    limits = {"max_wall_s": spec.max_wall_s, "max_iterations": spec.max_iterations}
    return {
        "seed": spec.seed,
        "task": {"name": spec.task, "params": dict(s.task.params), "patterns": s.objective.patterns,
                 "loss": s.task.loss},
        "network": {**asdict(s.net), "n_weights": s.net.n_weights},
        "optimizer": {"name": spec.optimizer, "params": dict(s.optimizer.params)},
        "budget": {"max_flops": s.budget, **{k: v for k, v in limits.items() if v is not None}},
    }


def train(spec: TrainSpec, registry: Registry, command: list[str],
          on_error: Callable[[PluginFailure], None] | None = None) -> dict[str, Any]:
    """Run `spec` and return its result document (schema `harness/schemas/train-v2.json`); a
    failure of the optimizer or the task's extras is recorded in it (stop_reason "error") and
    handed to `on_error` (its `error` the original exception, for a traceback)."""
    registry = registry.recording()  # what the run looks up, for its provenance
    s = prepare(spec, registry)
    task, optimizer, net, objective = s.task, s.optimizer, s.net, s.objective
    defining = identity(spec, s)
    rid = run_id(defining, TRAINING_KEYS)
    w0 = net.initial_weights(np.random.default_rng(np.random.SeedSequence(spec.seed)))
    started = started_at()
    t0, c0 = time.perf_counter(), time.process_time()
    progress = Progress(objective, w0, spec.max_iterations, spec.max_wall_s)
    failure: PluginFailure | None = None
    try:
        result = optimizer.minimize(objective, w0, progress=progress)
        progress.check()  # the charges after the last iteration too
    except Exception as exc:
        failure = PluginFailure("optimizer", exc).attribute(registry, spec.optimizer)
        result = progress.result("error")
        with contextlib.suppress(BudgetViolation):
            progress.check()  # the charges made since the last iteration count, unless they broke the budget
    wall_s, cpu_s = time.perf_counter() - t0, time.process_time() - c0
    final_error, value = objective.training_error(result.w), result.f
    # no point recorded (stopped or failed before the first): the start's value, not charged
    if progress.iterations < 0:
        value = task.objective(net, FlopCounter()).f(result.w)
    extras: dict[str, Any] = {}
    if failure is None:
        try:
            extras = task.extras(objective, result.w)
        except Exception as exc:
            failure = PluginFailure("task", exc).attribute(registry, spec.task)
    if failure is not None and on_error is not None:
        on_error(failure)
    if spec.preset is not None:  # how the parameters were chosen; not part of what defines the run
        defining = {**defining, "optimizer": {**defining["optimizer"], "preset": spec.preset}}
    return {
        **envelope("poleharness/train", rid, started, command, registry, task=spec.task, optimizer=spec.optimizer),
        **defining,
        "stop_reason": "error" if failure is not None else result.stop_reason,
        **({"error": failure.record} if failure is not None else {}),
        "iterations": result.iterations,
        "evaluations": {k: int(objective.evaluations.get(k, 0)) for k in ("f", "grad", "f_and_grad", "hvp")},
        "metrics": {
            "final_error": final_error,
            "objective": value,
            "flops": progress.spent,
            "wall_s": wall_s,
            "cpu_s": cpu_s,
        },
        "curve": result.curve,
        "weights": result.w.tolist(),
        "extras": extras,
    }
