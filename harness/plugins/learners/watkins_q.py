"""Learner `watkins-q`: one-step Q-learning (Watkins 1989; eq 2.19) over a boxes decoder.

A cost-to-go Q(i, u) per box i and action u (left = -force, right = +force). After action u in
box i leads to box j:

    Q(i, u) = (1 - alpha) Q(i, u) + alpha (c + discount * min_u' Q(j, u'))      (eq 2.19)

with cost c = 1 at a collapse and 0 otherwise (c = -r for the harness's reinforcement r). A
collapse is terminal: there is no successor term (the collapsed state's value is 0). The action is
the greedy one, argmin_u Q(j, u) with ties broken at random, except that with probability epsilon
it is drawn uniformly (epsilon-greedy); it is chosen after the update. Eq 2.19 names the discount
lambda; its default here, 0.95, is table 2.2's gamma, and the learning rate's, 0.5, table 2.2's beta.

Bound: with costs in {0, 1}, the collapse terminal, 0 < alpha <= 1, discount <= 1 and initial
values in [0, 1], every target lies in [0, 1] (1 at a collapse, discount * min Q in [0, discount]
otherwise), so every Q, a convex combination of values in [0, 1], stays in [0, 1] — tighter
than the 1/(1 - discount) of a cost of 1 on every step. In general Q stays in [min(0, q0), max(1, q0)].

Randomness (ties, exploration) comes from numba's generator, seeded at every trial's start from
the run's seed. A state in no box (a bounded decoder on a plant with wider bounds) is learned as a
collapse (cost 1, terminal) though the trial goes on, as in `ase-ace` and `q-boxes`; acting there,
both values are 0, a tie.

Flops per step (only the visited entries): decoding the new state, sum_j (2 + E_j) over the edges
E_j of each state variable (`decode_flops`); the target, min (1 comparison), times discount and
minus r, 3; eq 2.19's update 4; the greedy choice 2 comparisons; the epsilon test 1 when
epsilon > 0: 9 + sum_j (2 + E_j), 10 + ... with exploration (28 or 29 for barto162, 37 or 38 for
1296), whatever n_boxes. A collapsing step is charged the same.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from poleharness import hookimpl
from poleharness.decoder import Decoder
from poleharness.params import Param
from poleharness.plugins.learners.boxes import BOXES_PARAMS
from poleharness.plugins.learners.q_boxes import TwoActionBoxes, decode_flops, larger, value
from poleharness.preset import FOLLOWS_THESIS


@njit(cache=True)
def epsilon_greedy(q: np.ndarray, box: int, epsilon: float) -> int:
    """argmin_u Q(box, u), ties at random; a uniform action with probability epsilon."""
    if epsilon > 0.0 and np.random.random() < epsilon:
        return np.random.randint(0, 2)
    return larger(-value(q, 0, box), -value(q, 1, box))


@njit(cache=True)
def watkins_update(arrays, consts, box: int, action: int, next_box: int, failed: bool, r: float) -> int:
    """Eq 2.19 for `action` in `box` leading to `next_box` (a box unless `failed`) with
    reinforcement r (cost -r); returns the next action (epsilon-greedy on the updated Q)."""
    (q,) = arrays
    alpha, discount, epsilon = consts
    if failed:
        target = -r                                   # c = 1; the collapsed state's value is 0
    else:
        target = discount * min(q[0, next_box], q[1, next_box]) - r
    if box >= 0:
        q[action, box] = (1.0 - alpha) * q[action, box] + alpha * target
    if failed:
        return action
    return epsilon_greedy(q, next_box, epsilon)


def watkins_flops(decoder: Decoder, epsilon: float) -> int:
    """Flops of one step (module docstring): 9 + sum_j (2 + E_j), one more with exploration."""
    return decode_flops(decoder) + 3 + 4 + 2 + (1 if epsilon > 0 else 0)


class WatkinsQ(TwoActionBoxes):
    """One-step Q-learning (eq 2.19) with epsilon-greedy actions over a boxes decoder."""

    name = "watkins-q"
    presets = FOLLOWS_THESIS
    description = __doc__
    update = staticmethod(watkins_update)
    parameters = BOXES_PARAMS + (
        Param("alpha", 0.5, "learning rate of eq 2.19", low=0.0, high=1.0, low_open=True,
              source="thesis: table 2.2 (its beta, taken as eq 2.19's learning rate)"),
        Param("discount", 0.95, "cost discount of eq 2.19 (the thesis's lambda there)", low=0.0, high=1.0,
              source="thesis: table 2.2 (its gamma, taken as eq 2.19's discount lambda)"),
        Param("epsilon", 0.0, "probability of a uniformly random action (epsilon-greedy)", low=0.0, high=1.0,
              source="harness: greedy; section 2.4 gives no exploration rate"),
        Param("q0", 0.0, "initial cost-to-go of every (box, action)",
              source="harness: every cost-to-go starts at 0, as the merits of q-boxes"),
    )

    def __init__(self, plant, rng, flops, registry=None, **overrides) -> None:
        super().__init__(plant, rng, flops, registry, **overrides)
        q = self.params
        self.q = np.full((2, self.n_boxes), q["q0"])   # rows: left, right
        self.arrays = (self.q,)
        self.consts = (q["alpha"], q["discount"], q["epsilon"])
        self.flops_per_step = watkins_flops(self.decoder, q["epsilon"])

    def first_action(self, box: int) -> int:
        return epsilon_greedy(self.q, box, self.params["epsilon"])


@hookimpl
def register_learners(register) -> None:
    register(WatkinsQ)
