"""The trial loop: plant + learner + seed + budget -> a run result document.

A trial starts at the learner's (or the given) start state and ends at a collapse (the state
leaves the plant's bounds, or becomes NaN) or when it has lasted `max_steps` steps, which is a
success. A trial's length in steps counts every force applied, the one that caused a collapse
included (Gymnasium's episode length). The run stops at its first success, after `max_trials`
trials, or when its flop or wall-time budget is spent; `stop_reason` says which.
"""

from __future__ import annotations

import hashlib
import json
import time
from itertools import islice
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, field
from datetime import datetime, timezone
from typing import Any

import numpy as np

import poleharness
from poleharness.budget import Budget, FlopBudgetExhausted, FlopCounter
from poleharness.errors import HarnessError
from poleharness.learner import OnlineLearner, PolicySearchLearner
from poleharness.plant import Plant, SimulatedPlant
from poleharness.decoder import Decoder
from poleharness.registry import PluginInfo, Registry

#: The provider recorded for what a task file defines (its decoders).
TASK_FILE = PluginInfo(name="task-file", distribution="task-file", version="-", module="-")

#: How often (in steps) a step-by-step trial checks the wall-time budget.
WALL_CHECK_STEPS = 4096


@dataclass(frozen=True)
class RunSpec:
    """Everything that defines a run; plain data, so it can be serialised and run elsewhere."""

    plant: str
    learner: str
    budget: Budget
    seed: int = 0
    start: str | None = None
    plant_params: Mapping[str, Any] = field(default_factory=dict)
    learner_params: Mapping[str, Any] = field(default_factory=dict)
    #: Decoders a task file defines, name -> edges in appendix D's units (see poleharness.decoder).
    decoders: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    #: Stop at the first successful trial (False: use every trial, e.g. to sample policies).
    stop_on_success: bool = True


@dataclass(frozen=True)
class Trial:
    """One trial's outcome: `ended` is collapse, max_steps, flops or wall; `flops` is cumulative;
    `policy` the regulator parameters of a policy-search trial."""

    trial: int
    steps: int
    seconds: float
    flops: int
    ended: str
    start_state: list[float]
    policy: list[float] | None = None

    def record(self) -> dict[str, Any]:
        out = dict(self.__dict__)
        if self.policy is None:
            del out["policy"]
        return out


@dataclass
class Setup:
    """A spec resolved through the registry: configured plant and learner, seeded generators."""

    spec: RunSpec
    plant: Plant
    learner: OnlineLearner | PolicySearchLearner
    start_name: str
    flops: FlopCounter
    start_rng: np.random.Generator


def setup(spec: RunSpec, registry: Registry) -> Setup:
    """Resolve names and parameters (every user error surfaces here, before any work)."""
    if isinstance(spec.seed, bool) or not isinstance(spec.seed, int) or spec.seed < 0:
        raise HarnessError(f"--seed must be a non-negative integer, got {spec.seed!r}")
    for name, table in spec.decoders.items():
        registry.add("decoders", Decoder.from_table(name, f"defined in a task file: {dict(table)}", table), TASK_FILE)
    plant_cls = registry.get("plants", spec.plant)
    learner_cls = registry.get("learners", spec.learner)
    plant = plant_cls(**spec.plant_params)
    start_name = spec.start if spec.start is not None else learner_cls.default_start
    plant.start(start_name)
    start_seq, learner_seq = np.random.SeedSequence(spec.seed).spawn(2)
    flops = FlopCounter(spec.budget.max_flops)
    learner = learner_cls(plant, np.random.default_rng(learner_seq), flops, registry, **spec.learner_params)
    return Setup(spec, plant, learner, start_name, flops, np.random.default_rng(start_seq))


