"""Network optimizers (chapter 3): the base class, the result, and helpers they share.

An optimizer's `iterate(objective, w0)` is a generator that yields `(w, f)` after its first
evaluation at w0 and after every iteration. `minimize` drives it and hands every yield to a
`Progress`, the harness's own record and budget check, which stops the run when the objective's
flop budget would be exceeded (the evaluation that would exceed it is refused, so the budget
holds), after `max_iterations` iterations, after `max_wall_s` seconds, when the generator ends
(converged), or when f stops being finite. Optimizers charge their own vector arithmetic with
`poleharness.budget`'s counts.

What the harness checks after every iteration, whatever the optimizer does:
- the flop total never decreases and never exceeds the budget (`poleharness.budget.FlopAudit`),
  and the objective keeps the counter it was given; otherwise `BudgetViolation`;
- an optimizer that makes no charge for `STALL_ITERATIONS` consecutive iterations (no evaluation,
  no arithmetic: it would never reach the flop budget) ends in `BudgetViolation` when the run has
  no wall or iteration budget to end it; with either budget it simply runs until that budget.
- The curve stays bounded: at most `CURVE_POINTS` points however many iterations run (`Curve`).
The checks run between iterations: one iteration that never returns cannot be stopped in-process.
An exception from the optimizer (or `BudgetViolation`) propagates out of `minimize`; the caller's
`Progress` still holds what was recorded until then (a training run writes it as an error).
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from poleharness.budget import BudgetViolation, FlopAudit, FlopBudgetExhausted, FlopCounter, dot
from poleharness.nn.objective import Objective
from poleharness.params import Param, resolve

#: The most points a curve keeps (see `Curve`).
CURVE_POINTS = 2000
#: Iterations without a charge after which an otherwise unbounded run is ended (see the module).
STALL_ITERATIONS = 10_000


@dataclass
class OptimizeResult:
    """Final weights and value, and the curve after every iteration (iteration 0 = the start)."""

    w: np.ndarray
    f: float
    iterations: int
    stop_reason: str  # flops, iterations, wall, converged or nonfinite
    curve: list[dict[str, float]] = field(default_factory=list)


class StopOptimizing(Exception):
    """Raised by `Progress.record` when a budget or a non-finite value ends the run."""

    def __init__(self, reason: str) -> None:
        super().__init__(reason)
        self.reason = reason


class Curve:
    """The curve of (iteration, flops, objective, training error), thinned to at most `limit` points.

    Every point is kept until `limit` are held; when one more arrives, every other point is
    dropped and the stride doubles, so the curve keeps the iterations that are multiples of the
    stride — evenly spaced, iteration 0 always among them — plus the last point. A run of at most
    `limit` points keeps its whole curve. The training error (an uncharged forward pass) is
    computed only for the points kept.
    """

    def __init__(self, objective: Objective, limit: int) -> None:
        self.objective, self.limit = objective, limit
        self.points: list[dict[str, float]] = []
        self.stride = 1
        self.last: tuple[int, int, float, np.ndarray] | None = None

    def add(self, iteration: int, flops: int, f: float, w: np.ndarray) -> None:
        if len(self.points) == self.limit:  # full: this point and the kept ones would not fit
            self.points = self.points[::2]
            self.stride *= 2
        if iteration % self.stride == 0:
            self.points.append(self._point(iteration, flops, f, w))
            self.last = None
        else:
            self.last = (iteration, flops, f, w)

    def _point(self, iteration: int, flops: int, f: float, w: np.ndarray) -> dict[str, float]:
        return {"iteration": iteration, "flops": flops, "objective": f,
                "training_error": self.objective.training_error(w)}

    def to_list(self) -> list[dict[str, float]]:
        return self.points + ([self._point(*self.last)] if self.last is not None else [])


class Progress:
    """The harness's record of one minimisation and its check after every iteration (see the module)."""

    def __init__(self, objective: Objective, w0: np.ndarray, max_iterations: int | None = None,
                 max_wall_s: float | None = None) -> None:
        self.objective, self.flops = objective, objective.flops
        self.audit = FlopAudit(objective.flops)
        self.max_iterations, self.max_wall_s = max_iterations, max_wall_s
        self.w, self.f, self.iterations = np.array(w0, dtype=np.float64), math.nan, -1
        self.curve = Curve(objective, CURVE_POINTS)
        self.charged_at, self.t0 = 0, time.perf_counter()

    @property
    def spent(self) -> int:
        """The flop total as last checked."""
        return self.audit.spent

    def check(self) -> int:
        """The checked flop total; `BudgetViolation` when the counter was tampered with (`record`
        does the same inline: it runs after every iteration of every inner optimizer)."""
        if self.objective.flops is not self.flops:
            raise BudgetViolation("the objective's flop counter was replaced")
        return self.audit.check()

    def record(self, w: np.ndarray, f: float) -> None:
        """Check and record one yield; raise `StopOptimizing` when a budget ends the run."""
        before = self.audit.spent
        if self.objective.flops is not self.flops:
            raise BudgetViolation("the objective's flop counter was replaced")
        spent = self.audit.check()
        if not math.isfinite(f):
            raise StopOptimizing("nonfinite")
        self.iterations += 1
        self.w, self.f = np.array(w, dtype=np.float64), float(f)
        self.curve.add(self.iterations, spent, self.f, self.w)
        if spent > before:
            self.charged_at = self.iterations
        if self.max_iterations is not None and self.iterations >= self.max_iterations:
            raise StopOptimizing("iterations")
        if self.max_wall_s is not None and time.perf_counter() - self.t0 >= self.max_wall_s:
            raise StopOptimizing("wall")
        unlimited = self.max_iterations is None and self.max_wall_s is None
        if unlimited and self.iterations - self.charged_at >= STALL_ITERATIONS:
            raise BudgetViolation(f"the optimizer made no evaluation (no flop charge) in {STALL_ITERATIONS:,} "
                                  "iterations; "
                                  "give --max-iterations or --max-wall-s to bound it")

    def result(self, stop_reason: str) -> OptimizeResult:
        return OptimizeResult(self.w, self.f, max(self.iterations, 0), stop_reason, self.curve.to_list())


