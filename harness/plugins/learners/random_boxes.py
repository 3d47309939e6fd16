"""Learner `random-boxes`: policies drawn uniformly at random from the discrete policy space —
the baseline of figure 2.5 (section 2.5). No learning.

At the start of every trial each box gets an action, -force or +force with probability 1/2 each,
drawn from the run's generator, and the policy is held fixed through the trial: a run of 5000
trials samples 5000 policies. One more action is drawn for the region outside every box (reached
only with a bounded decoder on a plant with wider bounds, e.g. barto162 on geva), so that region
acts as one more box; with barto162 on barto it is never used.

Flops per step: decoding the state, sum_j (2 + E_j) over the edges E_j of each state variable
(`decode_flops`: 19 for barto162, 28 for 1296), whatever n_boxes; the force is a table lookup.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from poleharness import hookimpl
from poleharness.decoder import find_box
from poleharness.learner import TrialKernel
from poleharness.plant import SimulatedPlant, outside
from poleharness.plugins.learners.boxes import BOXES_PARAMS, BoxesLearner
from poleharness.plugins.learners.q_boxes import decode_flops
from poleharness.preset import FOLLOWS_THESIS


@njit(cache=True)
def policy_force(table: np.ndarray, state, edges, offsets, strides, low, high) -> float:
    """The fixed policy's force in the box of `state`; table[-1] is the force outside every box."""
    return table[find_box(state, edges, offsets, strides, low, high)]


@njit  # not cached: it takes the `step_one` function as an argument
def policy_trial(step_one, p, bounds, edges, offsets, strides, low, high, table, state, max_steps):
    """One whole trial under the fixed policy `table`: (steps, collapsed)."""
    for steps in range(1, max_steps + 1):
        state = step_one(state, policy_force(table, state, edges, offsets, strides, low, high), p)
        if outside(state, bounds):
            return steps, True
    return max_steps, False


class RandomBoxes(BoxesLearner):
    """A new uniformly random boxes policy every trial (figure 2.5); no learning."""

    name = "random-boxes"
    presets = FOLLOWS_THESIS
    description = __doc__
    parameters = BOXES_PARAMS

    def __init__(self, plant, rng, flops, registry=None, **overrides) -> None:
        super().__init__(plant, rng, flops, registry, **overrides)
        self.flops_per_step = decode_flops(self.decoder)

    def start_trial(self, state: np.ndarray) -> None:
        signs = 2.0 * self.rng.integers(0, 2, self.n_boxes + 1) - 1.0
        self.table = self.params["force"] * signs

    def act(self, state: np.ndarray) -> float:
        self.flops.charge(self.flops_per_step)
        return policy_force(self.table, state, *self.decoder.arrays)

    def trial_kernel(self, plant: SimulatedPlant) -> TrialKernel:
        step_one, p, bounds = type(plant).step_one, plant.p, plant.bounds

        def run(state: np.ndarray, max_steps: int) -> tuple[int, bool]:
            return policy_trial(step_one, p, bounds, *self.decoder.arrays, self.table, tuple(state), max_steps)

        return TrialKernel(run, self.flops_per_step)


@hookimpl
def register_learners(register) -> None:
    register(RandomBoxes)
