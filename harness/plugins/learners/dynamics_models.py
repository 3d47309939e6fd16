"""The dynamics models of the `model-based` learner: fitted to transitions
(x_t, u_t, x_{t+1}), they predict the next state and give a linearisation about the upright
equilibrium (x = 0, u = 0) for LQR.

- `linear`: the affine least-squares model x' = A x + B u + c on the features phi = (x, u, 1)
  (numpy's `lstsq`, SVD), every finite transition; the linearisation is (A, B).
- `gp`: a Gaussian process (Rasmussen and Williams 2006, ch. 2 and 5; as PILCO, Deisenroth and
  Rasmussen 2011, one independent GP per state variable) whose prior mean is the affine model
  above (fitted first, to every transition), so the GP models what the affine model misses and
  falls back to it where the data say nothing (a choice: with the tens of transitions of a first
  trial a zero-mean GP could not regulate). Kernel: squared exponential with automatic relevance
  determination, k(z, z') = sf^2 exp(-1/2 sum_j ((z_j - z'_j)/l_j)^2), plus Gaussian noise sn^2,
  on z = (x, u) standardised by the training points' mean and sd; the residuals are standardised
  too. Hyperparameters (log l_1..l_d, log sf, log sn) per output maximise the log marginal
  likelihood (eq 5.8 of Rasmussen and Williams, its gradient eq 5.9) by scipy's L-BFGS-B from
  l = 1, sf = 1, sn = 0.1, at most `iterations` iterations, within bounds l in [0.05, 100],
  sf in [1e-3, 10], sn in [1e-4, 1] (standardised units, keeping K well conditioned). For speed
  the GP uses at most `points` transitions, evenly spaced over all of them (the newest always
  included): a subset-of-data approximation (Rasmussen and Williams section 8.3.2). Residuals
  whose sd is below 1e-12 of the targets' scale (an exactly affine plant) leave the GP part zero.
  The linearisation adds the GP mean's exact gradient at (0, 0) to (A, B).
- `network`: a poleharness.nn network (one tanh hidden layer of `hidden` nodes, linear outputs,
  full connectivity: the direct input-output links are its linear part) from standardised
  z = (x, u) to the standardised change of state x' - x, trained on at most `points` transitions
  (evenly spaced as above) by the registered optimizer `optimizer` for at most `iterations`
  iterations on the sum-of-squares error with weight decay `alpha` (poleharness.nn.objective),
  starting from the previous fit's weights (N(0, 0.04) the first time, section 3.9.2). The
  linearisation is its input derivatives at (0, 0) (`poleharness.nn.derivatives`).

Every fit charges the run's flop counter: the least-squares fit `lstsq_flops`; the GP, per
likelihood evaluation `gp_evaluation_flops` (a Cholesky factorisation M^3/3, the inverse M^3,
kernel and gradient terms) times the evaluations scipy makes (scipy is not instrumented); the
network, what its optimizer's objective charges. Predictions charge `step_flops` per step. Each
model's `predict` is a compiled step (`linear_step`, `gp_step`, `network_step`; `kernel` gives it
with its packed parameters), which rollouts call in a compiled loop.
A fit that cannot be made raises `NoModel` with a one-line reason.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np
import scipy.linalg
import scipy.optimize
from numba import njit

from poleharness.budget import FlopCounter
from poleharness.nn.derivatives import input_derivatives
from poleharness.nn.network import Network
from poleharness.nn.objective import Objective
from poleharness.optimizer import Optimizer

MODELS = ("linear", "gp", "network")
#: L-BFGS-B's bounds on the GP's log hyperparameters (module docstring), standardised units.
GP_BOUNDS = ((math.log(0.05), math.log(100.0)), (math.log(1e-3), math.log(10.0)), (math.log(1e-4), math.log(1.0)))
GP_START = (0.0, 0.0, math.log(0.1))
#: Added to the GP's kernel diagonal (relative to sf^2) so that Cholesky never fails on rounding.
JITTER = 1e-10


class NoModel(Exception):
    """No model can be fitted; the message is the reason, one line."""


class DynamicsModel(Protocol):
    """What every model here offers."""

    @property
    def n(self) -> int: ...

    @property
    def step_flops(self) -> int: ...

    @property
    def kernel(self) -> tuple: ...

    def predict(self, x: np.ndarray, u: float) -> np.ndarray: ...

    def linearisation(self) -> tuple[np.ndarray, np.ndarray]: ...


@njit(cache=True)
def linear_step(x: np.ndarray, u: float, p: tuple) -> np.ndarray:
    """x' = A x + b u + c, p = (A, b, c)."""
    A, b, c = p
    out = np.empty(len(x))
    for i in range(len(x)):
        v = c[i] + b[i] * u
        for j in range(len(x)):
            v += A[i, j] * x[j]
        out[i] = v
    return out


