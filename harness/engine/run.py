"""The trial loop: plant + learner + seed + budget -> a run result document.

A trial starts at the learner's (or the given) start state — the plant's `default_start` when the
plant has no start of the learner's default name — and ends at a collapse (the state leaves the
plant's bounds, or becomes NaN) or when it has lasted `max_steps` steps, which is a success. On a
goal plant (`Plant.has_goal`) a trial also ends, as a success, when it reaches a goal state
(``ended: "goal"``), and lasting `max_steps` is a failure (``ended: "timeout"``). A
trial's length in steps counts every force applied, the one that caused a collapse included
(Gymnasium's episode length). The run stops at its first success, after `max_trials` trials, or
when its flop or wall-time budget is spent; `stop_reason` says which. Online learners `learn`
the plant's reward when it reports one (`Plant.rewards`; otherwise -1 at a collapse, 0 before),
and such a plant's trials record their summed reward as `return` (on every path: the compiled
kernels sum the same compiled `reward_one`, in the same order).

Paths: a trial runs in a compiled loop (a learner's `trial_kernel`, or the regulator's compiled
trial for policy search) when the plant is simulated with a numba-compiled `step_one`;
otherwise — a live plant, a learner without a kernel, or a plain-Python `step_one` — step by
step through the plant's session. On a goal plant or one with its own rewards, a learner's
kernel is used only if it declares `goals` (`poleharness.learner.TrialKernel`), and a
policy-search trial runs compiled (`linear_goal_trial`) for the `linear` regulator only; the
others run step by step, the regulator of a policy-search learner held fixed
(`poleharness.regulator.Fixed`). Both paths give the same trials where the arithmetic is the same.

Trial cycles: a run from a plant's `CycleStart` (the rig's `cycle`, section 5.3.1) runs every
trial through the plant's `TrialCycle`: its phases before the learner's (on the rig: hang, kick,
swing, catch), the learner's phase by either path above from the state the cycle hands over, and
after a collapse its phases after (park, pause); a hand-over that fails ends the trial as
``ended: "aborted"`` without the learner. A trial's `steps` are the learner's; its `phases` count
every phase's samples, and the run's metrics add `learning_s` and `rig_s`. `Budget.max_samples`
caps the learner's steps over the whole run (on any plant): the trial that reaches it ends
``"samples"``, and so does the run.

Containment: an exception raised by a plugin's code during a run (the plant's session, the
learner's `start_trial`/`act`/`learn`/`trial_kernel`/`propose`/`tell`, a compiled trial) ends
the run with `stop_reason` "error" and an `error` record naming the plant or learner it came
from, its plugin, distribution and version; the trials so far are kept, the failing one as
`ended: "error"`. A session's `TrialAborted` ends only its trial (`ended: "aborted"`). After
every trial the harness checks the flop counter against its limit itself; a counter past its
limit is an error of the learner.

Live links (the `rig-link` plant; hooks a plant may have, looked up by name): `seed(sequence)`,
called once after construction with the run's plant seed (a third child of the run's
`SeedSequence`, after the start and learner streams, which it leaves as they were); `real_time`
true: before the first trial a throwaway learner of the same class and parameters acts and learns
once (`warm_up`), so compilation and first-call costs fall outside the link's sample periods;
`link_record()`, recorded as the document's `link` (counts and decision latency). A session's
`SessionLost` (`poleharness.plant`; the rig link's `LinkFailed`: the link lost and not
re-established) stops the run with `stop_reason` "link", the reason in `link.failure`, the trials
so far kept.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, field
from functools import partial
from itertools import islice
from typing import Any, NamedTuple, Protocol

import numpy as np
from numba import njit

from poleharness import preset
from poleharness.budget import Budget, FlopAudit, FlopBudgetExhausted, FlopCounter
from poleharness.decoder import Decoder
from poleharness.engine.envelope import CONTROL_KEYS, envelope, run_id, started_at
from poleharness.errors import HarnessError
from poleharness.learner import OnlineLearner, PolicySearchLearner, default_start
from poleharness.plant import (
    LEARNER_PHASE,
    CycleStart,
    Plant,
    PlantSession,
    SessionLost,
    SimulatedPlant,
    TrialAborted,
    TrialCycle,
    outside,
)
from poleharness.registry.failure import PluginFailure, contained
from poleharness.registry.manager import PluginInfo, Registry
from poleharness.regulator import Fixed, linear_force

#: The provider recorded for what a task file defines (its decoders).
TASK_FILE = PluginInfo(name="task-file", distribution="task-file", version="-", module="-")

#: How often (in steps) a step-by-step trial checks the wall-time budget.
WALL_CHECK_STEPS = 4096

#: Exceptions that are the trial loop's own control flow, passed through by `guarded`.
_CONTROL = (FlopBudgetExhausted, TrialAborted, PluginFailure, SessionLost)


#: `guarded(kind, function, *args)`: a plugin's call inside the trial loop, contained
#: (`poleharness.registry.failure.contained`), the loop's control flow passing through.
guarded = partial(contained, passes=_CONTROL)


def attribute(failure: PluginFailure, spec: RunSpec, registry: Registry) -> PluginFailure:
    """Fill `failure.record`, the contract's `error` object, from the run's names."""
    return failure.attribute(registry, spec.plant if failure.kind == "plant" else spec.learner)


class Actor(Protocol):
    """What the step-by-step loop drives: an online learner, or a regulator held fixed."""

    def start_trial(self, state: np.ndarray) -> None: ...
    def act(self, state: np.ndarray) -> float: ...
    def learn(self, reward: float, next_state: np.ndarray, failed: bool) -> None: ...


class TrialEnd(NamedTuple):
    """How one trial ended: its steps, `ended` (collapse, max_steps, goal, timeout, flops, wall,
    samples, aborted), the session's (or the trial cycle's) reason for an aborted trial, its
    return (the summed reward, on a plant that reports rewards; None otherwise), and on a plant
    with a trial cycle the samples of each phase and how the park ended."""

    steps: int
    ended: str
    aborted_reason: str | None = None
    ret: float | None = None
    phases: dict[str, int] | None = None
    park: str | None = None


class Tally:
    """What `stepwise` keeps of a trial besides its steps: the summed reward, and whether the last
    step reached a goal state."""

    def __init__(self) -> None:
        self.ret = 0.0
        self.goal = False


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
    #: A preset of the learner's (`poleharness.preset`), beneath `learner_params`.
    preset: str | None = None


@dataclass(frozen=True)
class Trial:
    """One trial's outcome: `ended` is collapse, max_steps, goal, timeout, flops, wall, samples,
    aborted or error; `flops` is cumulative; `policy` the regulator parameters of a policy-search
    trial; `ret` the summed reward (recorded as `return`) on a plant that reports rewards; on a
    plant with a trial cycle, `phases` the samples of each phase (`steps` and `seconds` are the
    learner's phase's) and `park` how the park ended, and `start_state` is the state the cycle
    handed to the learner (of an aborted trial, the cycle start's state)."""

    trial: int
    steps: int
    seconds: float
    flops: int
    ended: str
    start_state: list[float]
    policy: list[float] | None = None
    aborted_reason: str | None = None
    ret: float | None = None
    phases: dict[str, int] | None = None
    park: str | None = None

    def record(self) -> dict[str, Any]:
        optional = ("policy", "aborted_reason", "ret", "phases", "park")
        out = {k: v for k, v in self.__dict__.items() if v is not None or k not in optional}
        if "ret" in out:
            out["return"] = out.pop("ret")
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
    session: PlantSession | None = None

    @property
    def compiled(self) -> bool:
        """Whether compiled trials can run: a simulated plant with a numba-compiled `step_one`."""
        return isinstance(self.plant, SimulatedPlant) and self.plant.compiled

    def plant_session(self) -> PlantSession:
        """The plant's session, opened once per run (a live link connects once)."""
        if self.session is None:
            self.session = guarded("plant", self.plant.session)
        return self.session

    def close(self) -> None:
        """Close the session if it was opened and has `close()`."""
        close = getattr(self.session, "close", None)
        self.session = None
        if close is not None:
            guarded("plant", close)


def setup(spec: RunSpec, registry: Registry) -> Setup:
    """Resolve names and parameters (every user error surfaces here, before any work).

    An exception other than a `HarnessError` from the plant's or learner's constructor is a
    `PluginFailure`, attributed."""
    if isinstance(spec.seed, bool) or not isinstance(spec.seed, int) or spec.seed < 0:
        raise HarnessError(f"--seed must be a non-negative integer, got {spec.seed!r}")
    if spec.decoders:  # the task file's own decoders, for this run only (the learner's view)
        registry = registry.extended()
    for name, table in spec.decoders.items():
        registry.add("decoders", Decoder.from_table(name, f"defined in a task file: {dict(table)}", table), TASK_FILE)
    plant_cls = registry.get("plants", spec.plant)
    learner_cls = registry.get("learners", spec.learner)
    try:
        plant = contained("plant", lambda: plant_cls(**spec.plant_params))
        start_name = default_start(learner_cls, plant) if spec.start is None else spec.start
        plant.start(start_name)
        start_seq, learner_seq, plant_seq = np.random.SeedSequence(spec.seed).spawn(3)
        seed_plant = getattr(plant, "seed", None)  # a live link's simulated rig (module note)
        if seed_plant is not None:
            contained("plant", seed_plant, plant_seq)
        flops = FlopCounter(spec.budget.max_flops)
        params = preset.apply(learner_cls, spec.preset, spec.learner_params, "learner")
        rng = np.random.default_rng(learner_seq)
        learner = contained("learner", lambda: learner_cls(plant, rng, flops, registry, **params))
    except PluginFailure as failure:
        raise attribute(failure, spec, registry) from failure.error
    return Setup(spec, plant, learner, start_name, flops, np.random.default_rng(start_seq))


def _act(actor: Actor, state: np.ndarray) -> float:
    return float(actor.act(state))


def _apply(session: PlantSession, u: float) -> tuple[np.ndarray, bool]:
    state, failed = session.apply(u)
    return state, bool(failed)


def stepwise(s: Setup, start: np.ndarray, actor: Actor | None = None,
             tally: Tally | None = None) -> Iterator[tuple[float, np.ndarray, bool]]:
    """Drive one trial through the plant's session shape: yields (u, next state, collapsed).

    `actor` is the learner unless given (a policy-search learner's regulator held fixed). Ends
    after a collapsing step or one that reaches a goal state, or at once if the state `reset`
    returns is already out of bounds (or a goal state). The actor learns from each step — the
    plant's reward if it reports one, else -1 at a collapse and 0 otherwise — before it is
    yielded; `tally`, if given, sums the rewards and records a goal. `FlopBudgetExhausted` and
    the session's `TrialAborted` propagate to the caller, other exceptions as `PluginFailure`.
    """
    actor = s.learner if actor is None else actor
    tally = Tally() if tally is None else tally
    plant = s.plant
    session = s.plant_session()
    state = guarded("plant", session.reset, start)
    guarded("learner", actor.start_trial, state)
    if guarded("plant", plant.failed, state):
        return
    has_goal, rewards = plant.has_goal, plant.rewards
    if has_goal and guarded("plant", plant.at_goal, state):
        tally.goal = True
        return
    while True:
        u = guarded("learner", _act, actor, state)
        previous = state
        state, failed = guarded("plant", _apply, session, u)
        reward = guarded("plant", plant.reward, previous, u, state, failed) if rewards else (-1.0 if failed else 0.0)
        tally.ret += reward
        tally.goal = not failed and has_goal and bool(guarded("plant", plant.at_goal, state))
        guarded("learner", actor.learn, reward, state, failed)
        yield u, state, failed
        if failed or tally.goal:
            return


def _survived(s: Setup) -> str:
    """How a trial that lasted `max_steps` ended: a success of a survival plant, a goal plant's
    failure."""
    return "timeout" if s.plant.has_goal else "max_steps"


def _stepwise_trial(s: Setup, start: np.ndarray, max_steps: int, deadline: float, actor: Actor | None = None,
                    samples: float = float("inf")) -> TrialEnd:
    """One trial step by step (see `stepwise`), of at most `samples` steps (what is left of the
    run's `max_samples`: ended "samples" when it stops the trial before `max_steps`)."""
    steps, tally = 0, Tally()
    ret = (lambda: tally.ret) if s.plant.rewards else (lambda: None)
    try:
        for _u, _state, failed in stepwise(s, start, actor, tally):
            steps += 1
            if failed:
                return TrialEnd(steps, "collapse", None, ret())
            if tally.goal:
                return TrialEnd(steps, "goal", None, ret())
            if steps == max_steps:
                return TrialEnd(steps, _survived(s), None, ret())
            if steps >= samples:
                return TrialEnd(steps, "samples", None, ret())
            if steps % WALL_CHECK_STEPS == 0 and time.perf_counter() > deadline:
                return TrialEnd(steps, "wall", None, ret())
    except FlopBudgetExhausted:
        return TrialEnd(steps, "flops", None, ret())
    except TrialAborted as exc:
        return TrialEnd(steps, "aborted", str(exc) or type(exc).__name__, ret())
    except PluginFailure as failure:
        failure.steps = steps
        raise
    return TrialEnd(steps, "goal" if tally.goal else "collapse", None, ret())


def _capped(s: Setup, start: np.ndarray, max_steps: int, flops_per_step: int, kind: str,
            run: Callable[[np.ndarray, int], tuple], samples: float = float("inf")) -> TrialEnd:
    """A compiled trial: capped so its flops fit the budget (and its steps the `samples` left of
    `max_samples`), then charged `steps * flops_per_step`. `run` returns (steps, collapsed) or,
    aware of goals, (steps, collapsed, reached_goal, return)."""
    rewards = s.plant.rewards
    zero = 0.0 if rewards else None
    if s.plant.failed(start):
        return TrialEnd(0, "collapse", None, zero)
    if s.plant.has_goal and s.plant.at_goal(start):
        return TrialEnd(0, "goal", None, zero)
    cap = min(max_steps, samples, s.flops.affordable(flops_per_step))
    if cap <= 0:
        return TrialEnd(0, "flops", None, zero)
    result = guarded(kind, run, start, int(cap))
    steps, collapsed = int(result[0]), bool(result[1])
    goal, ret = (bool(result[2]), float(result[3]) if rewards else None) if len(result) > 2 else (False, zero)
    s.flops.charge(steps * flops_per_step)
    if collapsed:
        return TrialEnd(steps, "collapse", None, ret)
    if goal:
        return TrialEnd(steps, "goal", None, ret)
    if steps == max_steps:
        return TrialEnd(steps, _survived(s), None, ret)
    return TrialEnd(steps, "samples" if steps >= samples else "flops", None, ret)


def _plain(s: Setup) -> bool:
    """Whether the plant is a survival plant with the default reward (what every kernel written
    before goals existed assumes)."""
    return not (s.plant.has_goal or s.plant.rewards)


def _kernel_trial(s: Setup, start: np.ndarray, max_steps: int, samples: float = float("inf")) -> TrialEnd | None:
    """Run one trial in the learner's compiled kernel, or None when there is none to run (or it
    does not know goals and rewards and the plant has them)."""
    if not s.compiled:
        return None
    try:  # a learner may spend flops between trials (in either call), as in the step-by-step path
        kernel = guarded("learner", s.learner.trial_kernel, s.plant)
        if kernel is None or not (kernel.goals or _plain(s)):
            return None
        state = start.copy()
        guarded("learner", s.learner.start_trial, state)
    except FlopBudgetExhausted:
        return TrialEnd(0, "flops", None, 0.0 if s.plant.rewards else None)
    return _capped(s, state, max_steps, kernel.flops_per_step, "learner", kernel.run, samples)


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


def _proposal(s: Setup) -> np.ndarray:
    """The learner's next regulator parameters, checked for shape (a wrong one is its error)."""
    policy = np.array(guarded("learner", s.learner.propose), dtype=np.float64)
    if policy.shape != (s.learner.n_params,):
        error = ValueError(f"propose() returned shape {policy.shape}, not ({s.learner.n_params},)")
        raise PluginFailure("learner", error)
    return policy


@njit  # not cached: numba's cache cannot key on the function arguments
def linear_goal_trial(step_one, goal_one, reward_one, p, bounds, gains, bias, state, max_steps):
    """One whole trial of the linear regulator (`linear_force`, no bang-bang) on a goal plant or
    one with its own rewards: (steps, collapsed, reached_goal, return), the arithmetic of the
    step-by-step path (`stepwise` with `Fixed`): the collapse test, then the reward, then the goal."""
    total = 0.0
    for steps in range(1, max_steps + 1):
        u = linear_force(gains, bias, 0.0, state)
        following = step_one(state, u, p)
        collapsed = outside(following, bounds)
        total += reward_one(state, u, following, collapsed, p)
        state = following
        if collapsed:
            return steps, True, False, total
        if goal_one(state, p):
            return steps, False, True, total
    return max_steps, False, False, total


def _policy_trial(s: Setup, params: np.ndarray, start: np.ndarray, max_steps: int, deadline: float,
                  samples: float = float("inf")) -> TrialEnd:
    """One trial of a fixed regulator, the regulator's flops charged per step: compiled on a
    simulated plant with a compiled `step_one` (on a goal plant or one with its own rewards, for
    the linear regulator only), otherwise step by step through the session."""
    regulator = s.learner.regulator
    plain = _plain(s)
    if not s.compiled or not (plain or regulator.kind == "linear"):
        return _stepwise_trial(s, start, max_steps, deadline, Fixed(regulator, params, s.flops), samples)
    plant, (gains, bias) = s.plant, (None, None) if plain else regulator.weights(params)

    def run(state: np.ndarray, cap: int) -> tuple:
        if plain:
            return regulator.trial(plant, params, state, cap)
        return linear_goal_trial(type(plant).step_one, plant.goal_fn, plant.reward_fn, plant.p, plant.bounds, gains,
                                 bias, tuple(state), cap)

    return _capped(s, start, max_steps, regulator.flops_per_step, "plant", run, samples)


def _cycle_trial(s: Setup, cycle: TrialCycle, learner_phase: Callable[[np.ndarray], TrialEnd],
                 park_after_success: bool) -> tuple[TrialEnd, np.ndarray | None]:
    """One trial of the plant's trial cycle (`poleharness.plant.TrialCycle`): the phases before the
    learner's, the learner's (`learner_phase(state)`, from the state handed over), then the
    phases after it when the learner's phase ended in a collapse (or, with `park_after_success`,
    lasted `max_steps`: the run goes on); a trial that stops the run (flops, wall, samples) ends
    without them. Returns the outcome, with the samples of every phase, and the state handed
    over (None for an aborted trial)."""
    pre = guarded("plant", cycle.begin)
    if pre.state is None:
        return TrialEnd(0, "aborted", pre.aborted, 0.0 if s.plant.rewards else None, dict(pre.samples), pre.park), None
    outcome = learner_phase(pre.state)
    phases = {**pre.samples, LEARNER_PHASE: outcome.steps}
    park = None
    if outcome.ended == "collapse" or (park_after_success and outcome.ended in ("max_steps", "timeout", "goal")):
        post = guarded("plant", cycle.end)
        phases.update(post.samples)
        park = post.park
    return outcome._replace(phases=phases, park=park), pre.state


def _trial_cycle(s: Setup) -> TrialCycle | None:
    """The plant's trial cycle when the run's start is one (`CycleStart`), else None."""
    if isinstance(s.plant.start(s.start_name), CycleStart):
        return guarded("plant", s.plant.trial_cycle)
    return None


def _learned_policy(s: Setup) -> np.ndarray | None:
    """An online learner's policy after a trial (`OnlineLearner.policy_parameters`), or None."""
    policy = guarded("learner", s.learner.policy_parameters)
    return None if policy is None else np.array(policy, dtype=np.float64).ravel()


def _slow_note(s: Setup) -> str | None:
    """The note for a simulated plant whose `step_one` compiled kernels cannot call."""
    if isinstance(s.plant, SimulatedPlant) and not s.compiled:
        return (f"note: plant {s.spec.plant!r} has a plain-Python step_one (not numba-compiled): "
                "every trial runs step by step, which is slow")
    return None


def warm_up(s: Setup, registry: Registry) -> None:
    """Before the first trial on a real-time plant: a throwaway copy of the learner (same class and
    parameters, its own generator and unlimited flop counter; the run's learner is untouched) acts
    and learns on the start state, in and at the end of a trial, or a policy-search learner's
    regulator acts; so numba's compilation or cache loading and other first-call costs are paid
    before the link's first sample period, within which the learner must decide and learn
    (section 5.3.1)."""
    state = s.plant.start(s.start_name).draw(np.random.default_rng(0), len(s.plant.state_names))
    if isinstance(s.learner, PolicySearchLearner):
        fixed = Fixed(s.learner.regulator, np.zeros(s.learner.n_params), FlopCounter())
        guarded("learner", fixed.start_trial, state)
        guarded("learner", _act, fixed, state)
        return
    copy = contained("learner", lambda: type(s.learner)(s.plant, np.random.default_rng(0), FlopCounter(), registry,
                                                        **s.learner.params))
    guarded("learner", copy.start_trial, state)
    for reward, failed in ((0.0, False), (-1.0, True)):
        guarded("learner", _act, copy, state)
        guarded("learner", copy.learn, reward, state, failed)


def execute(
    spec: RunSpec,
    registry: Registry,
    command: list[str],
    on_trial: Callable[[Trial, int | None], None] | None = None,
    on_note: Callable[[str], None] | None = None,
    on_error: Callable[[PluginFailure], None] | None = None,
    prepared: Setup | None = None,
) -> dict[str, Any]:
    """Run `spec` and return its result document (see `poleharness.results` for the schema).

    `on_trial(trial, trials_to_success)` is called after every trial (for progress displays);
    `on_note(text)` once with a note on how the run is driven (a slow step-by-step fallback);
    `on_error(failure)` with the `PluginFailure` that ended the run, if one did (its `record` is
    the document's `error`, its `error` the original exception). `prepared`: `setup(spec,
    registry)` made already (the command line's check before any files), so the plant is made,
    and a live link connects, once; `registry` must then be the `recording()` view it was made with.
    """
    if prepared is None:
        registry = registry.recording()  # what the run looks up, for its provenance
    s = prepared if prepared is not None else setup(spec, registry)
    audit = FlopAudit(s.flops)  # the harness's own check after every trial (flops moved other than by charging)
    budget = spec.budget
    started = started_at()
    t0 = time.perf_counter()
    deadline = t0 + budget.max_wall_s if budget.max_wall_s is not None else float("inf")
    start = s.plant.start(s.start_name)
    dt = float(s.plant.params["dt"])
    trials: list[Trial] = []
    success: int | None = None
    stop_reason = "max_trials"
    failure: PluginFailure | None = None
    searching = isinstance(s.learner, PolicySearchLearner)
    note = _slow_note(s)
    if note is not None and on_note is not None:
        on_note(note)
    running, state0, policy = 0, np.empty(0), None  # running: the number of the trial under way, or 0
    samples_left = float("inf") if budget.max_samples is None else budget.max_samples
    cycle: TrialCycle | None = None
    link_failure: str | None = None
    try:
        if getattr(s.plant, "real_time", False):
            warm_up(s, registry)
        cycle = _trial_cycle(s)
        for number in range(1, budget.max_trials + 1):
            if time.perf_counter() > deadline:
                stop_reason = "wall"
                break
            if samples_left <= 0:
                stop_reason = "samples"
                break
            if searching and s.learner.converged:
                stop_reason = "converged"
                break
            running, state0, policy = number, start.draw(s.start_rng, len(s.plant.state_names)), None
            if searching:
                try:
                    policy = _proposal(s)
                except FlopBudgetExhausted:
                    running, stop_reason = 0, "flops"
                    break

            def phase(state: np.ndarray, policy=policy, samples_left=samples_left) -> TrialEnd:
                if searching:
                    return _policy_trial(s, policy, state, budget.max_steps, deadline, samples_left)
                return (_kernel_trial(s, state, budget.max_steps, samples_left)
                        or _stepwise_trial(s, state, budget.max_steps, deadline, None, samples_left))

            if cycle is None:
                outcome = phase(state0)
            else:
                outcome, handed = _cycle_trial(s, cycle, phase, not spec.stop_on_success)
                state0 = state0 if handed is None else handed
            if not searching:
                policy = _learned_policy(s)
            steps, ended, reason, ret = outcome[:4]
            samples_left -= steps
            try:
                if searching and ended in ("collapse", "max_steps", "goal", "timeout"):
                    try:
                        guarded("learner", s.learner.tell, policy, steps)
                    except FlopBudgetExhausted:
                        ended = "flops" if ended == "collapse" else ended
                guarded("learner", audit.check)
            except PluginFailure as exc:
                exc.steps = steps
                raise
            trial = Trial(number, steps, steps * dt, s.flops.spent, ended, state0.tolist(),
                          None if policy is None else policy.tolist(), reason, ret, outcome.phases, outcome.park)
            trials.append(trial)
            running = 0
            succeeded = ended in ("max_steps", "goal")
            if succeeded and success is None:
                success = number
            if on_trial is not None:
                on_trial(trial, success)
            if ended in ("collapse", "aborted", "timeout") or (succeeded and not spec.stop_on_success):
                continue
            stop_reason = "success" if succeeded else ended
            break
    except PluginFailure as exc:
        failure = exc
    except SessionLost as exc:  # the trial that could not start is not recorded
        running, stop_reason, link_failure = 0, "link", str(exc)
    except Exception as exc:  # the trial loop's own bug: still a document, attributed to the harness
        failure = PluginFailure("harness", exc)
    try:
        s.close()
    except PluginFailure as exc:
        failure = failure or exc
    if failure is not None:
        attribute(failure, spec, registry)
        stop_reason = "error"
        if running:
            trials.append(Trial(running, failure.steps, failure.steps * dt, s.flops.spent, "error", state0.tolist(),
                                None if policy is None else policy.tolist()))
        if on_error is not None:
            on_error(failure)
    wall_s = time.perf_counter() - t0
    defining = identity(s)
    document = {
        **envelope("poleharness/run", run_id(defining, CONTROL_KEYS), started, command, registry,
                   plant=spec.plant, learner=spec.learner),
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
    if cycle is not None:  # learning time and the rig's whole time (section 5.4: "5043 seconds of training time")
        document["metrics"]["learning_s"] = sum(t.steps for t in trials) * dt
        document["metrics"]["rig_s"] = sum(sum((t.phases or {}).values()) for t in trials) * dt
    returns = [t.ret for t in trials if t.ret is not None]
    if returns:  # a plant with its own rewards: the best trial's return
        document["metrics"]["best_return"] = max(returns)
    link_record = getattr(s.plant, "link_record", None)
    link = {} if link_record is None else dict(link_record())
    if link_failure is not None:
        link["failure"] = link_failure
    if link:
        document["link"] = link
    if spec.preset is not None:  # how the parameters were chosen; not part of what defines the run
        document["learner"]["preset"] = spec.preset
    if failure is not None:
        document["error"] = failure.record
    return document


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
            actor = Fixed(s.learner.regulator, _proposal(s), s.flops) if policy else None
            cycle = _trial_cycle(s)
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
