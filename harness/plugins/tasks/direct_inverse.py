"""Training task `direct-inverse` (section 4.1.2, figure 4.1): the direct inverse problem.

A plant's input/output characteristic y = f(u) is sampled; the network is trained with the
plant's outputs as inputs and the plant's inputs as targets (direct inverse modelling). Where f
is not monotonic the inverse is one-to-many, and the network interpolates between the branches,
"producing inappropriate control actions" (section 4.1.2).

The thesis gives no formula for figure 4.1's characteristic. This task uses the cubic
f(u) = u^3 - 3u on u in [-`reach`, `reach`] (default 2.5): it rises, falls between its extremes
f(-1) = 2 and f(1) = -2, and rises again, so every demanded output in (-2, 2) has three inputs
that produce it, the shape of a plant characteristic with a fold. `points` evenly spaced samples
(default 26, u = -2.5, -2.3, ..., 2.5) are the training set; the network is the thesis's 1-5-1
(the default network: 5 tanh hidden nodes, a linear output).

`extras` records what figure 4.1 draws (`poleharness.analysis.report.training.direct_inverse_figures`): the
characteristic on a fine grid (`characteristic`), the samples (`samples`), and the network's
interpolation of the inverse over the sampled outputs' range (`interpolation`); and the control
error of using the network as the controller: the RMS over that grid of f(net(y)) - y, the
difference between the output the network's action produces and the output demanded
(`control_error_rms`), and the median of its magnitude (`control_error_median`, which the
cubic's steep ends do not dominate); a true inverse makes both 0.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from poleharness import hookimpl
from poleharness.nn.objective import Objective
from poleharness.params import MAX_PATTERNS, Param
from poleharness.task import TrainingTask

#: Points of the fine grids the extras record.
GRID = 201


def characteristic(u: np.ndarray) -> np.ndarray:
    """The plant's input/output characteristic y = u^3 - 3u (see the module docstring)."""
    return u**3 - 3.0 * u


class DirectInverse(TrainingTask):
    """direct-inverse: a 1-5-1 network fitted to the one-to-many inverse of a folded characteristic (figure 4.1)."""

    name = "direct-inverse"
    description = __doc__
    default_max_flops = 1e7
    parameters = (
        Param("points", 26, "samples of the characteristic, evenly spaced in u", kind=int, low=2, high=MAX_PATTERNS,
              source="harness: figure 4.1 shows the samples as circles but gives no number"),
        Param("reach", 2.5, "the characteristic is sampled on u in [-reach, reach]", low=1.0, low_open=True,
              high=100.0, source="harness: beyond the fold at |u| = 1 on both sides, as figure 4.1's characteristic"),
    )

    def data(self):
        u = np.linspace(-self.params["reach"], self.params["reach"], self.params["points"])
        return characteristic(u)[:, None], u[:, None]

    def extras(self, objective: Objective, w: np.ndarray) -> dict[str, Any]:
        """Figure 4.1's curves and the control error of the network used as an inverse."""
        reach = self.params["reach"]
        u = np.linspace(-reach, reach, GRID)
        y = np.linspace(float(self.x.min()), float(self.x.max()), GRID)
        net_u = objective.net.forward(np.asarray(w, dtype=np.float64), y[:, None]).o[:, 0]
        error = characteristic(net_u) - y
        return {
            "characteristic": {"u": u.tolist(), "y": characteristic(u).tolist()},
            "samples": {"u": self.t[:, 0].tolist(), "y": self.x[:, 0].tolist()},
            "interpolation": {"y": y.tolist(), "u": net_u.tolist()},
            "control_error_rms": float(np.sqrt(np.mean(error**2))),
            "control_error_median": float(np.median(np.abs(error))),
        }


@hookimpl
def register_tasks(register) -> None:
    register(DirectInverse)
