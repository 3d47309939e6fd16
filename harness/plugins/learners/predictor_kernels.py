"""The compiled kernels of the `predictor` and `predictor-eb` learners, and when they may run.

Each kernel does exactly what the numpy code it replaces does: the same operations in the same
order, the same charges refused at the same point, the network's passes from
`poleharness.nn.compiled`. Each is used only where it gives the numpy code's floats bit for bit on
this machine, checked once per process and architecture (`passes_agree`, `training_agrees`, and
predictor-eb's own check of `error_bar_point`); elsewhere the optimizer objects run on the numpy
objectives, with the same results and only the wall time differing.

- `quickprop_search`: the search, `Quickprop.iterate` driven by `Optimizer.minimize`, one loop
  for both learners' objectives (`regularised_point`: eq 6.5's regularised quality;
  `error_bar_point`: eq 8.1's, with MacKay's error bars).
- `bfgs_train`: the predictor's retraining, `VariableMetric.iterate` (BFGS with lnsrch) on the
  sum-of-squares `Objective`.
- `kernels_ready`: whether they are compiled; a helper process (`warm_up`) compiles them into
  numba's cache meanwhile, so the first trials run the numpy code instead of waiting.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np
from llvmlite import binding
from numba import njit, types
from numba.extending import get_cython_function_address

from poleharness.budget import FlopCounter, dot, matvec
from poleharness.linesearch import cubic_step
from poleharness.nn import compiled
from poleharness.nn.derivatives import input_derivatives
from poleharness.nn.network import Network
from poleharness.nn.objective import Objective
from poleharness.plugins.optimizers.bfgslnsrch import BfgsLnsrch
from poleharness.plugins.optimizers.variable_metric import bfgs_update_flops

#: LAPACK's dtrtrs, the routine `scipy.linalg.lapack.dtrtrs` wraps (scipy's own LAPACK), for the
#: compiled search: bound by name, so that numba can cache the kernels that call it.
binding.add_symbol("poleharness_dtrtrs", get_cython_function_address("scipy.linalg.cython_lapack", "dtrtrs"))
_DTRTRS = types.ExternalFunction("poleharness_dtrtrs", types.void(*([types.voidptr] * 10)))
#: The arguments of dtrtrs that do not change: uplo "U", trans "T", diag "N".
TRTRS_CHARS = np.array([ord("U"), ord("T"), ord("N")], dtype=np.uint8)


@njit(cache=True)
def regularised_point(w1, w2, p, gamma, limit, spent, costs, z, g, best_p, best):
    """One f_and_grad of `RegularisedQuality` at p, as `PredictedQuality._evaluate` does it: the
    charges `costs` (forward pass, input derivatives, penalty, comparison) in order, each refused
    when it would take `spent` past `limit`. Writes the gradient into g and a new best (best[0] its
    value, best[1] 1 once any) into best and best_p; returns (spent, f, completed)."""
    if spent + costs[0] > limit:
        return spent, 0.0, False
    spent += costs[0]
    q = compiled.forward_one(w1, w2, p, z)
    if spent + costs[1] > limit:
        return spent, 0.0, False
    spent += costs[1]
    compiled.forward_one(w1, w2, p, z)  # input_derivatives' own forward pass, as charged
    compiled.input_derivatives_one(w1, w2, z, g)  # dq/dp, turned into the gradient below
    if spent + costs[2] > limit:
        return spent, 0.0, False
    spent += costs[2]
    pp = 0.0
    for i in range(p.size):
        pp += p[i] * p[i]
    f = 0.5 * gamma * pp - q
    for i in range(p.size):
        g[i] = gamma * p[i] - g[i]
    if spent + costs[3] > limit:
        return spent, f, False
    spent += costs[3]
    if np.isfinite(f) and (best[1] == 0.0 or f < best[0]):
        best[0], best[1] = f, 1.0
        best_p[:] = p
    return spent, f, True


@njit(cache=True)
def _hidden_many(w1, x, z):
    """The hidden outputs of the patterns x (P x I) into z, as `Network.forward` computes them:
    x @ W1^T is a BLAS dgemm (OpenBLAS's kernel fuses each product into the sum, inputs in
    order), then the bias and the log-sigmoid."""
    patterns, n_in = x.shape
    for r in range(patterns):
        for h in range(z.shape[1]):
            a = w1[h, 0] * x[r, 0]
            for i in range(1, n_in):
                a = compiled.fma(w1[h, i], x[r, i], a)
            a = a + w1[h, n_in]
            z[r, h] = 1.0 / (1.0 + np.exp(-a))


@njit(cache=True)
def _squared_norms(z, out):
    """sum_i z[r, i]^2 for each row r, as numpy's einsum("ij,ij->j") sums a contiguous column
    (its baseline SIMD loop: two lanes, blocks of four pairs taken last pair first, then the
    remaining pairs, the lanes added)."""
    n = z.shape[1]
    for r in range(z.shape[0]):
        l0 = l1 = 0.0
        i = 0
        while n - i >= 8:
            for u in (6, 4, 2, 0):
                l0 = z[r, i + u] * z[r, i + u] + l0
                l1 = z[r, i + u + 1] * z[r, i + u + 1] + l1
            i += 8
        while i < n:
            l0 = z[r, i] * z[r, i] + l0
            if i + 1 < n:
                l1 = z[r, i + 1] * z[r, i + 1] + l1
            i += 2
        out[r] = 0.0 + (l0 + l1)


@njit(cache=True)
def error_bar_point(w1, w2, factor, p, fd_step, alpha_eb, limit, spent, costs, first, z1, g, x, zx, jac, s2,
                 best_p, best, lapack):
    """One f_and_grad of `ErrorBarQuality` at p, as `PredictedQuality._evaluate` and
    `ErrorBarQuality._penalised` do it, charges (`costs`: forward pass, input derivatives, the
    shifted points, the factor's two charges on the first evaluation, the Jacobian, the solves,
    the discount, the chain rule, the comparison) in order, each refused past `limit`. Returns
    (spent, f, status): status 0 completed, 1 refused, 2 a non-finite Jacobian (scipy's error)."""
    n, hidden, n_w = p.size, z1.size, factor.shape[0]
    if spent + costs[0] > limit:
        return spent, 0.0, 1
    spent += costs[0]
    q = compiled.forward_one(w1, w2, p, z1)
    if spent + costs[1] > limit:
        return spent, 0.0, 1
    spent += costs[1]
    compiled.forward_one(w1, w2, p, z1)  # input_derivatives' own forward pass, as charged
    compiled.input_derivatives_one(w1, w2, z1, g)  # dq/dp
    if spent + costs[2] > limit:
        return spent, 0.0, 1
    spent += costs[2]
    h = fd_step * (1.0 + np.abs(p))
    for r in range(2 * n + 1):  # p, then p + h_i e_i and p - h_i e_i for each i
        x[r, :] = p
    for i in range(n):
        x[1 + i, i] = p[i] + h[i]
        x[n + 1 + i, i] = p[i] - h[i]
    if first:  # the factor, formed (by the caller) at the first evaluation
        for c in (3, 4):
            if spent + costs[c] > limit:
                return spent, 0.0, 1
            spent += costs[c]
    if spent + costs[5] > limit:  # the Jacobian at the 2n + 1 points
        return spent, 0.0, 1
    spent += costs[5]
    _hidden_many(w1, x, zx)
    finite = True
    base = hidden * (n + 1)
    for r in range(2 * n + 1):
        a2 = 0.0  # the forward pass's output (charged with it; the Jacobian of a linear output needs only z)
        for k in range(hidden):
            a2 += zx[r, k] * w2[k]
        s2[r] = a2 + w2[hidden]
        for k in range(hidden):
            c = w2[k] * (zx[r, k] * (1.0 - zx[r, k]))
            for i in range(n):
                jac[r, k * (n + 1) + i] = c * x[r, i]
            jac[r, k * (n + 1) + n] = c * 1.0
            jac[r, base + k] = zx[r, k]
        jac[r, base + hidden] = 1.0
        for k in range(n_w):
            if not np.isfinite(jac[r, k]):
                finite = False
    if spent + costs[6] > limit:
        return spent, 0.0, 1
    spent += costs[6]
    if not finite:
        return spent, 0.0, 2
    chars, ints = lapack
    ints[0], ints[1], ints[2], ints[3] = n_w, 2 * n + 1, n_w, n_w
    _DTRTRS(chars[0:].ctypes, chars[1:].ctypes, chars[2:].ctypes, ints[0:].ctypes, ints[1:].ctypes,
            factor.ctypes, ints[2:].ctypes, jac.ctypes, ints[3:].ctypes, ints[4:].ctypes)
    _squared_norms(jac, s2)
    if spent + costs[7] > limit:
        return spent, 0.0, 1
    spent += costs[7]
    scale = np.exp(-0.5 * alpha_eb * s2[0])
    f = -q * scale
    if spent + costs[8] > limit:
        return spent, f, 1
    spent += costs[8]
    for i in range(n):
        ds2 = (s2[1 + i] - s2[n + 1 + i]) / (2.0 * h[i])
        g[i] = scale * (0.5 * alpha_eb * q * ds2 - g[i])
    if spent + costs[9] > limit:
        return spent, f, 1
    spent += costs[9]
    if np.isfinite(f) and (best[1] == 0.0 or f < best[0]):
        best[0], best[1] = f, 1.0
        best_p[:] = p
    return spent, f, 0


@njit(cache=True)
def quickprop_step(g, g_prev, dw, mu):
    """qp's `quickprop_step` (eq 3.61, Fahlman's growth bound mu) weight by weight, as the numpy
    expression computes it: np.maximum(step, -bound), then np.minimum(., bound), NaN propagating."""
    n = g.shape[0]
    out = np.empty(n)
    for i in range(n):
        den = g_prev[i] - g[i]
        step_i = (g[i] / den if den != 0 else 0.0) * dw[i]
        growth = mu * dw[i]
        bound = abs(growth)
        if den * dw[i] > 0:
            step_i = growth
        low = -bound
        step_i = step_i if (step_i >= low or step_i != step_i) else low
        step_i = step_i if (step_i <= bound or step_i != step_i) else bound
        out[i] = step_i
    return out


@njit(cache=True)
def quickprop_search(w1, w2, start, gamma, error_bars, mu, eta_factor, fahlman, spent, limit, costs, step_flops,
                     qp_flops, term_flops):
    """The search of `Predictor.propose` (or, given `error_bars`, `PredictorEb.propose`) with the
    optimizer `qp` in one compiled call: exactly `Quickprop.iterate` (eqs 3.60-3.61 as
    harness/plugins/optimizers/qp.py mends them) on the search objective, driven as
    `Optimizer.minimize` drives it on a counter of budget `limit` (a refused charge ends the
    search; so does a non-finite value), `spent` flops already spent. The objective is
    `RegularisedQuality` (`regularised_point`) when `error_bars` is None, else `ErrorBarQuality`
    (`error_bar_point`; `error_bars` holds its factor, fd_step, alpha_eb, buffers and LAPACK
    arguments); numba compiles each case apart, the other's branch pruned. Returns the flops
    spent then, the best value and point evaluated, whether there was one, and the status of the
    last evaluation: 0 completed, 1 a charge refused, 2 a non-finite Jacobian."""
    n = start.size
    z, g = np.empty(w2.size - 1), np.empty(n)
    best_p, best = start.copy(), np.zeros(2)
    w = start.copy()
    # The objective's branch stands at both evaluations, not in a helper: a compiled call between
    # the loop and the objective (numba counting each array passed) slowed the whole search.
    if error_bars is None:
        spent, f, completed = regularised_point(w1, w2, w, gamma, limit, spent, costs, z, g, best_p, best)
        status = 0 if completed else 1
    else:
        factor, fd_step, alpha_eb, x, zx, jac, s2, chars, ints = error_bars
        spent, f, status = error_bar_point(w1, w2, factor, w, fd_step, alpha_eb, limit, spent, costs, True, z, g, x,
                                           zx, jac, s2, best_p, best, (chars, ints))
    if status != 0:
        return spent, best[0], best_p, best[1] == 1.0, status
    if spent + step_flops > limit:  # eq 3.17's default step from |g|
        return spent, best[0], best_p, best[1] == 1.0, 1
    spent += step_flops
    gg = 0.0
    for i in range(n):
        gg += g[i] * g[i]
    norm = np.sqrt(gg)
    step = 0.01 / norm if norm > 0 else 0.01
    if spent + 1 > limit:
        return spent, best[0], best_p, best[1] == 1.0, 1
    spent += 1
    eta = eta_factor * step
    g_prev, dw = np.zeros(n), np.zeros(n)
    while np.isfinite(f):
        if spent + qp_flops > limit:
            break
        spent += qp_flops
        dw_qp = quickprop_step(g, g_prev, dw, mu)
        if spent + term_flops > limit:
            break
        spent += term_flops
        for i in range(n):  # the gradient term of update
            other = dw[i] if fahlman else g_prev[i]
            if g[i] * other < 0 or dw[i] == 0:
                dw_qp[i] = dw_qp[i] - eta * g[i]
        dw = dw_qp
        if spent + n > limit:
            break
        spent += n
        w = w + dw
        g_prev = g.copy()
        if error_bars is None:
            spent, f, completed = regularised_point(w1, w2, w, gamma, limit, spent, costs, z, g, best_p, best)
            status = 0 if completed else 1
        else:
            factor, fd_step, alpha_eb, x, zx, jac, s2, chars, ints = error_bars
            spent, f, status = error_bar_point(w1, w2, factor, w, fd_step, alpha_eb, limit, spent, costs, False, z, g,
                                               x, zx, jac, s2, best_p, best, (chars, ints))
        if status != 0:
            break
    return spent, best[0], best_p, best[1] == 1.0, status


#: lnsrch's cubic backtrack (`poleharness.linesearch.cubic_step`), the one definition compiled.
_cubic = njit(cache=True)(cubic_step)


@njit(cache=True)
def _sse_point(w, need_grad, x, t, alpha, limit, spent, costs, last_w, last, last_g, z, o, e):
    """`Objective._point` for the sse objective: reuse the last evaluation when w is the same,
    charge (costs: f, grad) what is computed anew in one charge, refused past limit. last holds
    (valid, f, has gradient). Returns (spent, completed)."""
    fresh = last[0] == 0.0
    if not fresh:
        for k in range(w.size):
            if not last_w[k] == w[k]:
                fresh = True
                break
    cost = (costs[0] if fresh else 0) + (costs[1] if need_grad and (fresh or last[2] == 0.0) else 0)
    if spent + cost > limit:
        return spent, False
    spent += cost
    if fresh:
        last_w[:] = w
        last[1] = compiled.sse_value(last_w, x, t, alpha, z, o, e)
        last[0], last[2] = 1.0, 0.0
    if need_grad and last[2] == 0.0:
        compiled.sse_gradient(last_w, x, alpha, z, e, last_g)
        last[2] = 1.0
    return spent, True


@njit(cache=True)
def bfgs_train(w0, x, t, alpha, spent, limit, costs, stpmx, alf, tolx, eps, lnsrch_costs, vm_costs):
    """The retraining of `Predictor.tell` with `bfgslnsrch` in one compiled call: exactly
    `VariableMetric.iterate` (BFGS, lnsrch, first_step newton; harness/plugins/optimizers/variable_metric.py)
    with `poleharness.linesearch.lnsrch` on the sum-of-squares `Objective`, driven as
    `Optimizer.minimize` drives it (a refused charge or a non-finite value ends it), the network's
    passes through numpy's own BLAS (`poleharness.nn.compiled`). Returns (spent, the weights
    `minimize` returns: the last point it recorded)."""
    n = w0.size
    patterns, hidden = x.shape[0], (n - 1) // (x.shape[1] + 2)
    last_w, last, last_g = np.empty(n), np.zeros(3), np.empty(n)
    z, o, e = np.empty((patterns, hidden)), np.empty(patterns), np.empty(patterns)
    recorded = w0.copy()
    w = w0.copy()
    spent, ok = _sse_point(w, True, x, t, alpha, limit, spent, costs, last_w, last, last_g, z, o, e)
    if not ok:
        return spent, recorded
    f, g = last[1], last_g.copy()
    if not np.isfinite(f):
        return spent, recorded
    recorded = w.copy()
    if spent + vm_costs[0] > limit:  # lnsrch's stpmax from w0
        return spent, recorded
    spent += vm_costs[0]
    root = np.sqrt(compiled.ddot(w0, w0))
    stpmax = stpmx * (float(n) if float(n) > root else root)  # Python's max(root, n)
    B = np.eye(n)
    identity = True
    p = np.empty(n)
    while True:
        if spent + vm_costs[1] > limit:  # p = -B g
            return spent, recorded
        spent += vm_costs[1]
        compiled.matvec(B, g, p)
        p = -p
        # --- lnsrch(objective, w, f, g, p, stpmax, alf, tolx) ---
        w_new, f_new, g_new = w, f, g
        if spent + lnsrch_costs[0] > limit:
            return spent, recorded
        spent += lnsrch_costs[0]
        length = np.sqrt(compiled.ddot(p, p))
        if length > stpmax:
            if spent + n + 1 > limit:
                return spent, recorded
            spent += n + 1
            p = p * (stpmax / length)
        if spent + lnsrch_costs[1] > limit:
            return spent, recorded
        spent += lnsrch_costs[1]
        slope = compiled.ddot(g, p)
        if slope < 0.0:
            if spent + 5 * n > limit:
                return spent, recorded
            spent += 5 * n
            top = np.max(np.abs(p) / np.maximum(np.abs(w), 1.0))
            lam_min = tolx / top
            lam, has_previous, lam2, f2 = 1.0, False, 0.0, 0.0
            while True:
                if spent + 6 > limit:
                    return spent, recorded
                spent += 6
                if lam < lam_min:
                    break
                if spent + 2 * n > limit:
                    return spent, recorded
                spent += 2 * n
                trial = w + lam * p
                spent, ok = _sse_point(trial, False, x, t, alpha, limit, spent, costs, last_w, last, last_g, z, o, e)
                if not ok:
                    return spent, recorded
                f_trial = last[1]
                if not np.isfinite(f_trial):
                    f_trial = np.inf
                elif f_trial <= f + alf * lam * slope:
                    spent, ok = _sse_point(trial, True, x, t, alpha, limit, spent, costs, last_w, last, last_g, z, o,
                                           e)
                    if not ok:
                        return spent, recorded
                    w_new, f_new, g_new = trial, f_trial, last_g.copy()
                    break
                if f_trial == np.inf:
                    next_lam = 0.1 * lam
                elif not has_previous:
                    if spent + 8 > limit:
                        return spent, recorded
                    spent += 8
                    next_lam = -slope * lam * lam / (2.0 * (f_trial - f - slope * lam))
                else:
                    if spent + 28 > limit:
                        return spent, recorded
                    spent += 28
                    next_lam = _cubic(f, slope, lam, f_trial, lam2, f2)
                if spent + 4 > limit:
                    return spent, recorded
                spent += 4
                if f_trial == np.inf:
                    has_previous = False
                else:
                    has_previous, lam2, f2 = True, lam, f_trial
                capped = 0.5 * lam if 0.5 * lam < next_lam else next_lam  # Python's min(next_lam, 0.5 lam)
                lam = 0.1 * lam if 0.1 * lam > capped else capped  # and max(., 0.1 lam)
        # --- back in VariableMetric.iterate ---
        if not f_new < f:
            if identity:
                return spent, recorded  # converged
            B[:] = np.eye(n)
            identity = True
        else:
            if spent + 2 * n > limit:
                return spent, recorded
            spent += 2 * n
            s, d = w_new - w, g_new - g
            if spent + vm_costs[2] > limit:  # _update: B d, four dots, the test
                return spent, recorded
            spent += vm_costs[2]
            Bd = np.empty(n)
            compiled.matvec(B, d, Bd)
            sd, dBd, ss, dd = compiled.ddot(s, d), compiled.ddot(d, Bd), compiled.ddot(s, s), compiled.ddot(d, d)
            if sd > np.sqrt(eps * ss * dd):
                if spent + vm_costs[3] > limit:
                    return spent, recorded
                spent += vm_costs[3]
                u = s / sd
                c = sd + dBd
                a = c * u - Bd
                for i in range(n):
                    for j in range(n):
                        B[i, j] += a[i] * u[j] - u[i] * Bd[j]
                identity = False
            w, f, g = w_new, f_new, g_new
        if not np.isfinite(f):
            return spent, recorded
        recorded = w.copy()


def limit_of(counter: FlopCounter) -> float:
    """The counter's limit as the compiled kernels compare with it (none: infinite)."""
    return math.inf if counter.limit is None else float(counter.limit)


def input_derivative_flops(net: Network) -> int:
    """What `input_derivatives` charges for one pattern (its forward pass included)."""
    counter = FlopCounter()
    input_derivatives(net, np.zeros(net.n_weights), np.zeros((1, net.n_in)), counter)
    return counter.spent


def compiled_training(objective: Objective, weights: np.ndarray, bfgs: Mapping[str, Any],
                      counter: FlopCounter) -> np.ndarray:
    """`bfgslnsrch` (parameters `bfgs`, Newton's first step) minimising the sum-of-squares
    `objective` from `weights` in one compiled call (`bfgs_train`), its flops charged to `counter`."""
    n = objective.net.n_weights
    spent, w = bfgs_train(
        np.array(weights, dtype=np.float64), np.ascontiguousarray(objective.x), np.ascontiguousarray(objective.t[:, 0]),
        objective.alpha, counter.spent, limit_of(counter),
        np.array([objective.f_flops(), objective.grad_flops()], dtype=np.int64), float(bfgs["stpmx"]),
        float(bfgs["alf"]), float(bfgs["tolx"]), float(bfgs["eps"]), np.array([dot(n) + 2, dot(n) + 1], dtype=np.int64),
        np.array([dot(n) + 3, matvec(n, n) + n, matvec(n, n) + 4 * dot(n) + 4, bfgs_update_flops(n)], dtype=np.int64))
    counter.charge(int(spent) - counter.spent)
    return w


#: Architectures (inputs, hidden nodes) for which `poleharness.nn.compiled` was checked against numpy.
_AGREES: dict[tuple[int, int], bool] = {}


def passes_agree(net: Network) -> bool:
    """Whether the compiled passes give numpy's floats for `net` here (`compiled.agrees`, once per
    process and architecture, on its own generator)."""
    key = (net.n_in, net.n_hidden)
    if key not in _AGREES:
        try:
            _AGREES[key] = compiled.agrees(net, np.random.default_rng(20261218))
        except Exception:  # a platform where the kernels do not compile: the numpy search
            _AGREES[key] = False
    return _AGREES[key]


#: Architectures for which `compiled_training` was checked against `bfgslnsrch` on an `Objective`.
_TRAINING_AGREES: dict[tuple[int, int], bool] = {}


def training_agrees(net: Network, cases: int = 24) -> bool:
    """Whether `compiled_training` gives `bfgslnsrch`'s weights and flops bit for bit for `net`
    here: random histories (2 to 36 policies), weights, weight decays and budgets."""
    key = (net.n_in, net.n_hidden)
    if key in _TRAINING_AGREES:
        return _TRAINING_AGREES[key]
    agree = compiled.BLAS is not None and compiled.supported(net)
    rng = np.random.default_rng(20261220)
    optimizer = BfgsLnsrch()
    try:
        for case in range(cases if agree else 0):
            patterns = int(rng.integers(2, net.n_weights + 1))
            policies = rng.normal(0.0, 1.0, (patterns, net.n_in))
            log_durations = rng.uniform(0.0, 11.0, patterns)
            weight_decay = (0.0, 1e-2, 1e-4)[case % 3]
            weights = rng.normal(0.0, (0.2, 1.0, 3.0)[case // 3 % 3], net.n_weights)
            budget = (2e5, 2e4, float(rng.integers(100, 60000)))[case % 3]
            results = []
            for use in (True, False):
                counter = FlopCounter(budget)
                objective = Objective(net, policies, log_durations[:, None], "sse", alpha=weight_decay, flops=counter)
                w = (compiled_training(objective, weights, optimizer.params, counter) if use
                     else optimizer.minimize(objective, weights).w)
                results.append((w.tobytes(), counter.spent))
            if results[0] != results[1]:
                agree = False
                break
    except Exception:  # a platform where the kernels do not compile or link: the numpy training
        agree = False
    _TRAINING_AGREES[key] = agree
    return agree


#: The process compiling the kernels into numba's cache (see `kernels_ready`), once started.
_WARMING: dict[tuple[int, int], Any] = {}


def kernels_ready(net: Network) -> bool:
    """Whether the compiled kernels for the predictor `net`'s architecture can run now without
    compiling: compiling them takes seconds, so on first use a helper process (`warm_up`) compiles
    them into numba's cache while this process runs the numpy code (the same results); once the
    helper has finished, the kernels load from the cache in a moment (a helper outliving its
    process finishes filling the cache for the next). In a process that has checked them already
    (`passes_agree`, `training_agrees`), they are ready at once."""
    key = (net.n_in, net.n_hidden)
    if key in _AGREES and key in _TRAINING_AGREES:
        return True
    state = _WARMING.get(key)
    if state is None:
        import subprocess
        import sys
        code = f"from {__name__} import warm_up; warm_up({net.n_in}, {net.n_hidden})"
        try:
            state = subprocess.Popen([sys.executable, "-c", code], stdin=subprocess.DEVNULL,
                                     stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        except OSError:
            state = "failed"
        _WARMING[key] = state  # left to finish if this process ends first: the next one finds the cache warm
    if isinstance(state, str):
        return state == "ready"
    code = state.poll()
    if code is None:
        return False
    _WARMING[key] = "ready" if code == 0 else "failed"
    return code == 0


def warm_up(n_in: int, hidden: int) -> None:
    """Compile (into numba's cache) every kernel of this module for an architecture, with the
    argument types the learners call them with: what the helper process of `kernels_ready` runs."""
    net = Network(n_in, hidden, 1, "logsig")
    passes_agree(net) and training_agrees(net)  # the passes and `bfgs_train`
    n, n_w, points = n_in, net.n_weights, 2 * n_in + 1
    start, w1, w2 = np.zeros(n), np.zeros((hidden, n + 1)), np.zeros(hidden + 1)
    ints = np.zeros(5, dtype=np.int32)
    buffers = (np.empty((points, n)), np.empty((points, hidden)), np.empty((points, n_w)), np.empty(points))
    quickprop_search(w1, w2, start, 0.0, None, 1.75, 1.0, True, 0, 0.0, np.ones(4, dtype=np.int64), 1, 1, 1)
    quickprop_search(w1, w2, start, 0.0, (np.eye(n_w), 1e-5, 0.0, *buffers, TRTRS_CHARS, ints), 1.75, 1.0, True, 0,
                     0.0, np.ones(10, dtype=np.int64), 1, 1, 1)
    error_bar_point(w1, w2, np.eye(n_w), start, 1e-5, 0.0, np.inf, 0, np.zeros(10, dtype=np.int64), True,
                    np.empty(hidden), np.empty(n), *buffers, np.empty(n), np.zeros(2), (TRTRS_CHARS, ints))
