"""The objective an optimizer minimises: a network, its training data and a loss, with every
evaluation charged to a flop counter and counted by kind.

f(w) = beta * e(w) + alpha/2 * |w|^2, where e is `sse` (eqs 3.4-3.5) or `logprob` (3.7-3.9);
alpha = 0 and beta = 1 give the plain objective, other values the misfit of eq 3.6 (written, as
MacKay does, with halves: the thesis's eq 3.6 omits them; only the scale of alpha differs).
The last forward and backward passes are kept, so an Hv at the point where the gradient was
just taken costs only the R pass (appendix A), and repeated evaluations at one point cost
nothing more.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass
from typing import Any

import numpy as np

from poleharness.budget import FlopCounter, axpy, dot
from poleharness.errors import HarnessError
from poleharness.nn import backprop, losses
from poleharness.nn.network import Network


def _same(kept: np.ndarray, w: Any) -> bool:
    """np.array_equal(kept, w) (kept a float array), without its overhead for an array of kept's shape."""
    if type(w) is np.ndarray and w.shape == kept.shape:
        return bool((kept == w).all())
    return np.array_equal(kept, w)


@dataclass
class _Point:
    w: np.ndarray
    fwd: Any  # a Forward for plain objectives
    f: float
    back: Any = None  # a Backward for plain objectives
    g: np.ndarray | None = None


