"""Learner `q-boxes`: the thesis's two-merit controller (section 2.4.1, eqs 2.20-2.23, table 2.2).

Two structures like the ACE (eq 2.13), one per action, over the boxes of a decoder: the merits
p_left = left . x (eq 2.20) and p_right = right . x (eq 2.21). The controller pushes with the
action of greater merit (left = -force, right = +force; a tie is broken at random), and p(t) is the
merit of the action taken. Both merit vectors learn like the ACE (eq 2.14):

    left_i  += beta [r(t) + gamma p(t) - p(t-1)] lbar_i      (eq 2.22)
    right_i += beta [r(t) + gamma p(t) - p(t-1)] rbar_i      (eq 2.23)

with one occupancy trace per action, decaying like the ACE's (eq 2.15): lbar_i <- lambda lbar_i +
(1 - lambda) x_i while left is taken in box i, and likewise rbar for right. The reinforcement r is
0 in bounds and -1 at a collapse, where p(t) is taken as 0 (no box holds a collapsed state,
section 2.3.4). Merits start at 0. The update order is that of Barto et al.'s code, as in
`ase-ace`: the trace of the box-action taken gains its 1 - lambda before the update, so r_hat
judges the transition that action caused; then every merit moves and every trace decays.

Choices where the thesis is silent or ambiguous (each documented, most a parameter):
- Constants (table 2.2): the scheme uses lambda (0.8, the trace decay of eq 2.15), gamma (0.95) and
  beta (0.5) of eq 2.14. Table 2.2 also lists delta (0.9), but it is table 2.1 with alpha removed
  ("there is no need for the decay parameter alpha"): delta is the ASE's trace decay (eq 2.18) and
  has no role once the ASE is gone, so it is not a parameter. (Read the action traces as ASE-like
  instead and their decay would be delta: `--param lambda=0.9`.)
- `p_prev` (default `current`): p(t-1) is the merit of the previous box and action read with the
  current merits, as Barto et al.'s code reads `oldp = v[box]` after the previous update (standard
  TD); `stored` keeps the value p had at t-1, the strict reading of the time indices.
- `reset_traces` (default true): both traces are zeroed after a collapse, as Barto et al.'s code
  does (the thesis says so of the ASE traces, section 2.3.4).
- Ties (every box at the start, both merits 0) are broken at random with numba's generator,
  seeded at every trial's start from the run's seed, so runs differ only in the seed.
- A state in no box (a bounded decoder on a plant with wider bounds, e.g. barto162 on geva) is
  learned as a collapse (r = -1, p = 0, traces reset) though the trial goes on, as in `ase-ace`;
  acting there, both merits are 0, a tie.

Flops per step, n = n_boxes, E_j the edges of state variable j: decoding the new state, at most
2 bound comparisons and one per edge for each variable, sum_j (2 + E_j) (`decode_flops`, the
count `ase-ace` charges); the trace increment 1 (1 - lambda is a constant); the greedy choice 2
comparisons; r + gamma p - p(t-1) 3; beta times it 1; both merit updates 2 * axpy(n) = 4n; both
trace decays 2n and their flush to zero below the smallest normal double (`TINY`) 2n
comparisons: 8n + 7 + sum_j (2 + E_j) (1322 for barto162, 10403 for 1296). A collapsing step is
charged the same.

Also here, shared with `watkins-q`: `TwoActionBoxes`, the base of learners that keep a value per
(action, box), and its compiled trial kernel `two_action_trial`.
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np
from numba import njit

from poleharness import hookimpl
from poleharness.budget import axpy
from poleharness.decoder import Decoder, find_box
from poleharness.learner import TrialKernel
from poleharness.params import Param
from poleharness.plant import SimulatedPlant, outside
from poleharness.plugins.learners.boxes import BOXES_PARAMS, BoxesLearner
from poleharness.preset import FOLLOWS_THESIS

#: Traces decayed below the smallest normal double are flushed to 0: lambda times the smallest
#: subnormals rounds back to themselves, so without it a trace never reaches 0 and every later
#: step does subnormal arithmetic, which is far slower on x86.
TINY = float(np.finfo(np.float64).tiny)


@njit(cache=True)
def seed_ties(seed: int) -> None:
    """Seed numba's generator (used for ties and exploration) for one trial."""
    np.random.seed(seed)


@njit(cache=True)
def larger(a: float, b: float) -> int:
    """0 if a > b, 1 if b > a; a tie is broken at random (numba's generator). 2 comparisons."""
    if a > b:
        return 0
    if b > a:
        return 1
    return np.random.randint(0, 2)


@njit(cache=True)
def value(values: np.ndarray, action: int, box: int) -> float:
    """values[action, box], or 0 for a state in no box (box -1)."""
    return values[action, box] if box >= 0 else 0.0


@njit(cache=True)
def q_boxes_update(arrays, consts, box: int, action: int, next_box: int, failed: bool, r: float) -> int:
    """One step of eqs 2.20-2.23 after `action` in `box` led to `next_box` (a box unless `failed`)
    with reinforcement r; returns the action to take in `next_box` (the one of greater merit,
    chosen before the update)."""
    merit, trace, prev = arrays
    lam, one_minus_lam, gamma, beta, reset, stored = consts
    if box >= 0:
        trace[action, box] += one_minus_lam                 # eq 2.15, the box-action just taken
    old = prev[0] if stored else value(merit, action, box)  # p(t-1)
    if failed:
        next_action, p = action, 0.0                        # no box holds a collapsed state
    else:
        next_action = larger(merit[0, next_box], merit[1, next_box])  # eqs 2.20, 2.21
        p = merit[next_action, next_box]
    prev[0] = p
    g = beta * (r + gamma * p - old)
    clear = failed and reset
    for a in range(2):
        for i in range(merit.shape[1]):
            merit[a, i] += g * trace[a, i]                  # eqs 2.22, 2.23
            t = lam * trace[a, i]
            trace[a, i] = t if t >= TINY and not clear else 0.0
    return next_action


