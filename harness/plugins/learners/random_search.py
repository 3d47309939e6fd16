"""Learner `random-search`: every regulator drawn afresh from N(0, sigma^2) per parameter
(section 6.3.1), the baseline of chapter 6.

The thesis sampled the five parameters of the linear regulator (figure 6.1) from a zero-mean
Gaussian with standard deviation 10 (section 6.3.1, figure 6.4): select the weights at random,
run a trial, repeat. Nothing is learned from the durations, and the search never converges
(`converged` stays False); a run ends at its first success, at `max_trials`, or on a budget.
`stop_on_success=False` samples every trial (the 50,000 regulators of figure 6.4).

Flops: only the draw is charged, 2 per parameter (a normal variate counts as one elementary
function, its scaling by sigma one multiplication).
"""

from __future__ import annotations

import numpy as np

from poleharness import hookimpl
from poleharness.learner import REGULATOR_PARAMS, PolicySearchLearner
from poleharness.params import Param
from poleharness.preset import FOLLOWS_THESIS


class RandomSearch(PolicySearchLearner):
    """Regulator parameters drawn from N(0, sigma^2), sigma = 10 (section 6.3.1); never converges."""

    name = "random-search"
    presets = FOLLOWS_THESIS
    description = __doc__
    parameters = REGULATOR_PARAMS + (
        Param("sigma", 10.0, "standard deviation of every drawn parameter (section 6.3.1); at most 1e300, so "
              "every draw is finite", low=0.0, low_open=True, high=1e300, source="thesis: section 6.3.1"),
    )

    def propose(self) -> np.ndarray:
        self.flops.charge(2 * self.n_params)
        return self.params["sigma"] * self.rng.standard_normal(self.n_params)

    def tell(self, params: np.ndarray, steps: int) -> None:
        """Random search learns nothing from a trial."""


@hookimpl
def register_learners(register) -> None:
    register(RandomSearch)
