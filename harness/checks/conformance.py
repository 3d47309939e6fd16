"""`poleharness check plugin`: conformance checks of a plugin's entries, in the spirit of
Gymnasium's `check_env`, for plugin authors to run in their own CI (docs/plugins.md).

Each entry is exercised with small, bounded runs against a default partner (a plant with the
`linear` learner, a learner on the `barto` plant, an optimizer on the `sin` task, a task with
`gd`, a decoder under `q-boxes`), through the same code paths `run` and `train` use, and checked:

- interface: the class or object has what the guide requires (base class, attributes, methods);
- parameters: defaults validate and construct (a default without a `source` is noted); out-of-range,
  non-finite, mistyped and unknown values are rejected with a one-line `HarnessError`;
- runs: a bounded run with the partner ends without an exception or an "error" stop, and its
  result document is valid;
- determinism: a second run with the same seed gives the same document (timing fields aside);
- kernel-agreement and declared-flops (an online learner with a trial kernel): the compiled and the
  step-by-step paths take the same steps, and the step-by-step path charges, trial by trial, what
  the kernel declares (steps x `flops_per_step`);
- step-agreement (a simulated plant): one state and a batch step alike, and the session agrees;
- budget: under half the flops the first run spent, the run stops on its flop budget and no
  recorded count exceeds it;
- flop-ledger (learners, optimizers, tasks): on a counter that keeps a ledger, the count advances
  only through `charge`, by non-negative whole numbers;
- declared-flops (optimizers, tasks): each objective evaluation charges the objective's declared
  `f_flops`/`grad_flops`/`hvp_flops`;
- finite and nonfinite: good inputs give finite values; NaN fed to the entry (NaN states, a NaN
  force, a NaN objective, NaN weights) ends a trial or a run cleanly, without an exception.

A check that does not apply to an entry is reported as skipped.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, replace
from functools import cached_property
from itertools import islice
from types import MappingProxyType
from typing import Any

import numpy as np

import poleharness
from poleharness.budget import Budget, FlopCounter
from poleharness.decoder import Decoder
from poleharness.engine.run import execute
from poleharness.engine.setup import RunSpec, Setup
from poleharness.engine.train import TrainSpec, prepare, train
from poleharness.engine.trials import stepwise
from poleharness.errors import HarnessError, close_matches
from poleharness.learner import OnlineLearner, PolicySearchLearner
from poleharness.nn.losses import LOSSES
from poleharness.optimizer import Optimizer
from poleharness.params import UNSPECIFIED, Param
from poleharness.plant import Plant, SimulatedPlant, Start
from poleharness.registry.entries import KINDS, Entry, PluginInfo, canonical
from poleharness.registry.manager import Registry
from poleharness.results import validate
from poleharness.task import TrainingTask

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


def select(registry: Registry, target: str) -> list[Entry]:
    """The entries `target` names: a distribution (all its entries), `KIND:NAME`, an entry name
    (of any kind), or a plugin's entry-point name (all it registers). Unknown: a one-line error."""
    every = [e for kind in KINDS for e in (registry.entries[kind][n] for n in registry.names(kind))]
    by_dist = [e for e in every if canonical(e.plugin.distribution) == canonical(target)]
    if by_dist:
        return by_dist
    kind, sep, name = target.partition(":")
    if sep:
        kinds = {k: k for k in KINDS} | {k[:-1]: k for k in KINDS}
        if kind not in kinds:
            raise HarnessError(f"unknown kind {kind!r} in {target!r}{close_matches(kind, kinds)}; known: "
                               f"{', '.join(KINDS)}")
        return [registry.entry(kinds[kind], name)]
    named = [e for e in every if e.name == target] or [e for e in every if e.plugin.name == target]
    if named:
        return named
    known = {e.name for e in every} | {e.plugin.name for e in every} | {e.plugin.distribution for e in every}
    raise HarnessError(f"no distribution, plugin or entry named {target!r}{close_matches(target, known)}; "
                       "`poleharness plugins` and `poleharness list` show what is installed")