@njit  # not cached: it takes the `step_one` and `update` functions as arguments
def two_action_trial(step_one, p, bounds, decoder, update, arrays, consts, force, box, action, state, max_steps):
    """One whole trial of a `TwoActionBoxes` learner: (steps, collapsed, box, next action)."""
    edges, offsets, strides, low, high = decoder
    for steps in range(1, max_steps + 1):
        state = step_one(state, force if action == 1 else -force, p)
        failed = outside(state, bounds)
        next_box = find_box(state, edges, offsets, strides, low, high)
        ended = failed or next_box < 0
        action = update(arrays, consts, box, action, next_box, ended, -1.0 if ended else 0.0)
        box = next_box
        if failed:
            return steps, True, box, action
    return max_steps, False, box, action


class TwoActionBoxes(BoxesLearner):
    """Base of the boxes learners that keep a value per (action, box) and push left (action 0,
    -force) or right (1, +force). A subclass sets `update` (a cached njit function
    `update(arrays, consts, box, action, next_box, failed, r) -> next action`), `arrays` (its numpy
    state, updated in place), `consts`, `flops_per_step` and `first_action(box)`; `learn` and the
    compiled kernel call the same `update`, passing a state in no box as a collapse (r = -1)."""

    update: ClassVar[Any]
    arrays: tuple[np.ndarray, ...]
    consts: tuple
    flops_per_step: int

    def first_action(self, box: int) -> int:
        raise NotImplementedError

    def start_trial(self, state: np.ndarray) -> None:
        seed_ties(int(self.rng.integers(2**32)))
        self.occupied = self.box(state)
        self.action = self.first_action(self.occupied)

    def act(self, state: np.ndarray) -> float:
        self.flops.charge(self.flops_per_step)
        return self.params["force"] if self.action == 1 else -self.params["force"]

    def learn(self, reward: float, next_state: np.ndarray, failed: bool) -> None:
        next_box = self.box(next_state)
        ended = failed or next_box < 0
        self.action = type(self).update(self.arrays, self.consts, self.occupied, self.action, next_box, ended,
                                        -1.0 if ended else reward)
        self.occupied = next_box

    def trial_kernel(self, plant: SimulatedPlant) -> TrialKernel:
        step_one, p, bounds, update = type(plant).step_one, plant.p, plant.bounds, type(self).update

        def run(state: np.ndarray, max_steps: int) -> tuple[int, bool]:
            steps, collapsed, self.occupied, self.action = two_action_trial(
                step_one, p, bounds, self.decoder.arrays, update, self.arrays, self.consts,
                self.params["force"], self.occupied, self.action, tuple(state), max_steps)
            return steps, collapsed

        return TrialKernel(run, self.flops_per_step)


def decode_flops(decoder: Decoder) -> int:
    """Flops of decoding one state: at most 2 bound comparisons and one per edge for each variable."""
    return sum(2 + len(edges) for edges in decoder.edges)


def q_boxes_flops(decoder: Decoder) -> int:
    """Flops of one step (module docstring): 8n + 7 + sum_j (2 + E_j)."""
    n = decoder.n_boxes
    return decode_flops(decoder) + 1 + 2 + 3 + 1 + 2 * axpy(n) + 2 * n + 2 * n


class QBoxes(TwoActionBoxes):
    """The two-merit controller of section 2.4.1 (eqs 2.20-2.23, table 2.2)."""

    name = "q-boxes"
    presets = FOLLOWS_THESIS
    description = __doc__
    update = staticmethod(q_boxes_update)
    parameters = BOXES_PARAMS + (
        Param("lambda", 0.8, "decay of the action occupancy traces (eq 2.15, table 2.2)", low=0.0, high=1.0,
              high_open=True, source="thesis: table 2.2"),
        Param("gamma", 0.95, "discount of the next merit (eqs 2.22-2.23, table 2.2)", low=0.0, high=1.0,
              source="thesis: table 2.2"),
        Param("beta", 0.5, "merit learning rate (eqs 2.22-2.23, table 2.2)", low=0.0, low_open=True,
              source="thesis: table 2.2"),
        Param("reset_traces", True, "zero both action traces after a collapse (Barto et al.'s code)", kind=bool,
              source="authors: Barto et al.'s published code (as it resets its traces after a collapse)"),
        Param("p_prev", "current", "p(t-1): the previous merit re-read now (Barto et al.'s code) or as stored at t-1",
              kind=str, choices=("current", "stored"),
              source="authors: Barto et al.'s published code (oldp re-read after the update, standard TD)"),
    )

    def __init__(self, plant, rng, flops, registry=None, **overrides) -> None:
        super().__init__(plant, rng, flops, registry, **overrides)
        q = self.params
        self.merit = np.zeros((2, self.n_boxes))   # rows: left, right
        self.trace = np.zeros((2, self.n_boxes))   # rows: lbar, rbar
        self.arrays = (self.merit, self.trace, np.zeros(1))
        self.consts = (q["lambda"], 1.0 - q["lambda"], q["gamma"], q["beta"], q["reset_traces"],
                       q["p_prev"] == "stored")
        self.flops_per_step = q_boxes_flops(self.decoder)

    def first_action(self, box: int) -> int:
        action = larger(value(self.merit, 0, box), value(self.merit, 1, box))
        self.arrays[2][0] = value(self.merit, action, box)
        return action


@hookimpl
def register_learners(register) -> None:
    register(QBoxes)
