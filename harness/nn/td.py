"""TD(lambda) for a network's output: eligibility traces per weight (Sutton 1988; eq 3.64).

For a prediction p(t) = p(x(t); w) the incremental update is

    delta(t) = r(t + 1) + gamma p(t + 1) - p(t)                      (the TD error)
    e(t)     = gamma lambda e(t - 1) + dp/dw |_t                     (the eligibility trace)
    dw(t)    = alpha delta(t) e(t) = alpha delta(t) sum_k (gamma lambda)^(t - k) dp/dw |_k

Eq 3.64 of the thesis is the case r = 0, gamma = 1. At the end of a trial (a collapse) the
prediction of the state after it is taken as 0: delta = r - p(t) (`td_error(..., terminal=True)`),
and the traces start again from zero (`TDLambda.start`).

With lambda = 0 the trace is the current gradient and the update is one step of gradient descent
on 1/2 (r + gamma p(t + 1) - p(t))^2 with the target r + gamma p(t + 1) held fixed (tests/api/test_td.py
shows both identities). `alpha` may be one rate or one per weight (a learner with a rate per
layer, as Anderson's networks have, passes a vector).

The arithmetic is in the @njit functions `accumulate`, `apply` and `td_error`, which the numpy
`TDLambda` (any `Network`, its gradient by back-propagation) and learners' compiled trial kernels
both call, so a kernel and a step-by-step path give the same floats. Flops (the budget's table):
the trace gamma lambda e + g is 2 n (none when gamma lambda = 0: the trace is then the gradient,
copied), the TD error 3 (2 at a terminal step), the update w += (alpha delta) e 3 n.

`finite` is the divergence test a learner's kernel runs on its weights after an update (the
network learners undo such an update and end the trial as a collapse).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from poleharness.budget import FlopCounter
from poleharness.nn import backprop
from poleharness.nn.network import Network

#: Flops of the TD error r + gamma p' - p (a product, a sum, a difference); r - p at a terminal step.
TD_ERROR_FLOPS = 3


@njit(cache=True)
def td_error(r: float, gamma: float, p_next: float, p: float, terminal: bool) -> float:
    """delta = r + gamma p(t + 1) - p(t); r - p(t) at a terminal step (the prediction there is 0)."""
    if terminal:
        return r - p
    return r + gamma * p_next - p


@njit(cache=True)
def accumulate(e: np.ndarray, g: np.ndarray, decay: float) -> None:
    """e <- decay e + g in place (decay = gamma lambda); with decay 0 the trace is g itself."""
    if decay == 0.0:
        for i in range(e.shape[0]):
            e[i] = g[i]
    else:
        for i in range(e.shape[0]):
            e[i] = decay * e[i] + g[i]


@njit(cache=True)
def apply(w: np.ndarray, e: np.ndarray, alpha: np.ndarray, delta: float) -> None:
    """w <- w + (alpha delta) e in place, alpha one rate per weight."""
    for i in range(w.shape[0]):
        w[i] += (alpha[i] * delta) * e[i]


@njit(cache=True)
def finite(w: np.ndarray) -> bool:
    """Whether every weight is finite, by the sum (a NaN or an infinity makes it non-finite; n
    additions and a test: `finite_flops`)."""
    total = 0.0
    for i in range(w.shape[0]):
        total += w[i]
    return math.isfinite(total)


def finite_flops(n: int) -> int:
    return n + 1


def trace_flops(n: int, decay: float) -> int:
    """Flops of `accumulate` over n weights."""
    return 0 if decay == 0.0 else 2 * n


def apply_flops(n: int) -> int:
    """Flops of `apply` over n weights."""
    return 3 * n


def rates(alpha: float | np.ndarray, n: int) -> np.ndarray:
    """A rate per weight from one rate or a vector of n."""
    out = np.broadcast_to(np.asarray(alpha, dtype=np.float64), (n,)).copy()
    return out


class TDLambda:
    """TD(lambda) learning of output `output` of `net`, whose weights `w` it updates in place.

    Per step: `value_and_gradient(w, x)` gives p(x) and dp/dw (one forward and one backward pass,
    charged); `update(w, g, p, r, p_next, terminal)` folds g into the trace and moves w by
    alpha delta e, returning delta. `start()` zeroes the trace (a new trial).
    """

    def __init__(self, net: Network, alpha: float | np.ndarray, gamma: float, lam: float,
                 flops: FlopCounter | None = None, output: int = 0) -> None:
        self.net, self.gamma, self.lam, self.output = net, float(gamma), float(lam), output
        self.alpha = rates(alpha, net.n_weights)
        self.decay = self.gamma * self.lam
        self.flops = flops if flops is not None else FlopCounter()
        self.e = np.zeros(net.n_weights)
        self._unit = np.zeros((1, net.n_out))
        self._unit[0, output] = 1.0

    def start(self) -> None:
        self.e[:] = 0.0

    def gradient_flops(self) -> int:
        return self.net.forward_flops(1) + backprop.gradient_flops(self.net, 1)

    def update_flops(self, terminal: bool = False) -> int:
        n = self.net.n_weights
        return trace_flops(n, self.decay) + (TD_ERROR_FLOPS - 1 if terminal else TD_ERROR_FLOPS) + apply_flops(n)

    def value_and_gradient(self, w: np.ndarray, x: np.ndarray) -> tuple[float, np.ndarray]:
        """p(x) and dp/dw at one input x (back-propagation seeded with a unit delta at the output's
        activation; for a logistic output, o (1 - o) there)."""
        self.flops.charge(self.gradient_flops())
        fwd = self.net.forward(w, np.asarray(x, dtype=np.float64).reshape(1, -1))
        seed = self._unit
        if self.net.output == "logistic":
            o = fwd.o[0, self.output]
            seed = self._unit * (o * (1.0 - o))
        elif self.net.output == "softmax":
            raise ValueError("TD(lambda) needs a linear or logistic output")
        g, _ = backprop.gradient(self.net, w, fwd, seed)
        return float(fwd.o[0, self.output]), g

    def update(self, w: np.ndarray, g: np.ndarray, p: float, r: float, p_next: float, terminal: bool = False) -> float:
        """One TD(lambda) step at the gradient g of p(t): the trace, then w += alpha delta e."""
        self.flops.charge(self.update_flops(terminal))
        accumulate(self.e, g, self.decay)
        delta = td_error(r, self.gamma, p_next, p, terminal)
        apply(w, self.e, self.alpha, delta)
        return delta
