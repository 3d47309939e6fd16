"""Derivatives by finite differences that only the tests compare the exact ones with."""

from __future__ import annotations

import numpy as np

from poleharness.nn.derivatives import FD_STEP
from poleharness.nn.objective import Objective


def hessian_fd(objective: Objective, w: np.ndarray, eps: float = FD_STEP) -> np.ndarray:
    """The Hessian by central differences of the gradient, column by column."""
    n = objective.n_weights
    cols = [(objective.grad(w + eps * e) - objective.grad(w - eps * e)) / (2 * eps) for e in np.eye(n)]
    return np.column_stack(cols)
