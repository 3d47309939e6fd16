"""Training task `classify` (section 3.9.1, figure 3.4): three 2-D Gaussian classes with one
covariance, diag(0.95, 1.05) (eq 3.62) rotated by 60 degrees, means (0, 0), (2, 0), (0, 2).
Softmax outputs and the negative log probability (eqs 3.7-3.9); full connectivity by default
(figure 3.22) and a budget of 1e8 flops. The thesis does not give the number of points; 100 per
class by default (a parameter), drawn with the data seed.
"""

from __future__ import annotations

import math

import numpy as np

from poleharness import hookimpl
from poleharness.params import MAX_PATTERNS, Param
from poleharness.task import TrainingTask

MEANS = np.array([[0.0, 0.0], [2.0, 0.0], [0.0, 2.0]])


def covariance(angle_deg: float = 60.0) -> np.ndarray:
    """C = R diag(0.95, 1.05) R^T, R the rotation by `angle_deg` (eq 3.62)."""
    a = math.radians(angle_deg)
    r = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
    return r @ np.diag([0.95, 1.05]) @ r.T


class Classify(TrainingTask):
    """classify: three rotated Gaussian classes in 2-D, softmax outputs (section 3.9.1)."""

    name = "classify"
    description = __doc__
    loss = "logprob"
    default_connectivity = "full"
    default_max_flops = 1e8
    parameters = (
        Param("per_class", 100, "points drawn from each class", kind=int, low=1, high=MAX_PATTERNS // 3,
              source="harness: section 3.9.1 does not give the number of points"),
        Param("data_seed", 0, "seed of the sample", kind=int, low=0, source="harness: a fixed sample"),
    )

    def data(self):
        rng = np.random.default_rng(self.params["data_seed"])
        n = self.params["per_class"]
        chol = np.linalg.cholesky(covariance())
        x = np.concatenate([m + rng.standard_normal((n, 2)) @ chol.T for m in MEANS])
        t = np.repeat(np.eye(3), n, axis=0)
        return x, t


@hookimpl
def register_tasks(register) -> None:
    register(Classify)
