"""Training task `errorbars` (figure 3.2): MacKay's error bars on a sampled sinusoid with a gap.

Data: sin(x) plus Gaussian noise at points spread over [-3, 3] except the gap (-1, 1). The
network is trained on the misfit of eq 3.6, beta E_D + alpha E_W, with beta = 1 / noise^2 (the
noise precision, as MacKay sets it, so that v(x) is in the units of the targets squared) and a
weight term alpha (which keeps the Hessian invertible);
after training the error bars v(x) = g^T H^-1 g (eq 3.2) are evaluated on a grid reaching beyond
the data, and the result records them with their means inside the data, in the gap and outside
the data: MacKay's bars widen where there are no data.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from poleharness import hookimpl
from poleharness.budget import FlopCounter
from poleharness.nn.derivatives import error_bars
from poleharness.nn.network import Network
from poleharness.nn.objective import Objective
from poleharness.params import MAX_PATTERNS, Param
from poleharness.task import TrainingTask


class ErrorBars(TrainingTask):
    """errorbars: MacKay's error bars (eq 3.2) on a sinusoid sampled with a gap (figure 3.2)."""

    name = "errorbars"
    description = __doc__
    default_max_flops = 1e7
    parameters = (
        Param("points", 40, "samples, spread evenly over [-3, -gap] and [gap, 3]", kind=int, low=2, high=MAX_PATTERNS,
              source="harness: figure 3.2 gives no number of points"),
        Param("gap", 1.0, "half-width of the gap around 0 with no data", low=0.0, high=3.0, high_open=True,
              source="harness: figure 3.2 shows a gap but gives no width"),
        # noise^2 underflows to 0 below ~1e-154 (beta = 1/0), and the misfit's scale beta grows as
        # 1/noise^2: from 1e-4 (beta <= 1e8) the misfit, its Hessian and the error bars stay finite.
        Param("noise", 0.05, "standard deviation of the target noise; beta = 1/noise^2 (eq 3.6)", low=1e-4, high=10.0,
              source="harness: figure 3.2 gives no noise level"),
        Param("alpha", 0.01, "weight-decay coefficient of the misfit (eq 3.6)", low=0.0, low_open=True, high=1e6,
              source="thesis: figure 3.2 (all decay terms alpha = 0.01)"),
        Param("reach", 5.0, "error bars are evaluated on [-reach, reach]", low=3.0, low_open=True, high=100.0,
              source="harness: where figure 3.2's error bars diverge, beyond the data"),
        Param("data_seed", 0, "seed of the noise", kind=int, low=0, source="harness: a fixed sample"),
    )

    def data(self):
        q = self.params
        half = q["points"] // 2
        x = np.concatenate([np.linspace(-3.0, -q["gap"], half), np.linspace(q["gap"], 3.0, q["points"] - half)])
        noise = np.random.default_rng(q["data_seed"]).normal(0.0, q["noise"], x.size)
        return x[:, None], (np.sin(x) + noise)[:, None]

    @property
    def beta(self) -> float:
        return 1.0 / self.params["noise"] ** 2

    def objective(self, net: Network, flops: FlopCounter) -> Objective:
        return Objective(net, self.x, self.t, "sse", alpha=self.params["alpha"], beta=self.beta, flops=flops)

    def extras(self, objective: Objective, w: np.ndarray) -> dict[str, Any]:
        q = self.params
        grid = np.linspace(-q["reach"], q["reach"], 101)
        uncharged = self.objective(objective.net, FlopCounter())
        bars = error_bars(uncharged, w, grid[:, None])[:, 0]
        mean = objective.net.forward(w, grid[:, None]).o[:, 0]
        inside = (np.abs(grid) >= q["gap"]) & (np.abs(grid) <= 3.0)
        regions = {"data": inside, "gap": np.abs(grid) < q["gap"], "outside": np.abs(grid) > 3.0}
        return {
            "x": grid.tolist(), "mean": mean.tolist(), "variance": bars.tolist(),
            "mean_variance": {k: float(bars[m].mean()) for k, m in regions.items()},
        }


@hookimpl
def register_tasks(register) -> None:
    register(ErrorBars)