@njit(cache=True)
def gp_step(x: np.ndarray, u: float, p: tuple) -> np.ndarray:
    """The affine mean plus each GP's posterior mean, p = (A, b, c, z_mean, z_sd, points,
    1 / ell^2 (n x d), sf^2, weights)."""
    A, b, c, z_mean, z_sd, points, inv_ell2, sf2, weights = p
    n, d = len(x), len(z_mean)
    out = linear_step(x, u, (A, b, c))
    z = np.empty(d)
    for j in range(d):
        z[j] = ((x[j] if j < n else u) - z_mean[j]) / z_sd[j]
    for m in range(points.shape[0]):
        for i in range(n):
            q = 0.0
            for j in range(d):
                e = z[j] - points[m, j]
                q += e * e * inv_ell2[i, j]
            out[i] += sf2[i] * np.exp(-0.5 * q) * weights[i, m]
    return out


@njit(cache=True)
def network_step(x: np.ndarray, u: float, p: tuple) -> np.ndarray:
    """x' = x + t_mean + t_sd * net(z), z = ((x, u) - z_mean) / z_sd, the network's tanh hidden
    layer (W1, its bias), linear outputs (W2, its bias) and direct links W3:
    p = (W1, b1, W2, b2, W3, z_mean, z_sd, t_mean, t_sd)."""
    w1, b1, w2, b2, w3, z_mean, z_sd, t_mean, t_sd = p
    n, d = len(x), len(z_mean)
    z = np.empty(d)
    for j in range(d):
        z[j] = ((x[j] if j < n else u) - z_mean[j]) / z_sd[j]
    h = np.empty(w1.shape[0])
    for k in range(w1.shape[0]):
        v = b1[k]
        for j in range(d):
            v += w1[k, j] * z[j]
        h[k] = np.tanh(v)
    out = np.empty(n)
    for i in range(n):
        v = b2[i]
        for k in range(len(h)):
            v += w2[i, k] * h[k]
        for j in range(d):
            v += w3[i, j] * z[j]
        out[i] = x[i] + t_mean[i] + t_sd[i] * v
    return out


def lstsq_flops(rows: int, n: int) -> int:
    """A Householder QR and SVD of the rows x (n + 2) design (2 N k^2 + 11 k^3) and the targets'
    products (2 N n k)."""
    k = n + 2
    return 2 * rows * k * k + 11 * k**3 + 2 * rows * n * k


def subset(rows: int, points: int) -> np.ndarray:
    """At most `points` indices evenly spaced over `rows`, the last row always among them."""
    if rows <= points:
        return np.arange(rows)
    return np.unique(np.round(np.linspace(rows - 1, 0, points)).astype(int))


