"""Small objectives the optimizer tests share: sin (1-5-1) and xor (2-2-1) from section 3.9.1,
and an exact quadratic (eq 3.22)."""

from __future__ import annotations

import numpy as np

from poleharness.budget import FlopCounter
from poleharness.nn.network import Network
from poleharness.nn.objective import Objective

SIN_X = np.arange(-3, 3.0001, 0.2)[:, None]
XOR_X = np.array([[0.0, 0.0], [0.0, 1.0], [1.0, 0.0], [1.0, 1.0]])
PROBLEMS = {
    "sin": (Network(1, 5, 1), SIN_X, np.sin(SIN_X)),
    "xor": (Network(2, 2, 1), XOR_X, np.array([[0.1], [0.9], [0.9], [0.1]])),
}


def problem(name: str, budget: float | None = None, seed: int = 0) -> tuple[Objective, np.ndarray]:
    """The named objective under `budget` flops, and initial weights N(0, 0.04) from `seed`."""
    net, x, t = PROBLEMS[name]
    return Objective(net, x, t, "sse", flops=FlopCounter(budget)), net.initial_weights(np.random.default_rng(seed))


class Quadratic:
    """f(w) = c^T w + 1/2 w^T H w (eq 3.22), with the parts of `Objective` the optimizers use (uncharged)."""

    def __init__(self, H: np.ndarray, c: np.ndarray) -> None:
        self.H, self.c, self.flops = H, c, FlopCounter()

    @property
    def n_weights(self) -> int:
        return self.c.size

    def f(self, w):
        return float(self.c @ w + 0.5 * w @ self.H @ w)

    def grad(self, w):
        return self.c + self.H @ w

    def f_and_grad(self, w):
        return self.f(w), self.grad(w)

    def hvp(self, w, v):
        return self.H @ v

    def training_error(self, w):
        return self.f(w)
