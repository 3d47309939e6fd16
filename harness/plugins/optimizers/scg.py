"""Optimizer `scg`: Møller's (1993) scaled conjugate gradient (section 3.7.2, eqs 3.35-3.49).

Each iteration k, with r = -g and search direction p (p(1) = r(1)):

1. When the last step succeeded, the curvature along p: s = H p estimated by Møller's difference of
   gradients s = (g(w + sigma_k p) - g(w)) / sigma_k (eq 3.48) and delta = p^T s (eq 3.35).
   Møller scales the difference step by sigma_k = sigma / |p| (his paper), the thesis's eq 3.49 by
   sigma / p^T p; the Param `sigma_scale` chooses (`norm`, Møller's, by default). sigma = 1e-4.
2. Scale: delta += (lambda - lambda-bar) |p|^2 (eq 3.36).
3. If delta <= 0 there is NO minimum along p (the sentence before eq 3.36 reverses this test):
   lambda-bar = 2 (lambda - delta/|p|^2), delta = -delta + lambda |p|^2 (eqs 3.37-3.38),
   lambda = lambda-bar; now delta > 0.
4. mu = p^T r, step alpha = mu / delta (eq 3.39), and the comparison parameter
   Delta = 2 delta (f(w) - f(w + alpha p)) / mu^2 (eq 3.46).
5. Only if Delta >= 0 — f does not increase — the step is taken: w += alpha p, lambda-bar = 0,
   and the new direction is p = r(k+1) + beta p with Møller's
   beta = (|r(k+1)|^2 - r(k+1)^T r(k)) / mu, or p = r(k+1) every `restart` iterations (k mod
   restart = 0; n_w by default). Otherwise w stays, lambda-bar = lambda, and the same direction is
   tried again with the larger lambda set in 6 (no new curvature is needed: step 2 adds the change).
6. The scale lambda (lambda(1) = 1e-6), `lambda_update=moller` (default, Møller's paper):
   Delta >= 0.75: lambda /= 4; Delta < 0.25: lambda += delta (1 - Delta) / |p|^2, delta the
   scaled value of steps 2-3. `lambda_update=thesis` is eq 3.47 as printed: Delta > 0.75:
   lambda /= 4; 0 < Delta < 0.25: lambda += p^T H p (1 - Delta) / |p|^2 with the un-scaled
   curvature of step 1; otherwise unchanged — except after a rejected step (Delta < 0), where eq
   3.47 would leave lambda, and so the rejected step, unchanged for ever: there both variants use
   Møller's increase. Both accept steps by Møller's Delta >= 0 (the thesis writes Delta > 0; the two
   differ only when f is exactly unchanged).

The method ends (converged) when r = 0. Should mu = p^T r be exactly 0 with r != 0 it restarts
with p = r (a guard; Møller's directions are not orthogonal to r in exact arithmetic).
`scgrbp` is this algorithm with the exact H p of RBackprop in step 1 (section 3.7.2,
"A place for RBackprop").
"""

from __future__ import annotations

import math

import numpy as np

from poleharness import hookimpl
from poleharness.budget import FlopCounter, axpy, dot
from poleharness.nn.objective import Objective
from poleharness.optimizer import Optimizer
from poleharness.params import Param
from poleharness.preset import FOLLOWS_THESIS

#: The parameters scg and scgrbp share.
SCALING = (
    Param("lambda1", 1e-6, "initial scale lambda(1) (section 3.7.2)", low=0.0, low_open=True,
          source="thesis: section 3.7.2"),
    Param("lambda_update", "moller", "scale update: Møller's paper or eq 3.47 as printed (see the description)",
          kind=str, choices=("moller", "thesis"), source="authors: Møller 1993"),
    Param("restart", None, "restart with p = r every this many iterations (default: the number of weights)",
          kind=int, low=1, optional=True, source="authors: Møller 1993 (p = r every n_w iterations)"),
)
DIFFERENCE = (
    Param("sigma", 1e-4, "difference step scale sigma of eqs 3.48-3.49 (0 < sigma <= 1e-4)",
          low=0.0, low_open=True, high=1e-4, source="thesis: eq 3.49 (0 < sigma <= 1e-4: its upper end)"),
    Param("sigma_scale", "norm", "sigma_k = sigma/|p| (norm, Møller) or sigma/p^T p (squared_norm, eq 3.49)",
          kind=str, choices=("norm", "squared_norm"), source="authors: Møller 1993 (sigma/|p|)"),
)


