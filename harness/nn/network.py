"""The network of chapter 3: one hidden layer of tanh or log-sigmoid nodes, linear, softmax or
logistic outputs, layered or full connectivity (full adds direct input->output links), biases as
weights.

All weights live in one flat vector, in this order: the hidden weights W1 (H x (I+1), the last
column the bias), the output weights W2 (O x (H+1), the last column the bias), then for full
connectivity the direct links W3 (O x I). Forward pass, eqs 3.11-3.12.

A network may have no hidden nodes (H = 0): it is then linear in its inputs (the linear
controller of Jordan and Jacobs 1990, section 4.1.5), a2 = W3 x + b, its weights W2's bias column
b (O x 1) then the direct links W3. Such a network always has the direct links: asking for
`layered` connectivity with no hidden nodes gives `full`. A `logistic` output is
o = 1 / (1 + exp(-a2)) (eq 3.1 applied at the output, netlab's 'logistic'), a value in (0, 1),
e.g. the forward model's estimate of 1 / (steps to collapse), eq 4.7.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from poleharness.errors import HarnessError

ACTIVATIONS = ("tanh", "logsig")
OUTPUTS = ("linear", "softmax", "logistic")
CONNECTIVITIES = ("layered", "full")

#: Flops of one hidden node's activation: tanh is an elementary function (1); the log-sigmoid
#: 1/(1 + exp(-x)) (eq 3.1) is a negation, an exp, an addition and a division (4).
ACTIVATION_FLOPS = {"tanh": 1, "logsig": 4}
#: Flops of sigma' from the node output z: tanh 1 - z^2 (2); logsig z (1 - z) (2).
DERIVATIVE_FLOPS = 2
#: Flops of a logistic output node: as the log-sigmoid hidden node (4).
LOGISTIC_FLOPS = ACTIVATION_FLOPS["logsig"]


def matmul(p: int, k: int, n: int) -> int:
    """Flops of a (p x k) by (k x n) matrix product: p n dot products of length k (none when
    k = 0: a product with no terms is no work)."""
    return p * n * (2 * k - 1) if k > 0 else 0


@dataclass(frozen=True)
class Network:
    """Architecture: inputs, hidden nodes, outputs and node types."""

    n_in: int
    n_hidden: int
    n_out: int
    activation: str = "tanh"
    output: str = "linear"
    connectivity: str = "layered"

    def __post_init__(self) -> None:
        for name, value in (("inputs", self.n_in), ("hidden nodes", self.n_hidden), ("outputs", self.n_out)):
            if name == "hidden nodes" and isinstance(value, int) and not isinstance(value, bool) and value == 0:
                continue  # a linear network (see the module docstring)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise HarnessError(f"a network needs a positive whole number of {name}, got {value!r}")
        for name, value, allowed in (
            ("activation", self.activation, ACTIVATIONS),
            ("output", self.output, OUTPUTS),
            ("connectivity", self.connectivity, CONNECTIVITIES),
        ):
            if value not in allowed:
                raise HarnessError(f"unknown {name} {value!r}: choose {' or '.join(allowed)}")
        if self.output == "softmax" and self.n_out < 2:
            raise HarnessError("softmax outputs need at least 2 output nodes")
        if self.n_hidden == 0 and self.connectivity == "layered":
            object.__setattr__(self, "connectivity", "full")  # inputs link straight to the outputs

    @property
    def full(self) -> bool:
        return self.connectivity == "full"

    @property
    def n_weights(self) -> int:
        i, h, o = self.n_in, self.n_hidden, self.n_out
        return h * (i + 1) + o * (h + 1) + (o * i if self.full else 0)

    def unpack(self, w: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        """Views (W1, W2, W3 or None) into the flat weight vector."""
        i, h, o = self.n_in, self.n_hidden, self.n_out
        a, b = h * (i + 1), h * (i + 1) + o * (h + 1)
        w3 = w[b:].reshape(o, i) if self.full else None
        return w[:a].reshape(h, i + 1), w[a:b].reshape(o, h + 1), w3

    def initial_weights(self, rng: np.random.Generator, variance: float = 0.04) -> np.ndarray:
        """Weights from N(0, variance); the thesis uses variance 0.04 (section 3.9.2)."""
        return rng.normal(0.0, np.sqrt(variance), self.n_weights)

    def sigma(self, a: np.ndarray) -> np.ndarray:
        if self.activation == "tanh":
            return np.tanh(a)
        with np.errstate(over="ignore"):  # exp(-a) overflows to inf for a << 0, giving 0 as it should
            return 1.0 / (1.0 + np.exp(-a))

    def sigma_prime(self, z: np.ndarray) -> np.ndarray:
        """sigma'(a) from the node output z = sigma(a)."""
        return 1.0 - z * z if self.activation == "tanh" else z * (1.0 - z)

    def sigma_second(self, z: np.ndarray, d1: np.ndarray) -> np.ndarray:
        """sigma''(a) from z and d1 = sigma'(a): tanh -2 z sigma'; logsig sigma' (1 - 2z)."""
        return -2.0 * z * d1 if self.activation == "tanh" else d1 * (1.0 - 2.0 * z)

    def forward(self, w: np.ndarray, x: np.ndarray) -> Forward:
        """The forward pass over patterns `x` (P x I): hidden outputs and output activations.
        (The biases and the log-sigmoid are applied in place: the same operations, fewer arrays.)"""
        w1, w2, w3 = self.unpack(w)
        a1 = x @ w1[:, :-1].T
        if a1.dtype == np.float64 and a1.ndim == 2:
            a1 += w1[:, -1]
            z = self._sigma_in_place(a1)
        else:
            z = self.sigma(a1 + w1[:, -1])
        a2 = z @ w2[:, :-1].T + w2[:, -1]
        if w3 is not None:
            a2 = a2 + x @ w3.T
        return Forward(x, z, a2, self.outputs(a2))

    def _sigma_in_place(self, a: np.ndarray) -> np.ndarray:
        """`sigma(a)`, overwriting a (a float array of its own)."""
        if self.activation == "tanh":
            return np.tanh(a, out=a)
        with np.errstate(over="ignore"):  # as sigma
            np.negative(a, out=a)
            np.exp(a, out=a)
        a += 1.0
        return np.divide(1.0, a, out=a)

    def outputs(self, a2: np.ndarray) -> np.ndarray:
        """Output node values: linear, softmax (eq 3.7, shifted by the row maximum), or logistic
        1 / (1 + exp(-a2))."""
        if self.output == "linear":
            return a2
        if self.output == "logistic":
            with np.errstate(over="ignore"):  # as sigma
                return 1.0 / (1.0 + np.exp(-a2))
        e = np.exp(a2 - a2.max(axis=1, keepdims=True))
        return e / e.sum(axis=1, keepdims=True)

    def forward_flops(self, patterns: int) -> int:
        """Flops of `forward` for `patterns` patterns (counted from its operations, in order; with
        no hidden nodes, a2 = W3 x + b: the direct links and the bias)."""
        p, i, h, o = patterns, self.n_in, self.n_hidden, self.n_out
        flops = matmul(p, i, h) + p * h  # input weights, then the bias
        flops += p * h * ACTIVATION_FLOPS[self.activation]
        flops += matmul(p, h, o) + p * o  # hidden-to-output weights, then the bias
        if self.full:
            flops += matmul(p, i, o) + (p * o if h else 0)  # direct links, added in
        if self.output == "logistic":
            flops += p * o * LOGISTIC_FLOPS
        if self.output == "softmax":
            # row maximum (o - 1 comparisons), shift (o), exp (o), row sum (o - 1), divide (o)
            flops += p * (5 * o - 2)
        return flops


@dataclass(frozen=True)
class Forward:
    """What a forward pass leaves for the backward and R passes."""

    x: np.ndarray
    z: np.ndarray
    a2: np.ndarray
    o: np.ndarray
