"""Derivatives beyond the gradient: full Hessians (from Hv columns and by central differences),
finite-difference checks of gradient and Hv (netlab's gradchek/hesschek), the Jacobian of the
outputs with respect to the weights, the outputs' derivatives with respect to the inputs, and
MacKay's error bars v(x) = g^T H^-1 g (eq 3.2).

The Hessian and error-bar computations charge the objective's flop counter through its
evaluations (n_w Hv products, or 2 n_w gradients); the Jacobians count their own operations.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from poleharness.budget import FlopCounter, dot, matvec
from poleharness.nn.network import DERIVATIVE_FLOPS, Network, matmul
from poleharness.nn.objective import Objective

#: Central-difference step of the finite-difference checks (netlab uses 1e-6 too).
FD_STEP = 1e-6


def hessian(objective: Objective, w: np.ndarray) -> np.ndarray:
    """The exact Hessian from n_w R-backprop products with unit vectors (appendix A)."""
    n = objective.n_weights
    return np.column_stack([objective.hvp(w, e) for e in np.eye(n)])


def gradient_fd(objective: Objective, w: np.ndarray, eps: float = FD_STEP) -> np.ndarray:
    """The gradient by central differences of f."""
    return np.array([(objective.f(w + eps * e) - objective.f(w - eps * e)) / (2 * eps)
                     for e in np.eye(objective.n_weights)])


def relative_error(exact: np.ndarray, approx: np.ndarray) -> float:
    """max |exact - approx| / max(|exact|, |approx|, tiny) elementwise, as gradchek reports."""
    scale = np.maximum(np.maximum(np.abs(exact), np.abs(approx)), 1e-8)
    return float(np.max(np.abs(exact - approx) / scale))


@dataclass(frozen=True)
class DerivativeCheck:
    gradient: float  # largest relative error of backprop's gradient against central differences
    hvp: float  # largest relative error of R-backprop's Hv against central differences of the gradient
    hessian_asymmetry: float  # largest |H - H^T| / max |H| of the Hessian from Hv columns


def check(objective: Objective, w: np.ndarray, v: np.ndarray, eps: float = FD_STEP) -> DerivativeCheck:
    """Backprop and R-backprop against central differences (netlab's gradchek and hesschek)."""
    g = objective.grad(w)
    hv = objective.hvp(w, v)
    hv_fd = (objective.grad(w + eps * v) - objective.grad(w - eps * v)) / (2 * eps)
    h = hessian(objective, w)
    asym = float(np.max(np.abs(h - h.T)) / max(np.max(np.abs(h)), 1e-300))
    return DerivativeCheck(relative_error(g, gradient_fd(objective, w, eps)), relative_error(hv, hv_fd), asym)


def jacobian(net: Network, w: np.ndarray, x: np.ndarray, flops: FlopCounter) -> np.ndarray:
    """d o / d w for every pattern: shape (P, O, n_w). Softmax outputs chain through
    d o_k / d a2_j = o_k (delta_kj - o_j)."""
    p, i, h, o = x.shape[0], net.n_in, net.n_hidden, net.n_out
    flops.charge(net.forward_flops(p) + _jacobian_flops(net, p))
    fwd = net.forward(w, x)
    _, w2, _ = net.unpack(w)
    d1 = net.sigma_prime(fwd.z)
    a, b = h * (i + 1), h * (i + 1) + o * (h + 1)  # where W2's and W3's weights start
    ja = np.zeros((p, o, net.n_weights))
    for k in range(o):
        # d a2_k / d W1 (P x H x (I+1)): (W2 row k times sigma') times the inputs and the bias input 1
        g1 = ja[:, k, :a].reshape(p, h, i + 1)  # a view: written in place
        c = w2[k, :-1] * d1
        g1[:, :, :i] = c[:, :, None] * x[:, None, :]
        g1[:, :, i] = c * 1.0
        row = a + k * (h + 1)  # d a2_k / d W2: only row k, the hidden outputs and the bias input
        ja[:, k, row:row + h] = fwd.z
        ja[:, k, row + h] = 1.0
        if net.full:
            ja[:, k, b + k * i:b + (k + 1) * i] = x  # d a2_k / d W3: only row k
    if net.output == "linear":
        return ja
    if net.output == "logistic":  # d o_k / d a2_k = o_k (1 - o_k)
        return ja * (fwd.o * (1.0 - fwd.o))[:, :, None]
    soft = fwd.o[:, :, None] * (np.eye(o)[None, :, :] - fwd.o[:, None, :])  # P x O x O
    return np.einsum("pkj,pjw->pkw", soft, ja)


def _jacobian_flops(net: Network, p: int) -> int:
    """Per output: W2 row times sigma' (P H), times the augmented inputs (P H (I + 1)); sigma'
    once (P H DERIVATIVE_FLOPS); softmax chaining: an O x O by O x n_w product per pattern;
    logistic chaining: o (1 - o) and a product per output and weight."""
    i, h, o = net.n_in, net.n_hidden, net.n_out
    flops = p * h * DERIVATIVE_FLOPS + o * (p * h + p * h * (i + 1))
    if net.output == "softmax":
        flops += p * (2 * o * o) + p * matmul(o, o, net.n_weights)
    if net.output == "logistic":
        flops += p * o * (2 + net.n_weights)  # o (1 - o), times each weight's derivative
    return flops


def input_derivatives(net: Network, w: np.ndarray, x: np.ndarray, flops: FlopCounter) -> np.ndarray:
    """d o / d x for every pattern: shape (P, O, I) — what Munro's method and the predictor
    network's search back-propagate through (section 3.10)."""
    p, i, h, o = x.shape[0], net.n_in, net.n_hidden, net.n_out
    cost = net.forward_flops(p) + p * h * DERIVATIVE_FLOPS + p * (o * h + matmul(o, h, i))
    if net.full and h:
        cost += p * o * i  # the direct links added in (with no hidden nodes, they are the derivative)
    if net.output == "softmax":
        cost += p * (2 * o * o + matmul(o, o, i))
    if net.output == "logistic":
        cost += p * o * (2 + i)
    flops.charge(cost)
    fwd = net.forward(w, x)
    w1, w2, w3 = net.unpack(w)
    d1 = net.sigma_prime(fwd.z)
    da = np.einsum("kh,ph,hi->pki", w2[:, :-1], d1, w1[:, :-1])
    if w3 is not None:
        da = da + w3[None, :, :]
    if net.output == "linear":
        return da
    if net.output == "logistic":
        return da * (fwd.o * (1.0 - fwd.o))[:, :, None]
    soft = fwd.o[:, :, None] * (np.eye(o)[None, :, :] - fwd.o[:, None, :])
    return np.einsum("pkj,pji->pki", soft, da)


def error_bars(objective: Objective, w: np.ndarray, x: np.ndarray) -> np.ndarray:
    """MacKay's error bars v(x) = g(x)^T H^-1 g(x) (eq 3.2), g = d o / d w at each x, H the
    Hessian of the objective at w (give the objective a weight term alpha > 0 so that H is
    invertible). Shape (P, O): one variance per pattern and output."""
    net, n = objective.net, objective.n_weights
    h = hessian(objective, w)
    objective.flops.charge(n**3 // 3 * 2)  # Cholesky-based solve of H X = G: ~ n^3/3 multiply-adds
    jac = jacobian(net, w, np.asarray(x, dtype=np.float64), objective.flops)  # P x O x n
    p, o = jac.shape[:2]
    g = jac.reshape(p * o, n).T  # n x (P O)
    objective.flops.charge(p * o * (2 * matvec(n, n) + dot(n)))  # two triangular solves and a dot each
    solved = np.linalg.solve(h, g)
    return np.einsum("ij,ij->j", g, solved).reshape(p, o)
