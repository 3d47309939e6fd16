"""Objective functions of the network outputs (section 3.4): their value, derivative with
respect to the output activations a2, and that derivative's R-operator (appendix A).

- `sse`: e = 1/2 sum_p sum_i (o_p(i) - t_p(i))^2, eqs 3.3-3.5, on linear outputs.
- `logprob`: e = -sum_p log p(t_p = c_p), eqs 3.7-3.9, on softmax outputs, targets one-hot;
  d e / d a2 = o - t (eq 3.9 negated).
The misfit of eq 3.6 is `sse` scaled by beta plus the weight term alpha, applied by
`poleharness.nn.objective.Objective`.
"""

from __future__ import annotations

import numpy as np

LOSSES = ("sse", "logprob")
#: The output type each loss is defined on.
OUTPUT_OF = {"sse": "linear", "logprob": "softmax"}


def value(loss: str, o: np.ndarray, a2: np.ndarray, t: np.ndarray) -> float:
    """The loss of outputs o (activations a2) against targets t. The log probability is taken
    from a2 as a2_c - max - log sum exp(a2 - max) (eq 3.8), finite even where o_c underflows."""
    if loss == "sse":
        e = o - t
        return 0.5 * float(np.sum(e * e))
    top = a2.max(axis=1, keepdims=True)
    log_norm = top[:, 0] + np.log(np.sum(np.exp(a2 - top), axis=1))
    return -float(np.sum(a2[t > 0.5] - log_norm))


def value_flops(loss: str, p: int, n_out: int) -> int:
    """sse: difference, square, sum, half (3 p o). logprob per pattern: maximum (o - 1), shift
    (o), exp (o), sum (o - 1), log, add back the maximum, subtract from a2_c (4o + 1); then
    the sum over patterns and the negation (p)."""
    return 3 * p * n_out if loss == "sse" else p * (4 * n_out + 1) + p


def delta(loss: str, o: np.ndarray, t: np.ndarray) -> np.ndarray:
    """d e / d a2 for both losses: o - t (linear outputs; softmax with log probability)."""
    return o - t


def delta_flops(loss: str, p: int, n_out: int) -> int:
    return p * n_out


def r_delta(loss: str, o: np.ndarray, r_a2: np.ndarray) -> np.ndarray:
    """R{d e / d a2}: R{a2} for sse; o * R{a2} - o (o . R{a2}) for softmax log probability."""
    if loss == "sse":
        return r_a2
    return o * r_a2 - o * np.sum(o * r_a2, axis=1, keepdims=True)


def r_delta_flops(loss: str, p: int, n_out: int) -> int:
    """sse: none; logprob per pattern: o mults, a length-o sum, o mults, o subtractions."""
    return 0 if loss == "sse" else p * (4 * n_out - 1)
