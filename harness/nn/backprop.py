"""Back-propagation (eqs 3.11-3.15) and R-backprop (appendix A, eqs A.5-A.9, sigma'' included).

The passes take d f / d a2 (and its R-operator) from the loss (`poleharness.nn.losses`), which
chains through the output function, so they serve every output type; a network without hidden
nodes runs them with empty hidden arrays (its hidden terms cost nothing).

Each pass has a companion `*_flops(net, patterns)` that counts its operations line by line;
`tests/api/test_nn.py` checks those counts against closed forms in the weight and pattern counts.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from poleharness.nn.network import DERIVATIVE_FLOPS, Forward, Network, matmul


@dataclass(frozen=True)
class Backward:
    """Intermediates of the backward pass that R-backprop reuses."""

    delta2: np.ndarray  # d f / d a2, P x O
    dz: np.ndarray  # d f / d z (hidden outputs), P x H
    d1: np.ndarray  # sigma'(a1), P x H


def gradient(net: Network, w: np.ndarray, fwd: Forward, delta2: np.ndarray) -> tuple[np.ndarray, Backward]:
    """d f / d w from d f / d a2 (eqs 3.13-3.15): the flat gradient and the intermediates."""
    _, w2, _ = net.unpack(w)
    g = np.empty(net.n_weights)
    g1, g2, g3 = net.unpack(g)
    g2[:, :-1] = delta2.T @ fwd.z
    g2[:, -1] = delta2.sum(axis=0)
    if g3 is not None:
        g3[:] = delta2.T @ fwd.x
    dz = delta2 @ w2[:, :-1]
    d1 = net.sigma_prime(fwd.z)
    delta1 = dz * d1
    g1[:, :-1] = delta1.T @ fwd.x
    g1[:, -1] = delta1.sum(axis=0)
    return g, Backward(delta2, dz, d1)


def gradient_flops(net: Network, p: int) -> int:
    i, h, o = net.n_in, net.n_hidden, net.n_out
    flops = matmul(o, p, h) + o * (p - 1)  # output weights and biases
    if net.full:
        flops += matmul(o, p, i)  # direct links
    flops += matmul(p, o, h) + p * h * DERIVATIVE_FLOPS + p * h  # dz, sigma', delta1
    return flops + matmul(h, p, i) + h * (p - 1)  # hidden weights and biases


def r_forward(net: Network, w: np.ndarray, v: np.ndarray, fwd: Forward,
              d1: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """R{a1}, R{z}, R{a2} (eqs A.5-A.6; inputs have R{x} = 0)."""
    _, w2, _ = net.unpack(w)
    v1, v2, v3 = net.unpack(v)
    r_a1 = fwd.x @ v1[:, :-1].T + v1[:, -1]
    r_z = d1 * r_a1
    r_a2 = r_z @ w2[:, :-1].T + fwd.z @ v2[:, :-1].T + v2[:, -1]
    if v3 is not None:
        r_a2 = r_a2 + fwd.x @ v3.T
    return r_a1, r_z, r_a2


def r_forward_flops(net: Network, p: int) -> int:
    i, h, o = net.n_in, net.n_hidden, net.n_out
    if h == 0:  # R{a2} = V3 x + the bias row of V2
        return matmul(p, i, o) + p * o
    flops = matmul(p, i, h) + p * h + p * h  # R{a1} with bias, R{z}
    flops += 2 * matmul(p, h, o) + 2 * p * o  # two products, their sum, the bias
    return flops + (matmul(p, i, o) + p * o if net.full else 0)


def r_backward(
    net: Network, w: np.ndarray, v: np.ndarray, fwd: Forward, back: Backward,
    r_a1: np.ndarray, r_z: np.ndarray, r_delta2: np.ndarray,
) -> np.ndarray:
    """R{d f / d w} = H v (eqs A.7-A.9; hidden outputs have d2f/dy2 = 0)."""
    _, w2, _ = net.unpack(w)
    _, v2, _ = net.unpack(v)
    hv = np.empty(net.n_weights)
    h1, h2, h3 = net.unpack(hv)
    h2[:, :-1] = r_delta2.T @ fwd.z + back.delta2.T @ r_z
    h2[:, -1] = r_delta2.sum(axis=0)
    if h3 is not None:
        h3[:] = r_delta2.T @ fwd.x
    r_dz = r_delta2 @ w2[:, :-1] + back.delta2 @ v2[:, :-1]
    second = net.sigma_second(fwd.z, back.d1)
    r_delta1 = back.d1 * r_dz + r_a1 * second * back.dz
    h1[:, :-1] = r_delta1.T @ fwd.x
    h1[:, -1] = r_delta1.sum(axis=0)
    return hv


def r_backward_flops(net: Network, p: int) -> int:
    i, h, o = net.n_in, net.n_hidden, net.n_out
    flops = 2 * matmul(o, p, h) + o * h + o * (p - 1)  # A.7 for output weights, biases
    if net.full:
        flops += matmul(o, p, i)
    second = 2 if net.activation == "tanh" else 3  # sigma'' from z and sigma'
    flops += 2 * matmul(p, o, h) + p * h + p * h * second + 4 * p * h  # A.9, A.8
    return flops + matmul(h, p, i) + h * (p - 1)  # A.7 for hidden weights, biases