def check_entries(registry: Registry, entries: Iterable[Entry], command: list[str],
                  on_entry: Callable[[Entry], None] | None = None) -> list[CheckResult]:
    """Every applicable check of every entry, in order; never raises for a faulty entry."""
    outcomes = []
    for entry in entries:
        if on_entry is not None:
            on_entry(entry)
        subject = SUBJECTS[entry.kind](registry, entry, command)
        for name, method in subject.checks():
            try:
                status, detail = STATUS_OK, method() or ""
            except Failed as exc:
                status, detail = STATUS_FAILED, str(exc)
            except Skipped as exc:
                status, detail = STATUS_SKIPPED, str(exc)
            except Exception as exc:  # the entry's own code failed: that is the finding
                status, detail = STATUS_FAILED, f"raised {type(exc).__name__}: {exc}".strip()
            p = entry.plugin
            outcomes.append(CheckResult(entry.kind, entry.name, p.name, p.distribution, p.version, name, status,
                                        detail))
    return outcomes


# --- helpers -------------------------------------------------------------------------------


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


def _finished(document: dict[str, Any], what: str) -> dict[str, Any]:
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


def _bad_values(p: Param) -> list[Any]:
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


# --- subjects: one per kind --------------------------------------------------------------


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
            for value in _bad_values(p):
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
        return _finished(self.run(), f"a run with {self.partner!r}")

    @property
    def partner(self) -> str:
        return PARTNERS[self.entry.kind]

    def run(self, **changes: Any) -> dict[str, Any]:
        raise NotImplementedError

    def runs(self) -> str:
        document = self.first
        return f"with {self.partner}: stop {document['stop_reason']}, {document['metrics']['flops']:,} flops"

    def determinism(self) -> str:
        again = _finished(self.run(), "a second run")
        found = first_difference(stable(self.first), stable(again))
        if found:
            where, a, b = found
            raise Failed(f"two runs with seed 0 differ at {where}: {a!r} then {b!r}")
        return "same seed, same document"


class ControlSubject(Subject):
    """Plants, learners and decoders: checked through control runs (`poleharness.engine.run.execute`)."""

    plant: str
    learner: str
    learner_params: Mapping[str, Any] = MappingProxyType({})

    @property
    def learner_cls(self) -> Any:
        return self.registry.get("learners", self.learner)

    @property
    def budget(self) -> Budget:
        return SEARCH_BUDGET if issubclass(self.learner_cls, PolicySearchLearner) else ONLINE_BUDGET

    def spec(self, **changes: Any) -> RunSpec:
        spec = RunSpec(plant=self.plant, learner=self.learner, budget=self.budget, seed=0,
                       learner_params=dict(self.learner_params))
        return replace(spec, **changes)

    def run(self, registry: Registry | None = None, **changes: Any) -> dict[str, Any]:
        return execute(self.spec(**changes), registry or self.registry, self.command)


