"""The conformance checks of the entries training runs use: optimizers (on the `sin` task) and tasks
(with `gd`), through objectives that audit their charges or turn NaN.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import replace
from functools import cached_property
from typing import Any

import numpy as np

from poleharness.checks.subject import (
    PARTNERS,
    POISON_AFTER,
    TRAIN_EVALUATIONS,
    Failed,
    LedgerCounter,
    Skipped,
    Subject,
    finished,
    ledger_balance,
    within_budget,
)
from poleharness.engine.train import TrainSpec, prepare, train
from poleharness.nn.losses import LOSSES
from poleharness.optimizer import Optimizer
from poleharness.task import TrainingTask


class AuditedObjective:
    """An objective that checks each evaluation charges its declared cost: `f_flops` at a new
    point, `grad_flops` for a gradient not yet taken there, `hvp_flops` per Hv (the caching of
    `poleharness.nn.objective.Objective`); everything else is the wrapped objective's."""

    def __init__(self, inner: Any) -> None:
        self.inner = inner
        self.last: np.ndarray | None = None
        self.has_grad = False
        self.mismatches: list[str] = []
        self.calls = 0

    def __getattr__(self, name: str) -> Any:
        return getattr(self.inner, name)

    def _call(self, what: str, w: np.ndarray, need_grad: bool, extra: int, evaluate: Callable[[], Any]) -> Any:
        fresh = self.last is None or not np.array_equal(self.last, w)
        expected = extra + (self.inner.f_flops() if fresh else 0)
        expected += self.inner.grad_flops() if need_grad and (fresh or not self.has_grad) else 0
        before = self.inner.flops.spent
        result = evaluate()
        charged = self.inner.flops.spent - before
        if fresh:
            self.last, self.has_grad = np.array(w, dtype=np.float64), False
        self.has_grad = self.has_grad or need_grad
        self.calls += 1
        if charged != expected:
            self.mismatches.append(f"{what} charged {charged:,} flops, declared {expected:,}")
        return result

    def f(self, w):
        return self._call("f", w, False, 0, lambda: self.inner.f(w))

    def grad(self, w):
        return self._call("grad", w, True, 0, lambda: self.inner.grad(w))

    def f_and_grad(self, w):
        return self._call("f_and_grad", w, True, 0, lambda: self.inner.f_and_grad(w))

    def hvp(self, w, v):
        return self._call("hvp", w, True, self.inner.hvp_flops(), lambda: self.inner.hvp(w, v))


class PoisonedObjective:
    """An objective whose values and derivatives are NaN after its first `after` evaluations."""

    def __init__(self, inner: Any, after: int = POISON_AFTER) -> None:
        self.inner, self.after, self.calls = inner, after, 0

    def __getattr__(self, name: str) -> Any:
        return getattr(self.inner, name)

    def _maybe(self, value: Any) -> Any:
        self.calls += 1
        if self.calls <= self.after:
            return value
        if isinstance(value, tuple):
            return tuple(self._nan(v) for v in value)
        return self._nan(value)

    @staticmethod
    def _nan(value: Any) -> Any:
        return np.full_like(value, np.nan) if isinstance(value, np.ndarray) else math.nan

    def f(self, w):
        return self._maybe(self.inner.f(w))

    def grad(self, w):
        return self._maybe(self.inner.grad(w))

    def f_and_grad(self, w):
        return self._maybe(self.inner.f_and_grad(w))

    def hvp(self, w, v):
        return self._maybe(self.inner.hvp(w, v))