class Optimizer:
    """Base of registered optimizers; configured by `__init__(**overrides)` of `parameters`.

    An optimizer writes `iterate`; one that must drive its own loop (the scipy references) may
    override `minimize`, with the same signature, handing every iterate to `progress.record`.
    """

    name: ClassVar[str]
    description: ClassVar[str]
    parameters: ClassVar[tuple[Param, ...]] = ()
    #: Named sets of parameter values (`poleharness.preset`), e.g. {"thesis": {}}.
    presets: ClassVar[Mapping[str, Mapping[str, Any]]] = {}

    def __init__(self, **overrides: Any) -> None:
        self.params = resolve(self.parameters, overrides, f"optimizer {self.name!r}")

    def iterate(self, objective: Objective, w0: np.ndarray) -> Iterator[tuple[np.ndarray, float]]:
        raise NotImplementedError

    def minimize(self, objective: Objective, w0: np.ndarray, max_iterations: int | None = None,
                 progress: Progress | None = None) -> OptimizeResult:
        """Drive `iterate` to a stop (see the module); `progress` (else a new one with
        `max_iterations`) records and checks every iteration."""
        progress = progress if progress is not None else Progress(objective, w0, max_iterations)
        steps = self.iterate(objective, progress.w.copy())
        stop = "converged"
        try:
            for w, f in steps:
                progress.record(w, f)
        except StopOptimizing as stopped:
            stop = stopped.reason
        except FlopBudgetExhausted:
            stop = "flops"
        finally:
            steps.close()
        return progress.result(stop)


def default_step(g: np.ndarray, flops: FlopCounter) -> float:
    """The default step size of eq 3.17, eta = 0.01 / |g(1)| (eq 3.18's Euclidean norm)."""
    flops.charge(dot(g.size) + 2)  # squared norm, square root, division
    norm = float(np.sqrt(g @ g))
    return 0.01 / norm if norm > 0 else 0.01
