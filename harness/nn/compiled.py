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

Over many patterns (the predictor's training objective) the kernels below call numpy's own BLAS
(the OpenBLAS its wheels bundle) with the arguments numpy's matmul passes, so the products are
numpy's by construction; the rest is elementwise arithmetic and numpy's pairwise summation.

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


# --- passes over many patterns, through numpy's own BLAS ------------------------------------------
#
# Over P >= 2 patterns numpy's matmul calls its BLAS (cblas_dgemm, cblas_dgemv, cblas_ddot); the
# kernels below call the same functions of the same library (the OpenBLAS numpy's wheels bundle)
# with the arguments numpy's matmul passes for these shapes and strides, so each product is
# numpy's to the bit; everything else is elementwise arithmetic in numpy's order, or numpy's
# pairwise summation. Without that library (another numpy build) `BLAS` is None and nothing here
# is used.

ROW_MAJOR, COL_MAJOR, NO_TRANS, TRANS = 101, 102, 111, 112


def _numpy_blas() -> dict[str, int] | None:
    """Addresses of cblas_ddot, cblas_dgemv and cblas_dgemm in the OpenBLAS numpy is linked with."""
    import ctypes
    import glob
    import os
    found = glob.glob(os.path.join(os.path.dirname(np.__file__), os.pardir, "numpy.libs", "libscipy_openblas64_*.so"))
    if len(found) != 1:
        return None
    try:
        lib = ctypes.CDLL(found[0])
        return {name: ctypes.cast(getattr(lib, f"scipy_cblas_{name}64_"), ctypes.c_void_p).value
                for name in ("ddot", "dgemv", "dgemm")}
    except (OSError, AttributeError):
        return None


BLAS = _numpy_blas()
if BLAS is not None:
    from llvmlite import binding as _binding
    for _name, _address in BLAS.items():
        _binding.add_symbol(f"poleharness_cblas_{_name}", _address)
_i32, _i64, _f64, _ptr = types.int32, types.int64, types.float64, types.voidptr
_ddot = types.ExternalFunction("poleharness_cblas_ddot", _f64(_i64, _ptr, _i64, _ptr, _i64))
_dgemv = types.ExternalFunction("poleharness_cblas_dgemv",
                                types.void(_i32, _i32, _i64, _i64, _f64, _ptr, _i64, _ptr, _i64, _f64, _ptr, _i64))
_dgemm = types.ExternalFunction("poleharness_cblas_dgemm", types.void(
    _i32, _i32, _i32, _i64, _i64, _i64, _f64, _ptr, _i64, _ptr, _i64, _f64, _ptr, _i64))


@njit(cache=True)
def ddot(a, b):
    """float(a @ b) for contiguous vectors: numpy's cblas_ddot."""
    return _ddot(a.size, a.ctypes, 1, b.ctypes, 1)


@njit(cache=True)
def matvec(m, v, out):
    """m @ v for a C-ordered square-or-not matrix m and contiguous v, into out (numpy passes a
    C-ordered matrix to cblas_dgemv as column-major, transposed)."""
    rows, cols = m.shape
    _dgemv(COL_MAJOR, TRANS, cols, rows, 1.0, m.ctypes, cols, v.ctypes, 1, 0.0, out.ctypes, 1)


@njit(cache=True)
def pairwise_sum(a, n):
    """numpy's pairwise sum of a[:n] (contiguous, n <= 128: eight accumulators, then the rest)."""
    if n < 8:
        s = 0.0
        for i in range(n):
            s += a[i]
        return s
    r0, r1, r2, r3, r4, r5, r6, r7 = a[0], a[1], a[2], a[3], a[4], a[5], a[6], a[7]
    stop = n - n % 8
    for i in range(8, stop, 8):
        r0 += a[i]
        r1 += a[i + 1]
        r2 += a[i + 2]
        r3 += a[i + 3]
        r4 += a[i + 4]
        r5 += a[i + 5]
        r6 += a[i + 6]
        r7 += a[i + 7]
    s = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    for i in range(stop, n):
        s += a[i]
    return s


@njit(cache=True)
def sse_value(w, x, t, alpha, z, o, e):
    """`Objective.f` for an sse objective with beta 1 (weights w, patterns x, targets t, P >= 2):
    the forward pass into z (P x H) and o (P), the residuals o - t into e; returns f."""
    patterns, n_in = x.shape
    hidden = z.shape[1]
    w1 = w[:hidden * (n_in + 1)].reshape(hidden, n_in + 1)
    w2 = w[hidden * (n_in + 1):]
    _dgemm(ROW_MAJOR, NO_TRANS, TRANS, patterns, hidden, n_in, 1.0, x.ctypes, n_in, w1.ctypes, n_in + 1, 0.0,
           z.ctypes, hidden)  # x @ W1^T
    for r in range(patterns):
        for h in range(hidden):
            z[r, h] = 1.0 / (1.0 + np.exp(-(z[r, h] + w1[h, n_in])))
    _dgemv(COL_MAJOR, TRANS, hidden, patterns, 1.0, z.ctypes, hidden, w2.ctypes, 1, 0.0, o.ctypes, 1)  # z @ w2^T
    for r in range(patterns):
        o[r] = o[r] + w2[hidden]
        e[r] = o[r] - t[r]
    sq = np.empty(patterns)
    for r in range(patterns):
        sq[r] = e[r] * e[r]
    f = 1.0 * (0.5 * pairwise_sum(sq, patterns))
    if alpha != 0.0:
        f += 0.5 * alpha * ddot(w, w)
    return f


@njit(cache=True)
def sse_gradient(w, x, alpha, z, e, g):
    """`Objective.grad` after `sse_value` at w (z and e from it), into g: back-propagation as
    `backprop.gradient` does it, then alpha w."""
    patterns, n_in = x.shape
    hidden = z.shape[1]
    a = hidden * (n_in + 1)
    w2 = w[a:]
    delta2 = np.empty(patterns)
    for r in range(patterns):
        delta2[r] = 1.0 * e[r]
    out = np.empty(hidden)
    _dgemv(ROW_MAJOR, TRANS, patterns, hidden, 1.0, z.ctypes, hidden, delta2.ctypes, 1, 0.0, out.ctypes, 1)
    for h in range(hidden):  # delta2^T z
        g[a + h] = out[h]
    g[a + hidden] = pairwise_sum(delta2, patterns)
    delta1 = np.empty((patterns, hidden))
    for r in range(patterns):
        for h in range(hidden):
            dz = 0.0 + delta2[r] * w2[h]
            delta1[r, h] = dz * (z[r, h] * (1.0 - z[r, h]))
    g1 = np.empty((hidden, n_in))
    _dgemm(ROW_MAJOR, TRANS, NO_TRANS, hidden, n_in, patterns, 1.0, delta1.ctypes, hidden, x.ctypes, n_in, 0.0,
           g1.ctypes, n_in)  # delta1^T x
    for h in range(hidden):
        for i in range(n_in):
            g[h * (n_in + 1) + i] = g1[h, i]
        s = delta1[0, h]
        for r in range(1, patterns):
            s = s + delta1[r, h]
        g[h * (n_in + 1) + n_in] = s
    if alpha != 0.0:
        for k in range(w.size):
            g[k] = g[k] + alpha * w[k]
