"""Policy search inside an identified model (the `model-based` learner's `policy = "search:NAME"`):
any registered policy-search learner (chapter 6's ask/tell shape,
`poleharness.learner.PolicySearchLearner`) runs its loop on rollouts of the model instead of
trials of the plant.

Each evaluation is one rollout from the start state `x0` under the learner's proposed linear
regulator u = k.x + b (figure 6.1; the learner runs with its own defaults, whose regulator is the
linear one), the command clipped to +-`limit` when `limit` > 0: the state advances by the
model's compiled step (`model.kernel`, what `model.predict` computes) until it leaves the plant's
bounds (or is not finite: `poleharness.plant.outside`) or `horizon` steps pass; the learner is
told the rollout's duration in steps, so it minimises eq 6.2's f = 1/duration exactly as on the
plant. The search stops at the first rollout that lasts the horizon (as a run stops at its first
success), when the learner's convergence test fires, or after `evaluations` rollouts; the result
is the longest rollout's regulator (the first of the longest).

Flops: the learner charges its own arithmetic to the counter it was built with (the run's); each
rollout step charges the regulator's `flops_per_step`, the model's `step_flops`, the clip (2)
and the bounds test (2 n comparisons).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from poleharness.budget import FlopCounter
from poleharness.learner import PolicySearchLearner
from poleharness.plant import outside
from poleharness.plugins.learners.dynamics_models import DynamicsModel


@dataclass(frozen=True)
class SearchResult:
    params: np.ndarray | None  # None when no rollout was made
    steps: int  # the longest rollout's duration
    evaluations: int
    reached: bool  # whether a rollout lasted the horizon


@njit  # not cached: numba's cache cannot key on the `step` function argument
def compiled_rollout(step, p, gains: np.ndarray, bias: float, x0: np.ndarray, bounds: np.ndarray, horizon: int,
                     limit: float) -> int:
    """Steps the model step(x, u, p) stays inside `bounds` from x0 under u = gains.x + bias,
    clipped to +-limit when limit > 0 (at most `horizon`)."""
    x = x0.copy()
    for steps in range(1, horizon + 1):
        u = bias
        for j in range(len(x)):
            u += gains[j] * x[j]
        if limit > 0.0:
            u = min(max(u, -limit), limit)
        x = step(x, u, p)
        if outside(x, bounds):
            return steps
    return horizon


def search_in_model(searcher: PolicySearchLearner, model: DynamicsModel, x0: np.ndarray, bounds: np.ndarray,
                    horizon: int, evaluations: int, limit: float, flops: FlopCounter) -> SearchResult:
    """Run `searcher`'s ask/tell loop on model rollouts (module docstring)."""
    regulator = searcher.regulator
    per_step = regulator.flops_per_step + model.step_flops + 2 + 2 * len(x0)
    step, p = model.kernel
    x0 = np.array(x0, dtype=np.float64)
    best, best_steps, done = None, -1, 0
    while done < evaluations and not searcher.converged:
        params = searcher.propose()
        gains, bias = regulator.weights(params)
        steps = int(compiled_rollout(step, p, gains, bias, x0, bounds, horizon, float(limit)))
        flops.charge(steps * per_step)
        searcher.tell(params, steps)
        done += 1
        if steps > best_steps:
            best, best_steps = params.copy(), steps
        if steps >= horizon:
            break
    return SearchResult(best, best_steps, done, best_steps >= horizon)
