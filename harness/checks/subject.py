"""What every conformance check shares: the partners and budgets of its bounded runs, a check's
result (ok, FAILED, skipped: `Failed` and `Skipped` say why), comparing two result documents, a
registry with one scratch entry added, the flop ledger and budget tests, and `Subject`, an entry
under test with its checks.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from functools import cached_property
from typing import Any

import numpy as np

import poleharness
from poleharness.budget import Budget, FlopCounter
from poleharness.errors import HarnessError
from poleharness.params import UNSPECIFIED, Param
from poleharness.registry.entries import Entry, PluginInfo
from poleharness.registry.manager import Registry
from poleharness.results import validate

#: The entry each kind is run with.
PARTNERS = {"plants": "linear", "learners": "barto", "optimizers": "sin", "tasks": "gd", "decoders": "q-boxes"}
#: Fields of a result document that measure time, not behaviour (ignored by `determinism`).
VOLATILE = frozenset({"started_at", "wall_s", "cpu_s", "digest"})
#: Budgets of the bounded runs: online learners, policy search, training (in evaluations).
ONLINE_BUDGET = Budget(max_trials=3, max_steps=200)
SEARCH_BUDGET = Budget(max_trials=8, max_steps=200)
TRAIN_EVALUATIONS = 12
#: The start state of the diverging partner: theta_dot^2 overflows, so its first step is NaN.
DIVERGING_STATE = (0.0, 1e200, 0.0, 0.0)
#: Objective evaluations before the poisoned objective of `nonfinite` returns NaN.
POISON_AFTER = 3
#: Who the checker's own scratch entries (the diverging partner) come from.
CHECKER = PluginInfo("check", "poleharness", poleharness.__version__, "poleharness.checks.conformance")

STATUS_OK, STATUS_FAILED, STATUS_SKIPPED = "ok", "FAILED", "skipped"


@dataclass(frozen=True)
class CheckResult:
    """One row of the report: which entry, which check, its status and what was found."""

    kind: str
    name: str
    plugin: str
    distribution: str
    version: str
    check: str
    status: str
    detail: str

    @property
    def entry(self) -> str:
        return f"{self.kind[:-1]} {self.name}"

    def record(self) -> dict[str, str]:
        return {"entry": self.entry, **self.__dict__}


class Failed(Exception):
    """A check found a fault; the message says what."""


class Skipped(Exception):
    """A check does not apply to this entry; the message says why."""


def stable(document: Any) -> Any:
    """A document without its timing fields (`VOLATILE`), for comparing runs."""
    if isinstance(document, Mapping):
        return {k: stable(v) for k, v in document.items() if k not in VOLATILE}
    if isinstance(document, list):
        return [stable(v) for v in document]
    return document


def first_difference(a: Any, b: Any, pointer: str = "") -> tuple[str, Any, Any] | None:
    """The JSON pointer of the first place two documents differ, with both values; None if equal."""
    if isinstance(a, Mapping) and isinstance(b, Mapping):
        for key in sorted(set(a) | set(b), key=str):
            if key not in a or key not in b:
                return f"{pointer}/{key}", a.get(key, "(absent)"), b.get(key, "(absent)")
            found = first_difference(a[key], b[key], f"{pointer}/{key}")
            if found:
                return found
        return None
    if isinstance(a, list) and isinstance(b, list):
        for i, (x, y) in enumerate(zip(a, b, strict=False)):
            found = first_difference(x, y, f"{pointer}/{i}")
            if found:
                return found
        return None if len(a) == len(b) else (f"{pointer}/length", len(a), len(b))
    same = a == b or (isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b))
    return None if same else (pointer or "/", a, b)


def finished(document: dict[str, Any], what: str) -> dict[str, Any]:
    """`document`, checked: valid, and not ended by an error (which names the exception)."""
    if document.get("stop_reason") == "error":
        error = document.get("error") or {}
        raise Failed(f"{what} ended in an error: {error.get('type', '?')}: {error.get('message', '')}")
    validate(document)
    return document


def with_entry(registry: Registry, kind: str, obj: Any) -> Registry:
    """A copy of `registry` in which `obj` is registered under its name (replacing any entry)."""
    scratch = copy.copy(registry)
    scratch.entries = {k: dict(v) for k, v in registry.entries.items()}
    current = registry.entries[kind].get(obj.name)
    scratch.entries[kind][obj.name] = Entry(kind, obj.name, obj, current.plugin if current else CHECKER)
    return scratch


def bad_values(p: Param) -> list[Any]:
    """Values `p` must reject: out of its range or choices, non-finite, of the wrong type."""
    bad: list[Any] = []
    if p.kind in (int, float):
        if p.low is not None:
            bad.append(p.low if p.low_open else p.low - max(1, abs(p.low)))
        if p.high is not None:
            bad.append(p.high if p.high_open else p.high + max(1, abs(p.high)))
        bad += [math.nan, "not-a-number"] + ([0.5] if p.kind is int else [])
    elif p.kind is bool:
        bad.append(2)
    elif p.choices is not None:
        bad.append("no-such-choice")
    return [p.kind(v) if p.kind is int and isinstance(v, float) and v.is_integer() else v for v in bad]


class LedgerCounter(FlopCounter):
    """A flop counter that also sums what `charge` was asked for, and notes bad amounts."""

    def __init__(self, limit: float | None = None) -> None:
        super().__init__(limit)
        self.charged = 0
        self.bad: list[Any] = []

    def charge(self, flops: int) -> None:
        if isinstance(flops, bool) or not isinstance(flops, (int, np.integer)) or flops < 0:
            self.bad.append(flops)
        super().charge(flops)
        self.charged += flops


def ledger_balance(ledger: LedgerCounter) -> str:
    """Whether `ledger` was advanced only through `charge`, by non-negative whole numbers."""
    if ledger.bad:
        raise Failed(f"charge() was called with amounts that are not non-negative whole numbers: {ledger.bad[:3]}")
    if ledger.spent != ledger.charged:
        raise Failed(f"the counter reads {ledger.spent:,} flops but charge() was asked for {ledger.charged:,}: "
                     "it was advanced outside its charging methods")
    return f"{ledger.charged:,} flops, all through charge()"


def within_budget(document: dict[str, Any], limit: int, counts: list[int]) -> str:
    """A run under a flop budget of `limit`: no count recorded exceeds it, and the counts never go
    down. A run that did not need the budget is no failure of this check: a deterministic entry
    repeats its first run up to the cut, so only one that is not (the determinism check's
    failure) can stop before it."""
    spent = document["metrics"]["flops"]
    if spent > limit or any(c > limit for c in counts):
        raise Failed(f"recorded {max([spent, *counts]):,} flops against a budget of {limit:,}")
    if any(later < earlier for earlier, later in zip(counts, counts[1:], strict=False)):
        raise Failed(f"the cumulative flop count went down: {counts}")
    if document["stop_reason"] != "flops":
        return (f"within a budget of {limit:,} flops (half of the first run's): it stopped "
                f"{document['stop_reason']!r} at {spent:,}, before needing it")
    return f"stopped on a budget of {limit:,} flops at {spent:,}"


class Subject:
    """The checks of one entry; each check method returns a detail or raises Failed/Skipped."""

    def __init__(self, registry: Registry, entry: Entry, command: list[str]) -> None:
        self.registry, self.entry, self.obj, self.command = registry, entry, entry.obj, command
        self.owner = f"{entry.kind[:-1]} {entry.name!r}"

    def checks(self) -> list[tuple[str, Callable[[], str | None]]]:
        return [("interface", self.interface), ("parameters", self.parameters), ("runs", self.runs),
                ("determinism", self.determinism)]

    def interface(self) -> str | None:
        raise NotImplementedError

    def construct(self, **overrides: Any) -> Any:
        return self.obj(**overrides)

    def parameters(self) -> str:
        params = getattr(self.obj, "parameters", ())
        names = [p.name for p in params]
        if len(set(names)) != len(names):
            raise Failed(f"parameter names repeat: {names}")
        for p in params:
            try:
                p.validate(p.default, self.owner)
            except HarnessError as exc:
                raise Failed(f"a default does not validate: {exc}") from None
        self.construct()
        accepted = []
        for p in params:
            for value in bad_values(p):
                try:
                    self.construct(**{p.name: value})
                except HarnessError:
                    continue
                accepted.append(f"{p.name}={value!r}")
        try:
            self.construct(no_such_parameter=1.0)
            accepted.append("no_such_parameter=1.0")
        except HarnessError:
            pass
        if accepted:
            raise Failed("accepted bad values: " + ", ".join(accepted))
        if not params:
            return "no parameters; an unknown name is rejected"
        unsourced = [p.name for p in params if p.source == UNSPECIFIED]
        note = f"; no source for the default of {', '.join(unsourced)}" if unsourced else ""
        return f"{len(params)} defaults valid; bad values and unknown names rejected{note}"

    @cached_property
    def first(self) -> dict[str, Any]:
        return finished(self.run(), f"a run with {self.partner!r}")

    @property
    def partner(self) -> str:
        return PARTNERS[self.entry.kind]

    def run(self, **changes: Any) -> dict[str, Any]:
        raise NotImplementedError

    def runs(self) -> str:
        document = self.first
        return f"with {self.partner}: stop {document['stop_reason']}, {document['metrics']['flops']:,} flops"

    def determinism(self) -> str:
        again = finished(self.run(), "a second run")
        found = first_difference(stable(self.first), stable(again))
        if found:
            where, a, b = found
            raise Failed(f"two runs with seed 0 differ at {where}: {a!r} then {b!r}")
        return "same seed, same document"
