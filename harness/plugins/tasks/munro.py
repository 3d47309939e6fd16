"""Training task `munro` (section 3.10, figures 3.23-3.26): training without targets.

Network 2, a 1-5-1 tanh network, is first trained on the `sin` data (x = -3, -2.8, ..., 3) with
BFGS (scipy's, to its default tolerance, as the thesis used BFGS) and then frozen. The network
being optimised is network 1, the front end: the pair network2(network1(x)) is fitted to
cos(x) on the same inputs. The gradient with respect to network 1's weights is found by
back-propagating through network 2 to its input and on through network 1 (section 3.10);
Hv products, which this composite objective has no R pass for, are central differences of
gradients (two gradients each, charged as such). The result records network 2's own training
error and the mapping network 2 forms along network 1's outputs (figure 3.26).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache
from typing import Any

import numpy as np
import scipy.optimize

from poleharness import hookimpl
from poleharness.budget import FlopCounter, axpy
from poleharness.nn import backprop, losses
from poleharness.nn.derivatives import FD_STEP
from poleharness.nn.network import DERIVATIVE_FLOPS, Forward, Network, matmul
from poleharness.nn.objective import Objective
from poleharness.params import Param
from poleharness.plugins.tasks.functions import grid
from poleharness.task import TrainingTask


@dataclass(frozen=True)
class Joined:
    """Forward passes of both networks: network 1 on x, network 2 on network 1's output."""

    front: Forward
    model: Forward


class JoinedObjective(Objective):
    """1/2 sum (network2(network1(x)) - t)^2 as a function of network 1's weights."""

    def __init__(self, front: Network, model: Network, model_w: np.ndarray, x: np.ndarray, t: np.ndarray,
                 flops: FlopCounter) -> None:
        super().__init__(front, x, t, "sse", flops=flops)
        self.model, self.model_w = model, model_w

    def f_flops(self) -> int:
        p = self.patterns
        return self.net.forward_flops(p) + self.model.forward_flops(p) + losses.value_flops("sse", p, 1)

    def grad_flops(self) -> int:
        p, h = self.patterns, self.model.n_hidden
        through_model = p * h * DERIVATIVE_FLOPS + p * (h + matmul(1, h, 1))  # d network2 / d input
        return losses.delta_flops("sse", p, 1) + through_model + p + backprop.gradient_flops(self.net, p)

    def hvp_flops(self) -> int:
        n = self.n_weights
        return 2 * (self.f_flops() + self.grad_flops()) + 2 * axpy(n) + 2 * n  # two gradients, their difference / 2 eps

    def _evaluate(self, w: np.ndarray) -> tuple[Joined, float]:
        front = self.net.forward(w, self.x)
        model = self.model.forward(self.model_w, front.o)
        return Joined(front, model), losses.value("sse", model.o, model.a2, self.t)

    def _backward(self, point) -> tuple[np.ndarray, None]:
        joined: Joined = point.fwd
        w1, w2, _ = self.model.unpack(self.model_w)
        d1 = self.model.sigma_prime(joined.model.z)
        dy_du = (d1 * w2[0, :-1]) @ w1[:, :-1]  # P x 1: network 2's output w.r.t. its input
        delta_u = losses.delta("sse", joined.model.o, self.t) * dy_du
        g, _ = backprop.gradient(self.net, point.w, joined.front, delta_u)
        return g, None

    def hvp(self, w: np.ndarray, v: np.ndarray) -> np.ndarray:
        self.evaluations["hvp"] += 1
        eps = FD_STEP
        n = self.n_weights
        self.flops.charge(2 * axpy(n) + 2 * n)  # w +- eps v, then the difference and its division (hvp_flops)
        plus, minus = self.grad(w + eps * v), self.grad(w - eps * v)
        self.evaluations["grad"] -= 2  # counted as an hvp, charged as its two gradients and the above
        return (plus - minus) / (2 * eps)

    def training_error(self, w: np.ndarray) -> float:
        _, f = self._evaluate(np.asarray(w, dtype=np.float64))
        return 2.0 * f / self.patterns


@cache
def train_model(hidden: int, seed: int) -> tuple[Network, np.ndarray, float]:
    """Network 2: a 1-`hidden`-1 tanh network fitted to sin by BFGS (figure 3.24). Cached: every
    run (and a bench's planning of it) needs the same frozen network; its weights are read only."""
    x = grid()
    net = Network(1, hidden, 1)
    objective = Objective(net, x, np.sin(x))
    w0 = net.initial_weights(np.random.default_rng(seed))
    fit = scipy.optimize.minimize(objective.f_and_grad, w0, jac=True, method="BFGS")
    fit.x.setflags(write=False)  # shared by every caller of the cache
    return net, fit.x, objective.training_error(fit.x)


class Munro(TrainingTask):
    """munro: fit network 1 so that a frozen sine network 2 after it forms cos(x) (section 3.10)."""

    name = "munro"
    description = __doc__
    parameters = (
        # network 2 is fitted by scipy's BFGS when the task is made, outside the flop budget: kept small
        Param("model_hidden", 5, "hidden nodes of network 2, the frozen sine network (figure 3.24); up to 50",
              kind=int, low=1, high=50, source="thesis: figure 3.24 (a 1-5-1 network)"),
        Param("model_seed", 0, "seed of network 2's initial weights", kind=int, low=0,
              source="harness: a fixed network 2"),
    )

    def __init__(self, **overrides: Any) -> None:
        super().__init__(**overrides)
        self.model, self.model_w, self.model_error = train_model(self.params["model_hidden"], self.params["model_seed"])

    def data(self):
        x = grid()
        return x, np.cos(x)

    def objective(self, net: Network, flops: FlopCounter) -> Objective:
        return JoinedObjective(net, self.model, self.model_w, self.x, self.t, flops)

    def extras(self, objective: Objective, w: np.ndarray) -> dict[str, Any]:
        """Network 2's sine fit, and the joined mapping and network 1's outputs (figures 3.25-3.26)."""
        front = objective.net.forward(w, self.x).o
        joined = self.model.forward(self.model_w, front).o
        return {
            "model_training_error": self.model_error,
            "x": self.x[:, 0].tolist(),
            "network1": front[:, 0].tolist(),
            "joined": joined[:, 0].tolist(),
        }


@hookimpl
def register_tasks(register) -> None:
    register(Munro)