def stepwise(s: Setup, start: np.ndarray) -> Iterator[tuple[float, np.ndarray, bool]]:
    """Drive one trial through the plant's session shape: yields (u, next state, collapsed).

    Ends after a collapsing step, or at once if `start` is already out of bounds. The learner
    learns from each step before it is yielded; `FlopBudgetExhausted` propagates to the caller.
    """
    session = s.plant.session()
    state = session.reset(start)
    s.learner.start_trial(state)
    if s.plant.failed(state):
        return
    while True:
        u = float(s.learner.act(state))
        state, failed = session.apply(u)
        s.learner.learn(-1.0 if failed else 0.0, state, failed)
        yield u, state, failed
        if failed:
            return


def _stepwise_trial(s: Setup, start: np.ndarray, max_steps: int, deadline: float) -> tuple[int, str]:
    """One trial step by step: (steps, how it ended)."""
    steps = 0
    try:
        for _u, _state, failed in stepwise(s, start):
            steps += 1
            if failed:
                return steps, "collapse"
            if steps == max_steps:
                return steps, "max_steps"
            if steps % WALL_CHECK_STEPS == 0 and time.perf_counter() > deadline:
                return steps, "wall"
    except FlopBudgetExhausted:
        return steps, "flops"
    return steps, "collapse"


def _kernel_trial(s: Setup, start: np.ndarray, max_steps: int) -> tuple[int, str] | None:
    """Run one trial in the learner's compiled kernel, or None when it offers none."""
    if not isinstance(s.plant, SimulatedPlant):
        return None
    kernel = s.learner.trial_kernel(s.plant)
    if kernel is None:
        return None
    state = start.copy()
    s.learner.start_trial(state)
    if s.plant.failed(state):
        return 0, "collapse"
    cap = min(max_steps, s.flops.affordable(kernel.flops_per_step))
    if cap <= 0:
        return 0, "flops"
    steps, collapsed = kernel.run(state, int(cap))
    s.flops.charge(steps * kernel.flops_per_step)
    if collapsed:
        return steps, "collapse"
    return steps, "max_steps" if steps == max_steps else "flops"


def identity(s: Setup) -> dict[str, Any]:
    """The fields that define a run (resolved parameters included); its run id hashes them."""
    start = s.plant.start(s.start_name)
    return {
        "seed": s.spec.seed,
        "plant": {"name": s.spec.plant, "params": dict(s.plant.params), "dt": float(s.plant.params["dt"])},
        "learner": {"name": s.spec.learner, "params": dict(s.learner.params)},
        "start": {"name": s.start_name, "state": list(start.state) if start.state is not None else None},
        "budget": {**s.spec.budget.to_dict(), "stop_on_success": s.spec.stop_on_success},
    }


def _policy_trial(s: Setup, params: np.ndarray, start: np.ndarray, max_steps: int) -> tuple[int, str]:
    """One trial of a fixed regulator (compiled); the regulator's flops charged per step."""
    if not isinstance(s.plant, SimulatedPlant):
        raise HarnessError(f"policy search needs a simulated plant; {s.spec.plant!r} is not one")
    if s.plant.failed(start):
        return 0, "collapse"
    regulator = s.learner.regulator
    cap = min(max_steps, s.flops.affordable(regulator.flops_per_step))
    if cap <= 0:
        return 0, "flops"
    steps, collapsed = regulator.trial(s.plant, params, start, int(cap))
    s.flops.charge(steps * regulator.flops_per_step)
    if collapsed:
        return steps, "collapse"
    return steps, "max_steps" if steps == max_steps else "flops"