class TrainingSubject(Subject):
    """Optimizers and tasks: checked through training runs (`poleharness.engine.train.train`)."""

    task: str
    optimizer: str

    def checks(self):
        return super().checks() + [("finite", self.finite), ("budget", self.budget_check),
                                   ("flop-ledger", self.flop_ledger), ("declared-flops", self.declared_flops),
                                   ("nonfinite", self.nonfinite)]

    @cached_property
    def one(self) -> int:
        """Flops of one evaluation of f and its gradient."""
        objective = prepare(TrainSpec(self.task, self.optimizer, max_flops=1e300), self.registry).objective
        return objective.f_flops() + objective.grad_flops()

    def spec(self, **changes: Any) -> TrainSpec:
        return replace(TrainSpec(self.task, self.optimizer, seed=0, max_flops=TRAIN_EVALUATIONS * self.one), **changes)

    def run(self, **changes: Any) -> dict[str, Any]:
        return train(self.spec(**changes), self.registry, self.command)

    def runs(self) -> str:
        d = self.first
        return (f"with {self.partner}: stop {d['stop_reason']}, {d['iterations']} iterations, "
                f"{d['metrics']['flops']:,} flops")

    def finite(self) -> str:
        d = self.first
        if d["stop_reason"] == "nonfinite" or not math.isfinite(d["metrics"]["objective"]):
            raise Failed(f"a run with {self.partner!r} from seed 0 met a non-finite objective after "
                         f"{d['iterations']} iterations")
        return f"final objective {d['metrics']['objective']:.4g}"

    def budget_check(self) -> str:
        spent = self.first["metrics"]["flops"]
        if spent <= self.one:
            raise Skipped("the first run spent only one evaluation")
        limit = max(self.one, spent // 2)
        document = finished(self.run(max_flops=limit), f"a run with {limit:,} flops")
        return within_budget(document, limit, [c["flops"] for c in document["curve"]])

    @cached_property
    def audit(self) -> tuple[LedgerCounter, AuditedObjective]:
        """A training run as `train` does it, on a ledger counter, through an audited objective."""
        prepared = prepare(self.spec(), self.registry)
        task, optimizer, net, budget = prepared.task, prepared.optimizer, prepared.net, prepared.budget
        ledger = LedgerCounter(budget)
        audited = AuditedObjective(task.objective(net, ledger))
        optimizer.minimize(audited, net.initial_weights(np.random.default_rng(np.random.SeedSequence(0))))
        return ledger, audited

    def flop_ledger(self) -> str:
        return ledger_balance(self.audit[0])

    def declared_flops(self) -> str:
        _, audited = self.audit
        if audited.mismatches:
            raise Failed(f"{len(audited.mismatches)} of {audited.calls} evaluations: {audited.mismatches[0]}")
        return f"{audited.calls} evaluations, each charged its declared cost"


class OptimizerSubject(TrainingSubject):
    task = PARTNERS["optimizers"]

    @property
    def optimizer(self) -> str:
        return self.entry.name

    def interface(self) -> str:
        cls = self.obj
        if not (isinstance(cls, type) and issubclass(cls, Optimizer)):
            raise Failed("is not a subclass of poleharness.optimizer.Optimizer")
        if cls.iterate is Optimizer.iterate and cls.minimize is Optimizer.minimize:
            raise Failed("must implement iterate(objective, w0)")
        return "iterate()" if cls.iterate is not Optimizer.iterate else "its own minimize()"

    def nonfinite(self) -> str:
        prepared = prepare(self.spec(), self.registry)
        optimizer, net, objective = prepared.optimizer, prepared.net, prepared.objective
        result = optimizer.minimize(PoisonedObjective(objective), net.initial_weights(np.random.default_rng(0)))
        if result.stop_reason != "nonfinite" and not math.isfinite(result.f):
            raise Failed(f"an objective turning NaN ended the run {result.stop_reason!r} with f = {result.f}")
        return f"an objective turning NaN ends the run ({result.stop_reason})"


class TaskSubject(TrainingSubject):
    optimizer = PARTNERS["tasks"]

    @property
    def task(self) -> str:
        return self.entry.name

    def checks(self):
        return super().checks()[:2] + [("data", self.data)] + super().checks()[2:]

    def interface(self) -> str:
        cls = self.obj
        if not (isinstance(cls, type) and issubclass(cls, TrainingTask)):
            raise Failed("is not a subclass of poleharness.task.TrainingTask")
        if cls.data is TrainingTask.data:
            raise Failed("must implement data() -> (x, t)")
        if cls.loss not in LOSSES:
            raise Failed(f"'loss' must be one of {', '.join(LOSSES)}, got {cls.loss!r}")
        if cls.default_connectivity not in ("layered", "full"):
            raise Failed(f"'default_connectivity' must be layered or full, got {cls.default_connectivity!r}")
        if not (isinstance(cls.default_max_flops, (int, float)) and 0 < cls.default_max_flops < math.inf):
            raise Failed(f"'default_max_flops' must be a positive number, got {cls.default_max_flops!r}")
        return f"{cls.loss} loss"

    def data(self) -> str:
        task = self.obj()
        x, t = task.x, task.t
        for what, a in (("inputs x", x), ("targets t", t)):
            if not isinstance(a, np.ndarray) or a.ndim != 2 or a.shape[0] < 1:
                raise Failed(f"data() must return 2-D arrays (patterns x values); {what} has shape {np.shape(a)}")
            if not np.all(np.isfinite(a)):
                raise Failed(f"data(): {int(np.sum(~np.isfinite(a)))} of the {what} are not finite")
        if x.shape[0] != t.shape[0]:
            raise Failed(f"data(): {x.shape[0]} input patterns but {t.shape[0]} target patterns")
        return f"{x.shape[0]} patterns, {x.shape[1]} inputs, {t.shape[1]} outputs, all finite"

    def nonfinite(self) -> str:
        objective = prepare(TrainSpec(self.task, self.optimizer, max_flops=1e300), self.registry).objective
        w = np.full(objective.n_weights, math.nan)
        values = [objective.f(w), objective.f_and_grad(w)[0], objective.training_error(w)]
        if any(math.isfinite(v) for v in values):
            raise Failed(f"NaN weights gave finite values {values} (f, f_and_grad, training_error)")
        return "NaN weights give NaN values, without an exception"
