"""Learner `one-plus-one`: a (1+1) evolution strategy on the regulator's parameters (chapter 6's
policy-search shape), with Rechenberg's 1/5 success rule.

The first proposal is the parent, all zeros. Every later proposal is a child, parent + sigma z with
z ~ N(0, I) from the run's generator. `tell` keeps the child when its trial lasted at least as
long as the parent's (f = 1/duration, eq 6.2, is no worse) and multiplies sigma by `grow`, else by
grow^(-1/4), so sigma holds still at a success rate of 1/5. The search has converged when sigma
falls below `sigma_min`, which ends the run.

Flops (poleharness.budget's table): a child costs 3 per parameter (the draw, the scaling, the
sum); `tell` costs 2 (the comparison and the step-size update).
"""

from __future__ import annotations

import numpy as np

from poleharness.learner import REGULATOR_PARAMS, PolicySearchLearner
from poleharness.params import Param


class OnePlusOne(PolicySearchLearner):
    """A (1+1)-ES on the regulator with the 1/5 success rule."""

    name = "one-plus-one"
    description = "A (1+1) evolution strategy on the regulator's parameters, with the 1/5 success rule"
    parameters = REGULATOR_PARAMS + (
        Param("sigma", 5.0, "initial step size of a child", low=0.0, low_open=True, high=1e100,
              source="harness: this example's choice"),
        Param("grow", 1.5, "step-size factor after a success (grow^(-1/4) after a failure)", low=1.0, low_open=True,
              source="harness: this example's choice"),
        Param("sigma_min", 1e-3, "the search has converged when the step size falls below this", low=0.0,
              source="harness: a convergence tolerance"),
    )

    def __init__(self, plant, rng, flops, registry=None, **overrides) -> None:
        super().__init__(plant, rng, flops, registry, **overrides)
        self.parent = np.zeros(self.n_params)
        self.parent_steps = -1
        self.sigma = self.params["sigma"]
        self.shrink = self.params["grow"] ** -0.25

    def propose(self) -> np.ndarray:
        if self.parent_steps < 0:
            return self.parent.copy()
        self.flops.charge(3 * self.n_params)
        return self.parent + self.sigma * self.rng.standard_normal(self.n_params)

    def tell(self, params: np.ndarray, steps: int) -> None:
        self.flops.charge(2)
        if steps >= self.parent_steps:
            if self.parent_steps >= 0:
                self.sigma *= self.params["grow"]
            self.parent, self.parent_steps = np.array(params), steps
        else:
            self.sigma *= self.shrink
        self.converged = self.sigma < self.params["sigma_min"]