class PlantSubject(ControlSubject):
    learner = PARTNERS["plants"]

    @property
    def plant(self) -> str:
        return self.entry.name

    def checks(self):
        return super().checks()[:2] + [("step-agreement", self.step_agreement), ("finite", self.finite),
                                       ("nonfinite", self.nonfinite)] + super().checks()[2:]

    def interface(self) -> str:
        cls = self.obj
        if not (isinstance(cls, type) and issubclass(cls, Plant)):
            raise Failed("is not a subclass of poleharness.plant.Plant")
        names = getattr(cls, "state_names", None)
        if not isinstance(names, tuple) or not names or not all(isinstance(n, str) for n in names):
            raise Failed("'state_names' must be a non-empty tuple of strings")
        starts = getattr(cls, "starts", None)
        if not isinstance(starts, Mapping) or not starts:
            raise Failed("'starts' must be a non-empty mapping of names to poleharness.plant.Start")
        for key, start in starts.items():
            if not isinstance(start, Start) or (start.state is not None and len(start.state) != len(names)):
                raise Failed(f"start {key!r} is not a Start with {len(names)} state values")
        if "dt" not in {p.name for p in cls.parameters}:
            raise Failed("has no 'dt' parameter (the time step, s)")
        plant = cls()
        session = plant.session()
        if not (callable(getattr(session, "reset", None)) and callable(getattr(session, "apply", None))):
            raise Failed("session() must return an object with reset(start) and apply(u)")
        if not isinstance(plant, SimulatedPlant):
            return "live plant (session only)"
        bounds = np.asarray(plant.bounds)
        if bounds.shape != (len(names), 2):
            raise Failed(f"'bounds' must have shape ({len(names)}, 2), got {bounds.shape}")
        if not (isinstance(plant.p, np.ndarray) and plant.p.dtype == np.float64 and plant.p.ndim == 1):
            raise Failed("packed() must return a 1-D float64 array")
        for method in ("step_one", "step_rows"):
            if not callable(getattr(cls, method, None)):
                raise Failed(f"a simulated plant needs '{method}'")
        if not hasattr(cls.step_one, "py_func"):
            return "simulated plant; step_one is plain Python (not numba-compiled): it runs step by step, slowly"
        return "simulated plant, compiled step_one"

    def _fixed_states(self, plant: Plant) -> list[tuple[str, np.ndarray]]:
        rng = np.random.default_rng(0)
        return [(k, s.draw(rng, len(plant.state_names))) for k, s in plant.starts.items()]

    def step_agreement(self) -> str:
        plant = self.obj()
        if not isinstance(plant, SimulatedPlant):
            raise Skipped("a live plant has only the session")
        starts = self._fixed_states(plant)
        states = np.array([s for _, s in starts for _ in range(3)])
        forces = np.tile([-10.0, 0.0, 10.0], len(starts))
        batch = plant.step(states, forces)
        for i, (state, u) in enumerate(zip(states, forces, strict=True)):
            one = plant.step(state, u)
            session = plant.session()
            session.reset(state)
            via_session, _ = session.apply(u)
            for what, other in (("a batch row", batch[i]), ("the session", via_session)):
                if not np.allclose(one, other, rtol=1e-12, atol=0.0, equal_nan=True):
                    raise Failed(f"step of {state.tolist()} with u={u:g}: one state gives {one.tolist()}, "
                                 f"{what} {np.asarray(other).tolist()}")
        return f"{len(states)} states: one state, a batch and the session agree"

    def finite(self) -> str:
        plant = self.obj()
        for name, state in self._fixed_states(plant):
            session = plant.session()
            session.reset(state)
            after, _ = session.apply(0.0)
            if not np.all(np.isfinite(after)):
                raise Failed(f"one step from start {name!r} with u=0 gave the non-finite state "
                             f"{np.asarray(after).tolist()}")
        return "one step from every start is finite"

    def nonfinite(self) -> str:
        plant = self.obj()
        name, state = self._fixed_states(plant)[0]
        session = plant.session()
        session.reset(state)
        after, collapsed = session.apply(math.nan)
        if not np.all(np.isfinite(after)) and not collapsed:
            raise Failed("a NaN force gave a non-finite state that apply() did not report as a collapse")
        if isinstance(plant, SimulatedPlant) and not plant.failed(np.full(len(plant.state_names), math.nan)):
            raise Failed("failed() does not count a NaN state as a collapse")
        return "a NaN force ends the trial" if collapsed else "a NaN force is ignored"


