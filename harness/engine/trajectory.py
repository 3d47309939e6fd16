"""One trial recorded step by step (`poleharness trajectory`): the state after each step and the
force, and on a plant with a trial cycle each row's phase and the true state.
"""

from __future__ import annotations

from dataclasses import dataclass
from itertools import islice

import numpy as np

from poleharness.budget import FlopBudgetExhausted
from poleharness.engine.setup import RunSpec, Setup, attribute, guarded, setup
from poleharness.engine.trials import Actor, proposal, stepwise, trial_cycle
from poleharness.errors import HarnessError
from poleharness.learner import PolicySearchLearner
from poleharness.plant import (
    LEARNER_PHASE,
    TrialAborted,
    TrialCycle,
)
from poleharness.registry.failure import PluginFailure
from poleharness.registry.manager import Registry
from poleharness.regulator import Fixed


@dataclass(frozen=True)
class Step:
    """One row of a trajectory: time and state after a step, and the force applied during it; on
    a plant with a trial cycle, the phase the step belongs to and the plant's true state (the
    `state` is the observed one)."""

    t: float
    state: tuple[float, ...]
    u: float
    phase: str | None = None
    true: tuple[float, ...] | None = None


def _cycle_rows(cycle: TrialCycle, rows: np.ndarray, t0: float, dt: float) -> list[Step]:
    """A trial cycle's recorded samples (phase, force, observed state, true state) as steps."""
    n = (rows.shape[1] - 2) // 2
    return [Step(t0 + (i + 1) * dt, tuple(r[2:2 + n].tolist()), float(r[1]), cycle.phases[int(r[0])],
                 tuple(r[2 + n:].tolist())) for i, r in enumerate(rows)]


def _cycle_trajectory(s: Setup, cycle: TrialCycle, steps: int, actor: Actor | None, rows: list[Step]) -> None:
    """One trial of the plant's trial cycle, every sample of every phase appended to `rows`; the
    learner's phase (at most `steps` steps) step by step, its true state from the plant's
    `true_state()`, then, after a collapse, the park and the pause."""
    dt = float(s.plant.params["dt"])
    pre = guarded("plant", cycle.begin, True)
    rows += _cycle_rows(cycle, pre.rows, 0.0, dt)
    if pre.state is None:
        return
    true_state = getattr(s.plant, "true_state", None)
    collapsed = False  # whether the last step recorded ended the trial
    for u, state, failed in islice(stepwise(s, pre.state, actor), steps):
        true = None if true_state is None else tuple(np.asarray(guarded("plant", true_state)).tolist())
        rows.append(Step(len(rows) * dt + dt, tuple(state.tolist()), u, LEARNER_PHASE, true))
        collapsed = failed
    if collapsed:
        rows += _cycle_rows(cycle, guarded("plant", cycle.end, True).rows, len(rows) * dt, dt)


def trajectory(spec: RunSpec, registry: Registry, steps: int) -> tuple[Setup, list[Step]]:
    """One trial of at most `steps` steps, every step recorded; ends after a collapsing step (or
    an aborted one). A policy-search learner's trial is of its first proposed regulator, held
    fixed. On a plant with a trial cycle (`CycleStart`), every phase of one trial is recorded,
    the learner's (at most `steps` steps) among them, with the phase and the true state. A
    plugin's exception propagates as an attributed `PluginFailure`."""
    if isinstance(steps, bool) or not isinstance(steps, int) or steps <= 0:
        raise HarnessError(f"--steps must be a positive integer, got {steps!r}")
    s = setup(spec, registry)
    start = s.plant.start(s.start_name).draw(s.start_rng, len(s.plant.state_names))
    dt = float(s.plant.params["dt"])
    rows: list[Step] = []
    try:
        try:
            policy = isinstance(s.learner, PolicySearchLearner)
            actor = Fixed(s.learner.regulator, proposal(s), s.flops) if policy else None
            cycle = trial_cycle(s)
            if cycle is not None:
                _cycle_trajectory(s, cycle, steps, actor, rows)
            else:
                for u, state, _failed in islice(stepwise(s, start, actor), steps):
                    rows.append(Step((len(rows) + 1) * dt, tuple(state.tolist()), u))
        except (FlopBudgetExhausted, TrialAborted):
            pass
        finally:
            s.close()
    except PluginFailure as failure:
        raise attribute(failure, spec, registry) from failure.error
    return s, rows