class Objective:
    """f, grad, f_and_grad and hvp of a network's training objective; all charge `flops`."""

    def __init__(
        self, net: Network, x: np.ndarray, t: np.ndarray, loss: str = "sse",
        alpha: float = 0.0, beta: float = 1.0, flops: FlopCounter | None = None,
    ) -> None:
        if loss not in losses.LOSSES:
            raise HarnessError(f"unknown loss {loss!r}: choose {' or '.join(losses.LOSSES)}")
        if net.output not in losses.OUTPUTS_OF[loss]:
            others = losses.OUTPUTS_OF[loss][1:]
            also = f" ({' or '.join(others)} outputs fit it too)" if others else ""
            raise HarnessError(f"the {loss} objective needs {losses.OUTPUT_OF[loss]} outputs, not {net.output}{also}")
        x, t = np.asarray(x, dtype=np.float64), np.asarray(t, dtype=np.float64)
        if x.ndim != 2 or x.shape[1] != net.n_in or t.shape != (x.shape[0], net.n_out):
            raise HarnessError(f"data of shape {x.shape} -> {t.shape} does not fit a "
                               f"{net.n_in}-{net.n_hidden}-{net.n_out} network")
        self.net, self.x, self.t, self.loss = net, x, t, loss
        self.alpha, self.beta = float(alpha), float(beta)
        self.flops = flops if flops is not None else FlopCounter()
        self.evaluations: Counter[str] = Counter()
        self._last: _Point | None = None

    @property
    def n_weights(self) -> int:
        return self.net.n_weights

    @property
    def patterns(self) -> int:
        return self.x.shape[0]

    # --- flop counts -------------------------------------------------------------------
    def f_flops(self) -> int:
        """Forward pass, loss value, and the misfit's beta scaling and weight term."""
        p, o, n = self.patterns, self.net.n_out, self.n_weights
        flops = self.net.forward_flops(p) + losses.value_flops(self.loss, p, o)
        if self.beta != 1.0:
            flops += 1
        if self.alpha:
            flops += dot(n) + 2  # |w|^2, times alpha/2, added
        return flops

    def grad_flops(self) -> int:
        """The backward pass after a forward pass: output deltas, back-propagation, misfit terms."""
        p, o, n = self.patterns, self.net.n_out, self.n_weights
        flops = losses.delta_flops(self.loss, p, o, self.net.output) + backprop.gradient_flops(self.net, p)
        if self.beta != 1.0:
            flops += p * o
        if self.alpha:
            flops += axpy(n)
        return flops

    def hvp_flops(self) -> int:
        """The R pass after a backward pass."""
        p, o, n = self.patterns, self.net.n_out, self.n_weights
        flops = backprop.r_forward_flops(self.net, p) + backprop.r_backward_flops(self.net, p)
        flops += losses.r_delta_flops(self.loss, p, o, self.net.output)
        if self.beta != 1.0:
            flops += p * o
        if self.alpha:
            flops += axpy(n)
        return flops

    # --- evaluations ---------------------------------------------------------------------
    def _point(self, w: np.ndarray, need_grad: bool) -> _Point:
        """The evaluation at w, reusing the last one; charges only what is computed anew."""
        last = self._last
        fresh = last is None or not _same(last.w, w)
        cost = (self.f_flops() if fresh else 0) + (self.grad_flops() if need_grad and (fresh or last.g is None) else 0)
        self.flops.charge(cost)
        if fresh:
            w = np.array(w, dtype=np.float64)
            fwd, f = self._evaluate(w)
            if self.alpha:
                f += 0.5 * self.alpha * float(w @ w)
            last = self._last = _Point(w, fwd, f)
        if need_grad and last.g is None:
            g, back = self._backward(last)
            if self.alpha:
                g += self.alpha * last.w
            last.g, last.back = g, back
        return last

    def _evaluate(self, w: np.ndarray) -> tuple[Any, float]:
        """Forward pass and beta * loss (the weight term is added by `_point`)."""
        fwd = self.net.forward(w, self.x)
        return fwd, self.beta * losses.value(self.loss, fwd.o, fwd.a2, self.t)

    def _backward(self, point: _Point) -> tuple[np.ndarray, Any]:
        """Gradient of beta * loss by back-propagation, and what the R pass reuses."""
        delta2 = self.beta * losses.delta(self.loss, point.fwd.o, self.t, self.net.output)
        return backprop.gradient(self.net, point.w, point.fwd, delta2)

    def f(self, w: np.ndarray) -> float:
        self.evaluations["f"] += 1
        return self._point(w, need_grad=False).f

    def grad(self, w: np.ndarray) -> np.ndarray:
        self.evaluations["grad"] += 1
        return self._point(w, need_grad=True).g.copy()

    def f_and_grad(self, w: np.ndarray) -> tuple[float, np.ndarray]:
        self.evaluations["f_and_grad"] += 1
        point = self._point(w, need_grad=True)
        return point.f, point.g.copy()

    def hvp(self, w: np.ndarray, v: np.ndarray) -> np.ndarray:
        """The exact product of the Hessian at w with v, by R-backprop (appendix A)."""
        self.evaluations["hvp"] += 1
        v = np.asarray(v, dtype=np.float64)
        if v.shape != (self.n_weights,):
            raise HarnessError(f"hvp needs a vector of {self.n_weights} weights, got shape {v.shape}")
        point = self._point(w, need_grad=True)
        self.flops.charge(self.hvp_flops())
        r_a1, r_z, r_a2 = backprop.r_forward(self.net, point.w, v, point.fwd, point.back.d1)
        r_delta2 = self.beta * losses.r_delta(self.loss, point.fwd.o, r_a2, self.t, self.net.output)
        hv = backprop.r_backward(self.net, point.w, v, point.fwd, point.back, r_a1, r_z, r_delta2)
        if self.alpha:
            hv += self.alpha * v
        return hv

    def training_error(self, w: np.ndarray) -> float:
        """The error the thesis reports (section 3.9.4), not charged: squared differences summed
        over outputs and patterns, divided by the number of patterns; for `logprob`, the negative
        log probability."""
        last = self._last
        if last is not None and type(self)._evaluate is Objective._evaluate and _same(last.w, w):
            fwd = last.fwd  # the forward pass at w was just done (an optimizer's yielded point)
        else:
            fwd = self.net.forward(np.asarray(w, dtype=np.float64), self.x)
        if self.loss == "sse":
            return float(np.sum((fwd.o - self.t) ** 2)) / self.patterns
        return losses.value("logprob", fwd.o, fwd.a2, self.t)

