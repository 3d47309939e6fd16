"""A training run: task + network + optimizer + seed + flop budget -> a result document.

The objective minimised is the task's (eqs 3.4-3.5, its misfit or log-probability form); the
reported `final_error` and the curve's `training_error` are the error as the thesis reports it
(section 3.9.4); both are recorded. The initial weights are drawn from N(0, 0.04) with the run's
seed; the data are the task's own (fixed by the task's parameters), so seeds vary only the start.
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field
from datetime import datetime, timezone
from typing import Any

import numpy as np

import poleharness
from poleharness.budget import FlopCounter
from poleharness.errors import HarnessError
from poleharness.registry import Registry
from poleharness.run import spec_id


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


def prepare(spec: TrainSpec, registry: Registry):
    """Resolve names, parameters and the network; check the budget pays for one evaluation."""
    if isinstance(spec.seed, bool) or not isinstance(spec.seed, int) or spec.seed < 0:
        raise HarnessError(f"--seed must be a non-negative integer, got {spec.seed!r}")
    task = registry.get("tasks", spec.task)(**spec.task_params)
    optimizer = registry.get("optimizers", spec.optimizer)(**spec.optimizer_params)
    net = task.network(spec.hidden, spec.activation, spec.connectivity, spec.output)
    budget = float(spec.max_flops if spec.max_flops is not None else task.default_max_flops)
    if not budget > 0:
        raise HarnessError(f"--max-flops must be positive, got {budget:g}")
    objective = task.objective(net, FlopCounter(budget))
    one = objective.f_flops() + objective.grad_flops()
    if budget < one:
        raise HarnessError(
            f"--max-flops {budget:g} is too small for one evaluation of task {spec.task!r} on a "
            f"{net.n_in}-{net.n_hidden}-{net.n_out} network (f and gradient need {one:,} flops)"
        )
    return task, optimizer, net, objective, budget


def identity(spec: TrainSpec, task, optimizer, net, objective, budget: float) -> dict[str, Any]:
    """The fields that define a training run; its run id is a hash of them."""
    return {
        "seed": spec.seed,
        "task": {"name": spec.task, "params": dict(task.params), "patterns": objective.patterns, "loss": task.loss},
        "network": {**asdict(net), "n_weights": net.n_weights},
        "optimizer": {"name": spec.optimizer, "params": dict(optimizer.params)},
        "budget": {"max_flops": budget},
    }


def run_id(defining: dict[str, Any]) -> str:
    return spec_id(defining, ("task", "network", "optimizer", "seed", "budget"))


def train(spec: TrainSpec, registry: Registry, command: list[str]) -> dict[str, Any]:
    """Run `spec` and return its result document (schema `harness/schemas/train-v1.json`)."""
    registry = registry.recording()  # what the run looks up, for its provenance
    task, optimizer, net, objective, budget = prepare(spec, registry)
    defining = identity(spec, task, optimizer, net, objective, budget)
    w0 = net.initial_weights(np.random.default_rng(np.random.SeedSequence(spec.seed)))
    started_at = datetime.now(timezone.utc).isoformat(timespec="seconds")
    t0, c0 = time.perf_counter(), time.process_time()
    result = optimizer.minimize(objective, w0)
    wall_s, cpu_s = time.perf_counter() - t0, time.process_time() - c0
    return {
        "schema": "poleharness/train",
        "schema_version": 1,
        "run_id": run_id(defining),
        "started_at": started_at,
        "command": list(command),
        "poleharness_version": poleharness.__version__,
        "plugins": registry.versions(),
        "provenance": registry.provenance(task=spec.task, optimizer=spec.optimizer),
        **defining,
        "stop_reason": result.stop_reason,
        "iterations": result.iterations,
        "evaluations": {k: int(objective.evaluations.get(k, 0)) for k in ("f", "grad", "f_and_grad", "hvp")},
        "metrics": {
            "final_error": objective.training_error(result.w),
            "objective": result.f,
            "flops": objective.flops.spent,
            "wall_s": wall_s,
            "cpu_s": cpu_s,
        },
        "curve": result.curve,
        "weights": result.w.tolist(),
        "extras": task.extras(objective, result.w),
    }