class LearnerSubject(ControlSubject):
    plant = PARTNERS["learners"]

    @property
    def learner(self) -> str:
        return self.entry.name

    def checks(self):
        return super().checks() + [("kernel-agreement", self.kernel_agreement),
                                   ("declared-flops", self.declared_flops), ("budget", self.budget_check),
                                   ("flop-ledger", self.flop_ledger), ("nonfinite", self.nonfinite)]

    def interface(self) -> str:
        cls = self.obj
        if not (isinstance(cls, type) and issubclass(cls, (OnlineLearner, PolicySearchLearner))):
            raise Failed("is not a subclass of poleharness.learner.OnlineLearner or PolicySearchLearner")
        for attr in ("default_max_steps", "default_max_trials"):
            value = getattr(cls, attr, None)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise Failed(f"'{attr}' must be a positive integer, got {value!r}")
        if not isinstance(cls.default_start, str):
            raise Failed(f"'default_start' must be a start name, got {cls.default_start!r}")
        if issubclass(cls, PolicySearchLearner):
            for method in ("propose", "tell"):
                if getattr(cls, method) is getattr(PolicySearchLearner, method):
                    raise Failed(f"a policy-search learner must implement {method}()")
            return f"policy search over {self.construct().n_params} regulator parameters"
        if cls.act is OnlineLearner.act:
            raise Failed("an online learner must implement act(state)")
        return "online learner" + (", with a trial kernel" if self.kernel is not None else "")

    def construct(self, **overrides: Any) -> Any:
        plant = self.registry.get("plants", self.plant)()
        return self.obj(plant, np.random.default_rng(0), FlopCounter(), self.registry, **overrides)

    @cached_property
    def kernel(self) -> Any:
        if not issubclass(self.obj, OnlineLearner):
            return None
        learner = self.construct()
        return learner.trial_kernel(learner.plant) if isinstance(learner.plant, SimulatedPlant) else None

    @cached_property
    def stepwise(self) -> dict[str, Any]:
        """The run of `first` with the trial kernel switched off (the step-by-step path)."""
        if self.kernel is None:
            raise Skipped("policy search: the harness runs the regulator" if issubclass(self.obj, PolicySearchLearner)
                          else "no trial kernel")
        cls = self.obj
        plain = type(cls.__name__, (cls,), {"trial_kernel": lambda self, plant: None, "__module__": cls.__module__})
        return _finished(self.run(with_entry(self.registry, "learners", plain)), "the step-by-step run")

    def kernel_agreement(self) -> str:
        stepwise = self.stepwise
        for a, b in zip(self.first["trials"], stepwise["trials"], strict=False):
            if (a["steps"], a["ended"]) != (b["steps"], b["ended"]):
                raise Failed(f"trial {a['trial']}: the kernel took {a['steps']} steps ({a['ended']}), "
                             f"the step-by-step path {b['steps']} ({b['ended']})")
        if len(self.first["trials"]) != len(self.stepwise["trials"]):
            raise Failed(f"the kernel ran {len(self.first['trials'])} trials, the step-by-step path "
                         f"{len(self.stepwise['trials'])}")
        return f"{len(self.first['trials'])} trials alike on both paths"

    def declared_flops(self) -> str:
        stepwise = self.stepwise
        declared = self.kernel.flops_per_step
        before_a = before_b = 0
        for a, b in zip(self.first["trials"], stepwise["trials"], strict=False):
            spent_a, spent_b = a["flops"] - before_a, b["flops"] - before_b
            if spent_a != spent_b:
                raise Failed(f"trial {a['trial']}: {b['steps']} steps charged {spent_b:,} flops step by step, "
                             f"but the kernel declares {declared} per step ({spent_a:,})")
            before_a, before_b = a["flops"], b["flops"]
        return f"{declared} flops per step on both paths"

    def budget_check(self) -> str:
        spent = self.first["metrics"]["flops"]
        if spent < 2:
            raise Skipped("charges no flops")
        limit = spent // 2
        document = _finished(self.run(budget=replace(self.budget, max_flops=limit)), f"a run with {limit:,} flops")
        return _within_budget(document, limit, [t["flops"] for t in document["trials"]])

    def flop_ledger(self) -> str:
        """Trials driven step by step (online) or through the regulator (policy search) with the
        learner charging a ledger counter."""
        plant = self.registry.get("plants", self.plant)()
        ledger = LedgerCounter()
        rng = np.random.default_rng(0)
        learner = self.obj(plant, np.random.default_rng(1), ledger, self.registry)
        start_name = self.obj.default_start
        for _ in range(self.budget.max_trials):
            start = plant.start(start_name).draw(rng, len(plant.state_names))
            if isinstance(learner, PolicySearchLearner):
                if learner.converged:
                    break
                params = learner.propose()
                learner.tell(params, learner.regulator.trial(plant, params, start, self.budget.max_steps)[0])
            else:
                setup = Setup(self.spec(), plant, learner, start_name, ledger, rng)
                for _ in islice(stepwise(setup, start), self.budget.max_steps):
                    pass
        return _ledger_balance(ledger)

    def nonfinite(self) -> str:
        base = self.registry.get("plants", self.plant)
        diverging = _diverging(base)
        document = _finished(self.run(with_entry(self.registry, "plants", diverging), plant=diverging.name),
                             "a run into NaN states")
        ended = {t["ended"] for t in document["trials"]}
        if ended != {"collapse"}:
            raise Failed(f"trials into NaN states ended {sorted(ended)}, not as collapses")
        return f"{len(document['trials'])} trials into NaN states, each a collapse"


