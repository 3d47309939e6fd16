"""Fixed regulators whose parameters policy search tunes (chapter 6), and their compiled trials.

`linear`: u = k.s + b, four gains and a bias, five parameters (figure 6.1; the `linear`
learner's regulator too). `mlp`: one hidden layer of tanh nodes and a linear output, the
poleharness.nn weight layout (biases as weights), `hidden` settable. A trial holds the parameters
fixed (section 6.3.5) and runs compiled on a simulated plant's `step_one` until a collapse (the
state leaves the bounds, or a NaN/infinite force makes it NaN) or `max_steps`; on a live plant,
or a simulated one whose `step_one` is plain Python, the same regulator runs step by step through
the plant's session (`Fixed`, as section 8.2 proposes for the rig), with the same arithmetic
(`act` calls the compiled force of the trial) and the same flop charge per step.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numba import njit, prange

from poleharness.budget import FlopCounter, dot
from poleharness.nn.network import Network
from poleharness.plant import SimulatedPlant, outside


@njit(cache=True)
def linear_force(gains: np.ndarray, bias: float, bang: float, state) -> float:
    """u = k.s + b, or bang * sign(k.s + b) when bang > 0 (`state` an array or a tuple)."""
    v = bias
    for i in range(len(state)):
        v += gains[i] * state[i]
    if bang > 0.0:
        return bang if v > 0.0 else -bang
    return v


@njit  # not cached: numba's cache cannot key on the `step_one` function argument (it would grow)
def linear_trial(step_one, p, bounds, gains, bias, bang, state, max_steps):
    """One whole trial under `linear_force`: (steps taken, collapsed, final state)."""
    for steps in range(1, max_steps + 1):
        state = step_one(state, linear_force(gains, bias, bang, state), p)
        if outside(state, bounds):
            return steps, True, state
    return max_steps, False, state


@njit(parallel=True)  # not cached, as linear_trial
def linear_trials(step_one, p, bounds, gains, bias, bang, starts, max_steps):
    """Independent trials, threaded over rows: regulator `gains[i]` (b, 4) from `starts[i]` (b, 4);
    returns (steps, collapsed) arrays. The batch form of `linear_trial` (same arithmetic), for
    evaluating many regulators at once."""
    steps = np.empty(starts.shape[0], dtype=np.int64)
    collapsed = np.empty(starts.shape[0], dtype=np.bool_)
    for i in prange(starts.shape[0]):
        state = (starts[i, 0], starts[i, 1], starts[i, 2], starts[i, 3])
        steps[i], collapsed[i], _ = linear_trial(step_one, p, bounds, gains[i], bias, bang, state, max_steps)
    return steps, collapsed


@njit(cache=True)
def mlp_force(w1: np.ndarray, w2: np.ndarray, state) -> float:
    """u = W2 [tanh(W1 [s, 1]), 1]: one hidden tanh layer, a linear output."""
    u = w2[0, w2.shape[1] - 1]
    n_in = w1.shape[1] - 1
    for h in range(w1.shape[0]):
        a = w1[h, n_in]
        for i in range(n_in):
            a += w1[h, i] * state[i]
        u += w2[0, h] * np.tanh(a)
    return u


@njit
def mlp_trial(step_one, p, bounds, w1, w2, state, max_steps):
    """One whole trial under `mlp_force`: (steps taken, collapsed, final state)."""
    for steps in range(1, max_steps + 1):
        state = step_one(state, mlp_force(w1, w2, state), p)
        if outside(state, bounds):
            return steps, True, state
    return max_steps, False, state


@dataclass(frozen=True)
class Regulator:
    """A parametrised regulator for a plant with `n_state` state variables."""

    kind: str = "linear"  # linear or mlp
    hidden: int = 5
    n_state: int = 4

    @property
    def network(self) -> Network:
        return Network(self.n_state, self.hidden, 1)

    @property
    def n_params(self) -> int:
        return self.n_state + 1 if self.kind == "linear" else self.network.n_weights

    @property
    def flops_per_step(self) -> int:
        """linear: a length-4 dot product and the bias (8); mlp: one forward pass of its network."""
        return dot(self.n_state) + 1 if self.kind == "linear" else self.network.forward_flops(1)

    def weights(self, params: np.ndarray) -> tuple:
        """The arguments the compiled force takes: (gains, bias) or (W1, W2), float64, contiguous."""
        params = np.asarray(params, dtype=np.float64)
        if self.kind == "linear":
            return np.ascontiguousarray(params[:-1]), float(params[-1])
        w1, w2, _ = self.network.unpack(params)
        return np.ascontiguousarray(w1), np.ascontiguousarray(w2)

    def act(self, params: np.ndarray, state) -> float:
        """The force at one state: the arithmetic of the compiled trial, one step of it (charges
        nothing; `Fixed` charges `flops_per_step` per step, as the harness does for a trial)."""
        return self.force(self.weights(params), state)

    def force(self, weights: tuple, state) -> float:
        """`act` with the parameters already unpacked by `weights`."""
        if self.kind == "linear":
            return float(linear_force(weights[0], weights[1], 0.0, state))
        return float(mlp_force(weights[0], weights[1], state))

    def trial(self, plant: SimulatedPlant, params: np.ndarray, start: np.ndarray, max_steps: int) -> tuple[int, bool]:
        """One compiled trial with `params` held fixed: (steps, collapsed). Needs `plant.compiled`."""
        step_one, p, bounds = type(plant).step_one, plant.p, plant.bounds
        weights = self.weights(params)
        if self.kind == "linear":
            steps, collapsed, _ = linear_trial(step_one, p, bounds, weights[0], weights[1], 0.0, tuple(start), max_steps)
        else:
            steps, collapsed, _ = mlp_trial(step_one, p, bounds, weights[0], weights[1], tuple(start), max_steps)
        return int(steps), bool(collapsed)


@dataclass
class Fixed:
    """A regulator with its parameters held fixed, in the online learner's shape (`start_trial`,
    `act`, `learn`) so the step-by-step trial loop drives it: each `act` charges
    `regulator.flops_per_step` before computing the force (as a compiled trial charges
    `steps * flops_per_step` for the steps its flop cap allows), and nothing is learned."""

    regulator: Regulator
    params: np.ndarray
    flops: FlopCounter
    _weights: tuple = field(init=False, repr=False)

    def __post_init__(self) -> None:
        self._weights = self.regulator.weights(self.params)

    def start_trial(self, state: np.ndarray) -> None:
        """Nothing to reset: the parameters are fixed for the trial."""

    def act(self, state: np.ndarray) -> float:
        self.flops.charge(self.regulator.flops_per_step)
        return self.regulator.force(self._weights, state)

    def learn(self, reward: float, next_state: np.ndarray, failed: bool) -> None:
        """A fixed regulator learns nothing within a trial (section 6.3.5)."""
