"""Training task `saddle`: a small regression data set, t = x1 x2 on a grid over [-1, 1]^2.

Two inputs, one linear output, sum-squared error (eqs 3.4-3.5). The data are a pure function of
the task's one parameter, `points` per axis, so every optimizer and seed sees the same set.
"""

from __future__ import annotations

import numpy as np

from poleharness.params import Param
from poleharness.task import TrainingTask


class Saddle(TrainingTask):
    """t = x1 x2 on a points x points grid over [-1, 1]^2 (two inputs, one output)."""

    name = "saddle"
    description = "Regression of the saddle t = x1 x2 on a grid over [-1, 1]^2"
    parameters = (Param("points", 7, "grid points per axis", kind=int, low=2, high=40,
                        source="harness: a grid small enough for a quick check"),)
    default_max_flops = 1e6

    def data(self) -> tuple[np.ndarray, np.ndarray]:
        axis = np.linspace(-1.0, 1.0, self.params["points"])
        x1, x2 = np.meshgrid(axis, axis)
        x = np.column_stack([x1.ravel(), x2.ravel()])
        return x, (x[:, 0] * x[:, 1])[:, None]