def spec_id(document: Mapping[str, Any], keys: tuple[str, ...] = ("plant", "learner", "seed", "start", "budget")) -> str:
    """A run id that is a pure function of what defines the run (merging results by id is safe)."""
    canon = json.dumps({k: document[k] for k in keys}, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(canon.encode()).hexdigest()[:16]


def execute(
    spec: RunSpec,
    registry: Registry,
    command: list[str],
    on_trial: Callable[[Trial, int | None], None] | None = None,
) -> dict[str, Any]:
    """Run `spec` and return its result document (see `poleharness.results` for the schema).

    `on_trial(trial, trials_to_success)` is called after every trial (for progress displays).
    """
    registry = registry.recording()  # what the run looks up, for its provenance
    s = setup(spec, registry)
    budget = spec.budget
    started_at = datetime.now(timezone.utc).isoformat(timespec="seconds")
    t0 = time.perf_counter()
    deadline = t0 + budget.max_wall_s if budget.max_wall_s is not None else float("inf")
    start = s.plant.start(s.start_name)
    dt = float(s.plant.params["dt"])
    trials: list[Trial] = []
    success: int | None = None
    stop_reason = "max_trials"
    searching = isinstance(s.learner, PolicySearchLearner)
    for number in range(1, budget.max_trials + 1):
        if time.perf_counter() > deadline:
            stop_reason = "wall"
            break
        state0 = start.draw(s.start_rng, len(s.plant.state_names))
        policy = None
        if searching:
            if s.learner.converged:
                stop_reason = "converged"
                break
            try:
                policy = np.asarray(s.learner.propose(), dtype=np.float64)
            except FlopBudgetExhausted:
                stop_reason = "flops"
                break
            steps, ended = _policy_trial(s, policy, state0, budget.max_steps)
        else:
            outcome = _kernel_trial(s, state0, budget.max_steps)
            steps, ended = outcome if outcome is not None else _stepwise_trial(s, state0, budget.max_steps, deadline)
        if searching and ended in ("collapse", "max_steps"):
            try:
                s.learner.tell(policy, steps)
            except FlopBudgetExhausted:
                ended = "flops" if ended == "collapse" else ended
        trial = Trial(number, steps, steps * dt, s.flops.spent, ended, state0.tolist(),
                      None if policy is None else policy.tolist())
        trials.append(trial)
        if ended == "max_steps" and success is None:
            success = number
        if on_trial is not None:
            on_trial(trial, success)
        if ended == "max_steps" and not spec.stop_on_success:
            continue
        if ended != "collapse":
            stop_reason = {"max_steps": "success"}.get(ended, ended)
            break
    wall_s = time.perf_counter() - t0
    defining = identity(s)
    return {
        "schema": "poleharness/run",
        "schema_version": 1,
        "run_id": spec_id(defining),
        "started_at": started_at,
        "command": list(command),
        "poleharness_version": poleharness.__version__,
        "plugins": registry.versions(),
        "provenance": registry.provenance(plant=spec.plant, learner=spec.learner),
        **defining,
        "stop_reason": stop_reason,
        "trials": [t.record() for t in trials],
        "metrics": {
            "trials": len(trials),
            "trials_to_success": success,
            "best_duration_s": max((t.seconds for t in trials), default=0.0),
            "total_steps": sum(t.steps for t in trials),
            "flops": s.flops.spent,
            "wall_s": wall_s,
        },
    }


@dataclass(frozen=True)
class Step:
    """One row of a trajectory: time and state after a step, and the force applied during it."""

    t: float
    state: tuple[float, ...]
    u: float


def trajectory(spec: RunSpec, registry: Registry, steps: int) -> tuple[Setup, list[Step]]:
    """One trial of at most `steps` steps, every step recorded; ends after a collapsing step."""
    if isinstance(steps, bool) or not isinstance(steps, int) or steps <= 0:
        raise HarnessError(f"--steps must be a positive integer, got {steps!r}")
    s = setup(spec, registry)
    start = s.plant.start(s.start_name).draw(s.start_rng, len(s.plant.state_names))
    dt = float(s.plant.params["dt"])
    rows: list[Step] = []
    try:
        for u, state, _failed in islice(stepwise(s, start), steps):
            rows.append(Step((len(rows) + 1) * dt, tuple(state.tolist()), u))
    except FlopBudgetExhausted:
        pass
    return s, rows