@dataclass
class LinearModel:
    """x' = A x + B u + c."""

    A: np.ndarray
    B: np.ndarray  # n x 1
    c: np.ndarray

    @property
    def n(self) -> int:
        return self.A.shape[0]

    @property
    def step_flops(self) -> int:
        return 2 * self.n * (self.n + 2)

    @property
    def kernel(self) -> tuple:
        """(the compiled step, its packed parameters): step(x, u, p) = `predict`."""
        return linear_step, (np.ascontiguousarray(self.A), np.ascontiguousarray(self.B[:, 0]),
                             np.ascontiguousarray(self.c))

    def predict(self, x: np.ndarray, u: float) -> np.ndarray:
        step, p = self.kernel
        return step(np.asarray(x, dtype=np.float64), float(u), p)

    def linearisation(self) -> tuple[np.ndarray, np.ndarray]:
        return self.A, self.B


def fit_linear(x: np.ndarray, u: np.ndarray, nxt: np.ndarray, max_condition: float, flops: FlopCounter) -> LinearModel:
    """The affine least-squares model of the (finite) transitions; `NoModel` when the design's
    condition number exceeds `max_condition` or the fit is not finite."""
    n = x.shape[1]
    design = np.column_stack([x, u, np.ones(len(u))])
    flops.charge(lstsq_flops(len(design), n))
    singular = np.linalg.svd(design, compute_uv=False)
    condition = singular[0] / singular[-1] if singular[-1] > 0 else math.inf
    if not condition <= max_condition:
        raise NoModel(f"ill-conditioned fit: condition number {condition:.3g} > max_condition")
    theta = np.linalg.lstsq(design, nxt, rcond=None)[0]  # (n + 2) x n
    if not np.all(np.isfinite(theta)):
        raise NoModel("the fit is not finite")
    return LinearModel(theta[:n].T.copy(), theta[n:n + 1].T.copy(), theta[n + 1].copy())