def _diverging(base: type) -> type:
    """A copy of plant class `base` without bounds, whose every start overflows to NaN at once."""
    starts = {k: Start(k, "overflows to NaN at the first step", DIVERGING_STATE) for k in base.starts}

    def __init__(self, **overrides: Any) -> None:
        base.__init__(self, **overrides)
        self.bounds = np.tile([-np.inf, np.inf], (len(self.state_names), 1))

    return type("Diverging", (base,), {"name": "check-diverging", "starts": MappingProxyType(starts),
                                       "__init__": __init__, "__module__": __name__})


def _within_budget(document: dict[str, Any], limit: int, counts: list[int]) -> str:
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


class DecoderSubject(ControlSubject):
    plant, learner = PARTNERS["learners"], PARTNERS["decoders"]

    @property
    def learner_params(self) -> Mapping[str, Any]:
        return {"decoder": self.entry.name}

    def checks(self):
        inherited = super().checks()
        return inherited[:1] + [("box-range", self.box_range), ("nonfinite", self.nonfinite)] + inherited[2:]

    def interface(self) -> str:
        if not isinstance(self.obj, Decoder):
            raise Failed("is not an instance of poleharness.decoder.Decoder")
        return f"{self.obj.n_boxes} boxes"

    def box_range(self) -> str:
        decoder = self.obj
        low, high = np.array(decoder.low), np.array(decoder.high)
        scale = np.where(np.isfinite(high), np.abs(high), 3.0)
        states = np.random.default_rng(0).uniform(-1.5, 1.5, (500, len(low))) * scale
        for state in states:
            box = decoder.box(state)
            inside = bool(np.all((low < state) & (state < high)))
            if not -1 <= box < decoder.n_boxes or (inside and box < 0):
                raise Failed(f"box({state.tolist()}) = {box}, not a box of {decoder.n_boxes}"
                             + (" (the state is inside the bounds)" if inside else ""))
        return f"{len(states)} states, each in one of {decoder.n_boxes} boxes or outside the bounds"

    def nonfinite(self) -> str:
        box = self.obj.box([math.nan] * len(self.obj.edges))
        if box != -1:
            raise Failed(f"a NaN state is in box {box}, not in no box (-1)")
        return "a NaN state is in no box"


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


def _ledger_balance(ledger: LedgerCounter) -> str:
    """Whether `ledger` was advanced only through `charge`, by non-negative whole numbers."""
    if ledger.bad:
        raise Failed(f"charge() was called with amounts that are not non-negative whole numbers: {ledger.bad[:3]}")
    if ledger.spent != ledger.charged:
        raise Failed(f"the counter reads {ledger.spent:,} flops but charge() was asked for {ledger.charged:,}: "
                     "it was advanced outside its charging methods")
    return f"{ledger.charged:,} flops, all through charge()"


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
        document = _finished(self.run(max_flops=limit), f"a run with {limit:,} flops")
        return _within_budget(document, limit, [c["flops"] for c in document["curve"]])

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
        return _ledger_balance(self.audit[0])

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


SUBJECTS: dict[str, type[Subject]] = {"plants": PlantSubject, "learners": LearnerSubject,
                                      "optimizers": OptimizerSubject,
                                      "tasks": TaskSubject, "decoders": DecoderSubject}
