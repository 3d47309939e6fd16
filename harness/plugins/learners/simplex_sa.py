"""Learner `simplex-sa`: the simulated-annealing variant of the downhill simplex (section 6.3.4),
in the manner of Numerical Recipes' amebsa (Press et al. 1992, section 10.9), written here from
the published algorithm on the moves of `simplex` (the same code, with a temperature).

Thermal fluctuations let a worse point in: at temperature T every iteration adds a positive,
logarithmically distributed variable T * (-log u) (u uniform on (0, 1]) to each stored vertex
value before the vertices are ranked, and subtracts a fresh one from each trial point's value
before it is compared with the worst vertex; the values stored are the true ones. So a trial
that is worse than the worst vertex may replace it, with a probability that falls with T.

Annealing schedule (section 6.3.4): blocks of `block` iterations at a fixed temperature,
T = t0 exp(-i) after i blocks; the thesis used blocks of 10 and 20 and t0 = 1 (the multiplier is
a parameter here; f = 1/duration is in 1/steps, eq 6.2). What a block counts is ambiguous, so it
is the parameter `block_unit`:
- "trials" (the default): as amebsa counts its iterations, in function evaluations: a block ends
  at the first iteration that starts after it has used `block` trials (NR's, one past). A
  simplex iteration takes 1 to n + 2 trials (reflection, expansion or contraction, shrink), so a
  block of 10 trials is 2 to 10 iterations.
- "iterations" (the thesis preset): as figure 6.6's caption says, "10 iterations at each
  temperature": a block is `block` simplex iterations, whatever trials they take, so the
  temperature falls more slowly.
The n + 1 trials of the initial simplex (`simplex`'s, section 6.3.3) belong to no block. T
underflows to 0 after about 745 blocks, where the search is the plain simplex.

The best point ever evaluated is kept (`best_params`, `best_steps`; amebsa's pb, yb); the
simplex itself may have wandered from it. Convergence is amebsa's: the plain simplex's test on
the fluctuated values, so it fires only once T is small against the spread (NR's driver stops
there too); the simplex never becomes degenerate (`simplex`'s `xtol`).

Flops: `simplex`'s, plus 3 per fluctuation (the draw, the scaling, the sum) and 4 per iteration
for the schedule.
"""

from __future__ import annotations

import math
from typing import Any

from poleharness import hookimpl
from poleharness.params import Param
from poleharness.plugins.learners.simplex import Simplex
from poleharness.preset import THESIS


class SimplexSA(Simplex):
    """The simplex with thermal fluctuations, T = t0 exp(-i) after i blocks (section 6.3.4, NR amebsa)."""

    name = "simplex-sa"
    #: thesis: figure 6.6, "10 iterations at each temperature", counted in simplex iterations.
    presets = {THESIS: {"block_unit": "iterations"}}
    description = __doc__
    parameters = Simplex.parameters + (
        Param("block", 10, "iterations at each temperature, counted in block_unit (the thesis: 10 and 20)",
              kind=int, low=1, source="thesis: section 6.3.4 and figure 6.6 (blocks of 10 and 20)"),
        Param("block_unit", "trials", "what a block counts: trials (function evaluations, as amebsa counts its "
              "iterations) or iterations (simplex iterations, as figure 6.6 says)", kind=str,
              choices=("trials", "iterations"),
              source="authors: Press et al. 1992 (amebsa counts iterations in function evaluations; figure 6.6 "
                     "says 'iterations at each temperature', the thesis preset)"),
        Param("t0", 1.0, "temperature multiplier: T = t0 exp(-i) after i blocks (the thesis: 1)", low=0.0,
              source="thesis: section 6.3.4 (T = exp(-i))"),
    )

    def __init__(self, plant, rng, flops, registry=None, **overrides: Any) -> None:
        super().__init__(plant, rng, flops, registry, **overrides)
        self.blocks = 0
        self._block_start = self.n_params + 1  # block_unit "trials": the trial count the block began at
        self._block_iterations = 0  # block_unit "iterations": the iterations of this block so far

    def _temperature(self) -> float:
        """T = t0 exp(-i) after i blocks, called once per iteration: the next block begins once this
        one has used `block` trials, or `block` iterations (`block_unit`)."""
        self.flops.charge(4)
        block = self.params["block"]
        if self.params["block_unit"] == "trials":
            if self.trials - self._block_start >= block:
                self.blocks += 1
                self._block_start = self.trials
        else:
            if self._block_iterations == block:
                self.blocks += 1
                self._block_iterations = 0
            self._block_iterations += 1
        return self.params["t0"] * math.exp(-self.blocks)


@hookimpl
def register_learners(register) -> None:
    register(SimplexSA)