def _standardise(z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Mean and sd of each column (an sd of 0 taken as 1)."""
    sd = z.std(axis=0)
    return z.mean(axis=0), np.where(sd > 0, sd, 1.0)


def gp_evaluation_flops(m: int, d: int) -> int:
    """One evaluation of the negative log marginal likelihood and its gradient on m points of d
    inputs: squared distances (3 d m^2), the kernel (2 m^2 + m^2 exp), Cholesky (m^3 / 3) and
    solves (2 m^2), the inverse (m^3), the gradient's d + 2 traces (2 m^2 each) and their
    kernel products (d m^2)."""
    return 3 * d * m * m + 3 * m * m + m**3 // 3 + 2 * m * m + m**3 + (d + 2) * 2 * m * m + d * m * m


def gp_nll(logp: np.ndarray, sq: np.ndarray, y: np.ndarray) -> tuple[float, np.ndarray]:
    """The negative log marginal likelihood of standardised targets y under the SE-ARD kernel
    with noise (Rasmussen and Williams eq 5.8) and its gradient in the log hyperparameters
    (eq 5.9); `sq[j]` holds the squared differences of input j between the points."""
    d, m = sq.shape[0], len(y)
    ell2 = np.exp(2.0 * logp[:d])
    sf2, sn2 = math.exp(2.0 * logp[d]), math.exp(2.0 * logp[d + 1])
    flat = sq.reshape(d, -1)
    k0 = sf2 * np.exp(-0.5 * (1.0 / ell2 @ flat)).reshape(m, m)
    K = k0 + (sn2 + JITTER * sf2) * np.eye(m)
    try:
        chol = scipy.linalg.cho_factor(K, lower=True)
    except np.linalg.LinAlgError:
        return math.inf, np.zeros_like(logp)
    alpha = scipy.linalg.cho_solve(chol, y)
    nll = 0.5 * y @ alpha + np.log(np.diag(chol[0])).sum() + 0.5 * m * math.log(2.0 * math.pi)
    W = scipy.linalg.cho_solve(chol, np.eye(m)) - np.outer(alpha, alpha)
    grad = np.empty_like(logp)
    grad[:d] = 0.5 * (flat @ (W * k0).ravel()) / ell2  # dK/dlog l_j = k0 (z_j - z'_j)^2 / l_j^2
    grad[d] = np.sum(W * k0)  # dK/dlog sf = 2 k0
    grad[d + 1] = sn2 * np.trace(W)  # dK/dlog sn = 2 sn^2 I
    return float(nll), grad


@dataclass
class GPModel:
    """The affine `mean` plus one SE-ARD GP per state variable on its residuals."""

    mean: LinearModel
    z_mean: np.ndarray
    z_sd: np.ndarray
    points: np.ndarray  # M x d, standardised inputs
    ell: np.ndarray  # n x d length-scales
    sf2: np.ndarray  # n signal variances
    weights: np.ndarray  # n x M: K^-1 y times the residuals' sd (the posterior mean's weights)
    hyper: np.ndarray  # n x (d + 2): the fitted log hyperparameters (zeros where the GP part is off)

    @property
    def n(self) -> int:
        return self.mean.n

    @property
    def step_flops(self) -> int:
        m, d = self.points.shape
        return self.mean.step_flops + 2 * d + self.n * m * (3 * d + 4)

    def _kernel(self, x: np.ndarray, u: float) -> tuple[np.ndarray, np.ndarray]:
        """The standardised input's differences from the points (M x d) and k(z, points) per output (n x M)."""
        z = (np.append(x, u) - self.z_mean) / self.z_sd
        diff = z[None, :] - self.points
        k = self.sf2[:, None] * np.exp(-0.5 * np.einsum("md,nd->nm", diff * diff, 1.0 / self.ell**2))
        return diff, k

    @property
    def kernel(self) -> tuple:
        """(the compiled step, its packed parameters): step(x, u, p) = `predict`."""
        _, mean = self.mean.kernel
        c = np.ascontiguousarray
        return gp_step, (*mean, c(self.z_mean), c(self.z_sd), c(self.points), c(1.0 / self.ell**2), c(self.sf2),
                         c(self.weights))

    def predict(self, x: np.ndarray, u: float) -> np.ndarray:
        step, p = self.kernel
        return step(np.asarray(x, dtype=np.float64), float(u), p)

    def linearisation(self) -> tuple[np.ndarray, np.ndarray]:
        """(A, B) plus the exact gradient of the GP means at x = 0, u = 0."""
        n = self.n
        diff, k = self._kernel(np.zeros(n), 0.0)
        # d/dz of sum_m k_m w_m = -sum_m k_m w_m diff_m / l^2, then d z / d(x, u) = 1 / sd
        grad = -np.einsum("nm,md,nd->nd", k * self.weights, diff, 1.0 / self.ell**2) / self.z_sd[None, :]
        A, B = self.mean.linearisation()
        return A + grad[:, :n], B + grad[:, n:]


def fit_gp(x: np.ndarray, u: np.ndarray, nxt: np.ndarray, max_condition: float, points: int, iterations: int,
           flops: FlopCounter) -> GPModel:
    """The GP model of the module docstring."""
    mean = fit_linear(x, u, nxt, max_condition, flops)
    n = x.shape[1]
    keep = subset(len(u), points)
    z = np.column_stack([x, u])[keep]
    z_mean, z_sd = _standardise(z)
    zs = (z - z_mean) / z_sd
    m, d = zs.shape
    residual = nxt[keep] - np.array([mean.predict(xi, ui) for xi, ui in zip(x[keep], u[keep], strict=True)])
    flops.charge(m * mean.step_flops + 2 * m * d)
    sq = (zs[:, None, :] - zs[None, :, :]).transpose(2, 0, 1) ** 2
    ell, sf2 = np.ones((n, d)), np.zeros(n)
    weights, hyper = np.zeros((n, m)), np.zeros((n, d + 2))
    scale = max(1.0, float(np.abs(nxt).std()))
    bounds = [GP_BOUNDS[0]] * d + [GP_BOUNDS[1], GP_BOUNDS[2]]
    for i in range(n):
        sd = float(residual[:, i].std())
        if not sd > 1e-12 * scale:
            continue  # the affine mean explains this variable exactly
        y = residual[:, i] / sd
        start = np.array([GP_START[0]] * d + [GP_START[1], GP_START[2]])
        found = scipy.optimize.minimize(gp_nll, start, args=(sq, y), jac=True, method="L-BFGS-B", bounds=bounds,
                                        options={"maxiter": iterations})
        flops.charge(max(found.nfev, 1) * gp_evaluation_flops(m, d))
        logp = found.x
        if not (np.all(np.isfinite(logp)) and math.isfinite(found.fun)):
            raise NoModel(f"the GP's hyperparameter fit for state variable {i} is not finite")
        ell[i], sf2[i], sn2 = np.exp(logp[:d]), math.exp(2.0 * logp[d]), math.exp(2.0 * logp[d + 1])
        K = (sf2[i] * np.exp(-0.5 * (1.0 / ell[i] ** 2 @ sq.reshape(d, -1))).reshape(m, m)
             + (sn2 + JITTER * sf2[i]) * np.eye(m))
        weights[i] = scipy.linalg.cho_solve(scipy.linalg.cho_factor(K, lower=True), y) * sd
        hyper[i] = logp
    return GPModel(mean, z_mean, z_sd, zs, ell, sf2, weights, hyper)


@dataclass
class NetworkModel:
    """x' = x + t_mean + t_sd * net((x, u) standardised)."""

    net: Network
    w: np.ndarray
    z_mean: np.ndarray
    z_sd: np.ndarray
    t_mean: np.ndarray
    t_sd: np.ndarray
    flops: FlopCounter

    @property
    def n(self) -> int:
        return self.net.n_out

    @property
    def step_flops(self) -> int:
        return 2 * self.net.n_in + self.net.forward_flops(1) + 3 * self.n

    @property
    def kernel(self) -> tuple:
        """(the compiled step, its packed parameters): step(x, u, p) = `predict`."""
        w1, w2, w3 = self.net.unpack(self.w)
        c = np.ascontiguousarray
        return network_step, (c(w1[:, :-1]), c(w1[:, -1]), c(w2[:, :-1]), c(w2[:, -1]), c(w3), c(self.z_mean),
                              c(self.z_sd), c(self.t_mean), c(self.t_sd))

    def predict(self, x: np.ndarray, u: float) -> np.ndarray:
        step, p = self.kernel
        return step(np.asarray(x, dtype=np.float64), float(u), p)

    def linearisation(self) -> tuple[np.ndarray, np.ndarray]:
        n = self.n
        z0 = -self.z_mean / self.z_sd
        jac = input_derivatives(self.net, self.w, z0[None, :], self.flops)[0] * self.t_sd[:, None] / self.z_sd[None, :]
        return np.eye(n) + jac[:, :n], jac[:, n:]


def fit_network(x: np.ndarray, u: np.ndarray, nxt: np.ndarray, net: Network, w0: np.ndarray, optimizer: Optimizer,
                points: int, iterations: int, alpha: float, flops: FlopCounter) -> NetworkModel:
    """The network model of the module docstring, trained from weights `w0`."""
    keep = subset(len(u), points)
    z = np.column_stack([x, u])[keep]
    t = (nxt - x)[keep]
    z_mean, z_sd = _standardise(z)
    t_mean, t_sd = _standardise(t)
    flops.charge(2 * z.size + 3 * t.size)
    objective = Objective(net, (z - z_mean) / z_sd, (t - t_mean) / t_sd, "sse", alpha=alpha, flops=flops)
    result = optimizer.minimize(objective, w0, max_iterations=iterations)
    if not np.all(np.isfinite(result.w)):
        raise NoModel(f"the network's training ended with non-finite weights ({result.stop_reason})")
    return NetworkModel(net, result.w, z_mean, z_sd, t_mean, t_sd, flops)
