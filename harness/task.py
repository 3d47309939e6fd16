"""Training tasks (chapter 3): data, the loss and default network they call for, a budget.

A registered training task is a class with `name`, `description`, `parameters` (data choices
the thesis leaves open, each a `Param`), `loss`, `default_connectivity`, `default_max_flops`,
and `data() -> (x, t)`. It may override `objective()` (a task whose objective is not a plain
loss on its data, e.g. Munro's) and `extras()` (task-specific results written with the run).
Data are a pure function of the task's parameters (random tasks take a `data_seed`), so every
optimizer and seed sees the same training set, as in the thesis.
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np

from poleharness.budget import FlopCounter
from poleharness.errors import HarnessError
from poleharness.nn.losses import OUTPUT_OF
from poleharness.nn.network import Network
from poleharness.nn.objective import Objective
from poleharness.params import MAX_NODE_VALUES, Param, resolve


class TrainingTask:
    """Base of registered training tasks; configured by `__init__(**overrides)`."""

    name: ClassVar[str]
    description: ClassVar[str]
    parameters: ClassVar[tuple[Param, ...]] = ()
    loss: ClassVar[str] = "sse"
    default_connectivity: ClassVar[str] = "layered"
    default_max_flops: ClassVar[float] = 1e6

    def __init__(self, **overrides: Any) -> None:
        self.params = resolve(self.parameters, overrides, f"task {self.name!r}")
        self.x, self.t = self.data()

    def data(self) -> tuple[np.ndarray, np.ndarray]:
        raise NotImplementedError

    @property
    def n_in(self) -> int:
        return self.x.shape[1]

    @property
    def n_out(self) -> int:
        return self.t.shape[1]

    def network(self, hidden: int = 5, activation: str = "tanh", connectivity: str | None = None,
                output: str | None = None) -> Network:
        """The network this task trains: the thesis's default (5 tanh hidden nodes, layered) with
        the inputs, outputs and output type the task defines; a mismatched output type is an error."""
        wanted = OUTPUT_OF[self.loss]
        if output is not None and output != wanted:
            kind = "classification" if self.loss == "logprob" else "regression"
            raise HarnessError(f"task {self.name!r} is a {kind} task: it needs {wanted} outputs, not {output}")
        net = Network(self.n_in, hidden, self.n_out, activation, wanted, connectivity or self.default_connectivity)
        values = self.x.shape[0] * (net.n_in + net.n_hidden + net.n_out)
        if values > MAX_NODE_VALUES:
            raise HarnessError(
                f"task {self.name!r}: {self.x.shape[0]:,} patterns on a {net.n_in}-{net.n_hidden}-{net.n_out} network "
                f"hold {values:,} node values a pass, more than the limit of {MAX_NODE_VALUES:,}"
            )
        return net

    def objective(self, net: Network, flops: FlopCounter) -> Objective:
        return Objective(net, self.x, self.t, self.loss, flops=flops)

    def extras(self, objective: Objective, w: np.ndarray) -> dict[str, Any]:
        """Task-specific results of a trained network (none by default)."""
        return {}
