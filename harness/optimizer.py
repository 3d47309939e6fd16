"""Network optimizers (chapter 3): the base class, the result, and helpers they share.

An optimizer's `iterate(objective, w0)` is a generator that yields `(w, f)` after its first
evaluation at w0 and after every iteration. `minimize` drives it: it records the curve of
(cumulative flops, objective, training error) at every yield and stops when the objective's flop
budget would be exceeded (the evaluation that would exceed it is refused, so the budget holds),
after `max_iterations`, when the generator ends (converged), or when f stops being finite.
Optimizers charge their own vector arithmetic with `poleharness.budget`'s counts.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from poleharness.budget import FlopBudgetExhausted, FlopCounter, dot
from poleharness.nn.objective import Objective
from poleharness.params import Param, resolve


@dataclass
class OptimizeResult:
    """Final weights and value, and the curve after every iteration (iteration 0 = the start)."""

    w: np.ndarray
    f: float
    iterations: int
    stop_reason: str  # flops, iterations, converged or nonfinite
    curve: list[dict[str, float]] = field(default_factory=list)


class Optimizer:
    """Base of registered optimizers; configured by `__init__(**overrides)` of `parameters`."""

    name: ClassVar[str]
    description: ClassVar[str]
    parameters: ClassVar[tuple[Param, ...]] = ()

    def __init__(self, **overrides: Any) -> None:
        self.params = resolve(self.parameters, overrides, f"optimizer {self.name!r}")

    def iterate(self, objective: Objective, w0: np.ndarray) -> Iterator[tuple[np.ndarray, float]]:
        raise NotImplementedError

    def minimize(self, objective: Objective, w0: np.ndarray, max_iterations: int | None = None) -> OptimizeResult:
        last_w, last_f = np.array(w0, dtype=np.float64), math.nan
        curve: list[dict[str, float]] = []
        stop = "converged"
        steps = self.iterate(objective, last_w.copy())
        try:
            for w, f in steps:
                if not math.isfinite(f):
                    stop = "nonfinite"
                    break
                last_w, last_f = np.array(w), float(f)
                curve.append({
                    "iteration": len(curve), "flops": objective.flops.spent,
                    "objective": last_f, "training_error": objective.training_error(last_w),
                })
                if max_iterations is not None and len(curve) > max_iterations:
                    stop = "iterations"
                    break
        except FlopBudgetExhausted:
            stop = "flops"
        finally:
            steps.close()
        return OptimizeResult(last_w, last_f, max(len(curve) - 1, 0), stop, curve)

def default_step(g: np.ndarray, flops: FlopCounter) -> float:
    """The default step size of eq 3.17, eta = 0.01 / |g(1)| (eq 3.18's Euclidean norm)."""
    flops.charge(dot(g.size) + 2)  # squared norm, square root, division
    norm = float(np.sqrt(g @ g))
    return 0.01 / norm if norm > 0 else 0.01