class ScaledConjugateGradient(Optimizer):
    """Møller's scaled conjugate gradient (1993; eqs 3.35-3.49), H p by a difference of gradients
    (eq 3.48); lambda(1) = 1e-6, sigma = 1e-4; steps only where f does not increase."""

    name = "scg"
    presets = FOLLOWS_THESIS
    description = __doc__
    parameters = SCALING + DIFFERENCE

    def hessian_times(self, objective: Objective, w: np.ndarray, g: np.ndarray, p: np.ndarray, pp: float) -> np.ndarray:
        """s ~ H p by eq 3.48, s = (g(w + sigma_k p) - g) / sigma_k; pp = |p|^2, g the gradient at w."""
        flops, n = objective.flops, objective.n_weights
        if self.params["sigma_scale"] == "norm":
            flops.charge(2)  # square root, division
            sigma_k = self.params["sigma"] / math.sqrt(pp)
        else:
            flops.charge(1)
            sigma_k = self.params["sigma"] / pp
        flops.charge(axpy(n))
        g_shift = objective.grad(w + sigma_k * p)
        flops.charge(2 * n)  # difference, division
        return (g_shift - g) / sigma_k

    def iterate(self, objective, w0):
        flops, n = objective.flops, objective.n_weights
        restart = self.params["restart"] or n
        thesis = self.params["lambda_update"] == "thesis"
        lam, lam_bar = self.params["lambda1"], 0.0
        w = w0
        f, g = objective.f_and_grad(w)
        flops.charge(n)
        r = p = -g
        k, success = 0, True
        yield w, f
        while True:
            if success:  # step 1: the direction's statistics and curvature
                flops.charge(2 * dot(n) + 1)  # |p|^2, mu = p^T r, the zero test
                pp, mu = float(p @ p), float(p @ r)
                if mu == 0.0:
                    flops.charge(dot(n) + 1)
                    p = r
                    pp = mu = float(r @ r)
                    if pp == 0.0:
                        return  # r = 0: a stationary point (Møller's step 9)
                s = self.hessian_times(objective, w, g, p, pp)
                flops.charge(dot(n))
                curvature = delta = float(p @ s)
            flops.charge(3 + 1)  # step 2, and the sign test of step 3
            delta += (lam - lam_bar) * pp
            if delta <= 0.0:  # step 3: no minimum along p; make delta positive
                flops.charge(5)
                lam_bar = 2.0 * (lam - delta / pp)
                delta = lam * pp - delta
                lam = lam_bar
            flops.charge(1 + axpy(n))  # step 4
            alpha = mu / delta
            w_try = w + alpha * p
            f_try = objective.f(w_try)
            flops.charge(5 + 1)  # Delta (eq 3.46), the acceptance test
            comparison = 2.0 * delta * (f - f_try) / (mu * mu)
            k += 1
            success = comparison >= 0.0
            if success:  # step 5
                g_new = objective.grad(w_try)
                flops.charge(n)
                r_new = -g_new
                if k % restart == 0:
                    p = r_new
                else:
                    flops.charge(2 * dot(n) + 2 + axpy(n))
                    beta = (float(r_new @ r_new) - float(r_new @ r)) / mu
                    p = r_new + beta * p
                w, f, g, r, lam_bar = w_try, f_try, g_new, r_new, 0.0
            else:
                lam_bar = lam
            lam = self._scale(lam, comparison, delta, curvature, pp, success, thesis, flops)
            yield w, f

    @staticmethod
    def _scale(
        lam: float, comparison: float, delta: float, curvature: float, pp: float,
        success: bool, thesis: bool, flops: FlopCounter,
    ) -> float:
        """Step 6: the new lambda from Delta (Møller's rule, or eq 3.47 for accepted steps)."""
        if thesis and success:
            flops.charge(3)  # Delta > 0.75, 0 < Delta, Delta < 0.25
            if comparison > 0.75:
                flops.charge(1)
                return lam / 4.0
            if 0.0 < comparison < 0.25:
                flops.charge(4)
                return lam + curvature * (1.0 - comparison) / pp
            return lam
        flops.charge(2)  # Delta >= 0.75, Delta < 0.25
        if comparison >= 0.75:
            flops.charge(1)
            return lam / 4.0
        if comparison < 0.25:
            flops.charge(4)
            return lam + delta * (1.0 - comparison) / pp
        return lam


@hookimpl
def register_optimizers(register) -> None:
    register(ScaledConjugateGradient)
