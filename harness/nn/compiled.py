"""Compiled one-pattern passes of a small network, giving the floats numpy gives.

For the predictor networks of chapter 6 (one pattern, a few inputs, log-sigmoid hidden nodes, one
linear output, layered), `Network.forward` and `derivatives.input_derivatives` spend almost all
their time in numpy's per-call overhead. The kernels here do the same arithmetic in one compiled
call, in the order numpy and its BLAS do it, so that a learner can swap them in without changing a
single result:

- the hidden activations x @ W1^T (a BLAS dgemv for one pattern: numpy passes W1's rows as the
  columns of a transposed column-major matrix, and OpenBLAS's dgemv_t sums each row in blocks of
  four products, lanes (0 + 2) + (1 + 3), the remaining input fused-multiply-added on), then the
  bias;
- the log-sigmoid 1 / (1 + exp(-a)) (numpy's exp for float64 is the C library's on machines
  without AVX-512, as numba's is);
- the output z . w2 (a BLAS ddot, summed in order for so few terms) plus the bias;
- the input derivatives, numpy's einsum over the hidden nodes: sum_h (w2_h sigma'_h) W1_hi in order.

Whether a machine's numpy and BLAS really do this is not taken on trust: `agrees` compares the
kernels with the numpy passes on random weights and inputs of several scales, and callers use the
kernels only where it holds (`poleharness.plugins.learners.predictor` checks once per process and
architecture). Nothing here charges flops: the caller charges what the numpy passes would (the
arithmetic is the same).
"""

from __future__ import annotations

import numpy as np
from llvmlite import ir
from numba import njit, types
from numba.extending import intrinsic

from poleharness.budget import FlopCounter
from poleharness.nn.derivatives import input_derivatives
from poleharness.nn.network import Network


@intrinsic
def fma(typingctx, a, b, c):
    """a * b + c rounded once (LLVM's llvm.fma, as the FMA instructions of BLAS kernels)."""
    sig = types.float64(types.float64, types.float64, types.float64)

    def codegen(context, builder, signature, args):
        double = ir.DoubleType()
        fn = builder.module.declare_intrinsic("llvm.fma", [double], ir.FunctionType(double, [double] * 3))
        return builder.call(fn, args)
    return sig, codegen


@njit(cache=True)
def gemv_row(w1: np.ndarray, h: int, x: np.ndarray) -> float:
    """sum_i W1[h, i] x_i as OpenBLAS's dgemv_t sums it: four lanes over the inputs in blocks of
    four (lane l takes inputs l, l + 4, ...), added (0 + 2) + (1 + 3); then each input left over
    fused-multiply-added on, in order."""
    n = x.size
    blocks = n - n % 4
    if blocks > 0:
        l0 = w1[h, 0] * x[0]
        l1 = w1[h, 1] * x[1]
        l2 = w1[h, 2] * x[2]
        l3 = w1[h, 3] * x[3]
        for i in range(4, blocks, 4):
            l0 = fma(w1[h, i], x[i], l0)
            l1 = fma(w1[h, i + 1], x[i + 1], l1)
            l2 = fma(w1[h, i + 2], x[i + 2], l2)
            l3 = fma(w1[h, i + 3], x[i + 3], l3)
        s = 0.0 + ((l0 + l2) + (l1 + l3))
    else:
        s = 0.0
    for i in range(blocks, n):
        s = fma(w1[h, i], x[i], s)
    return s


@njit(cache=True)
def forward_one(w1: np.ndarray, w2: np.ndarray, x: np.ndarray, z: np.ndarray) -> float:
    """The forward pass of one pattern x: hidden outputs into z, the output returned. w1 is W1
    (H x (I + 1), the bias last), w2 W2's one row (H + 1, the bias last)."""
    n_in, hidden = x.size, z.size
    for h in range(hidden):
        a = gemv_row(w1, h, x) + w1[h, n_in]
        z[h] = 1.0 / (1.0 + np.exp(-a))
    s = 0.0
    for h in range(hidden):
        s += z[h] * w2[h]
    return s + w2[hidden]


@njit(cache=True)
def input_derivatives_one(w1: np.ndarray, w2: np.ndarray, z: np.ndarray, out: np.ndarray) -> None:
    """d o / d x into out from the hidden outputs z: sum_h (w2_h z_h (1 - z_h)) W1_hi, in order."""
    hidden = z.size
    for i in range(out.size):
        s = 0.0
        for h in range(hidden):
            s += (w2[h] * (z[h] * (1.0 - z[h]))) * w1[h, i]
        out[i] = s


def supported(net: Network) -> bool:
    """Whether the kernels compute this architecture's passes at all (one linear output,
    log-sigmoid hidden nodes, layered)."""
    return net.n_out == 1 and net.activation == "logsig" and net.output == "linear" and not net.full


def agrees(net: Network, rng: np.random.Generator, cases: int = 400) -> bool:
    """Whether the kernels give numpy's floats, bit for bit, for `net` on this machine: random
    weights and inputs of several scales, the output and the input derivatives compared."""
    if not supported(net):
        return False
    h, i = net.n_hidden, net.n_in
    z, dq = np.empty(h), np.empty(i)
    counter = FlopCounter()
    for case in range(cases):
        w = rng.normal(0.0, (0.2, 1.0, 3.0, 10.0)[case % 4], net.n_weights)
        x = rng.normal(0.0, (0.5, 1.0, 3.0, 20.0)[case // 4 % 4], (1, i))
        w1, w2, _ = net.unpack(w)
        q = float(net.forward(w, x).o[0, 0])
        expected = input_derivatives(net, w, x, counter)[0, 0]
        got = forward_one(np.ascontiguousarray(w1), np.ascontiguousarray(w2[0]), x[0], z)
        input_derivatives_one(np.ascontiguousarray(w1), np.ascontiguousarray(w2[0]), z, dq)
        if not (np.array_equal(np.float64(got), np.float64(q), equal_nan=True)
                and np.array_equal(dq, expected, equal_nan=True)):
            return False
        if (np.float64(got).tobytes() != np.float64(q).tobytes()) or dq.tobytes() != expected.tobytes():
            return False
    return True
