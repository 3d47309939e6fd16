"""Fixed regulators whose parameters policy search tunes (chapter 6), and their compiled trials.

`linear`: u = k.s + b, four gains and a bias, five parameters (figure 6.1; the `linear`
learner's regulator too). `mlp`: one hidden layer of tanh nodes and a linear output, the
poleharness.nn weight layout (biases as weights), `hidden` settable. A trial holds the parameters
fixed (section 6.3.5) and runs compiled on a simulated plant's `step_one` until a collapse (the
state leaves the bounds, or a NaN/infinite force makes it NaN) or `max_steps`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit, prange

from poleharness.budget import dot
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

    def force(self, params: np.ndarray, state: np.ndarray) -> float:
        if self.kind == "linear":
            return float(linear_force(params[:-1], params[-1], 0.0, state))
        w1, w2, _ = self.network.unpack(params)
        return float(mlp_force(np.ascontiguousarray(w1), np.ascontiguousarray(w2), state))

    def trial(self, plant: SimulatedPlant, params: np.ndarray, start: np.ndarray, max_steps: int) -> tuple[int, bool]:
        """One trial with `params` held fixed: (steps, collapsed)."""
        step_one, p, bounds = type(plant).step_one, plant.p, plant.bounds
        params = np.asarray(params, dtype=np.float64)
        if self.kind == "linear":
            steps, collapsed, _ = linear_trial(step_one, p, bounds, params[:-1], params[-1], 0.0, tuple(start), max_steps)
        else:
            w1, w2, _ = self.network.unpack(params)
            steps, collapsed, _ = mlp_trial(step_one, p, bounds, np.ascontiguousarray(w1), np.ascontiguousarray(w2),
                                            tuple(start), max_steps)
        return int(steps), bool(collapsed)
