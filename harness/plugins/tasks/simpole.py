"""Training task `simpole` (section 3.9.1): 270 random states of the `barto` plant (appendix B)
and random forces as inputs (5), the change of state after one 0.02 s Euler step as targets (4).

The thesis does not give the ranges it sampled; the defaults here are uniform over the plant's
bounds for theta (+-12 degrees) and x (+-2.4 m), +-2 rad/s and +-2 m/s for the velocities (about
the range a balancing trial visits), and +-10 N for the force (the ASE's bang-bang magnitude).
Each is a parameter, as are the number of patterns and the data seed.
"""

from __future__ import annotations

import math

import numpy as np

from poleharness import hookimpl
from poleharness.params import MAX_PATTERNS, Param
from poleharness.plugins.plants.barto import Barto
from poleharness.task import TrainingTask


class SimPole(TrainingTask):
    """simpole: one Euler step of the barto cart-pole, (state, force) -> change of state (section 3.9.1)."""

    name = "simpole"
    description = __doc__
    parameters = (
        Param("patterns", 270, "number of state/force samples", kind=int, low=1, high=MAX_PATTERNS,
              source="thesis: section 3.9.1 (270 input/target pairs)"),
        Param("theta_max_deg", 12.0, "theta drawn from U(-max, max), degrees; up to 180", low=0.0, low_open=True,
              high=180.0, source="harness: the plant's bounds (table B.2); section 3.9.1 says only 'random positions'"),
        Param("theta_dot_max", 2.0, "theta_dot from U(-max, max), rad/s; up to 100", low=0.0, low_open=True, high=100.0,
              source="harness: about the range a balancing trial visits; section 3.9.1 gives none"),
        Param("x_max", 2.4, "x from U(-max, max), m; up to 100", low=0.0, low_open=True, high=100.0,
              source="harness: the plant's bounds (table B.2); section 3.9.1 says only 'random positions'"),
        Param("x_dot_max", 2.0, "x_dot from U(-max, max), m/s; up to 100", low=0.0, low_open=True, high=100.0,
              source="harness: about the range a balancing trial visits; section 3.9.1 gives none"),
        Param("force_max", 10.0, "force from U(-max, max), N; up to 1000", low=0.0, low_open=True, high=1000.0,
              source="harness: the bang-bang force's magnitude (10 N); section 3.9.1 gives none"),
        Param("data_seed", 0, "seed of the sample", kind=int, low=0, source="harness: a fixed sample"),
    )

    def data(self):
        q = self.params
        rng = np.random.default_rng(q["data_seed"])
        high = np.array([math.radians(q["theta_max_deg"]), q["theta_dot_max"], q["x_max"], q["x_dot_max"],
                         q["force_max"]])
        inputs = rng.uniform(-high, high, (q["patterns"], 5))
        states = inputs[:, :4]
        plant = Barto()
        return inputs, plant.step(states, inputs[:, 4]) - states


@hookimpl
def register_tasks(register) -> None:
    register(SimPole)
