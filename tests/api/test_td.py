"""TD(lambda) for networks (poleharness.nn.td): lambda = 0 is one gradient step on the squared TD
error with the target held fixed; the trace recursion is the explicit sum of eq 3.64; flops."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from poleharness.budget import FlopCounter
from poleharness.nn import backprop
from poleharness.nn.network import Network
from poleharness.nn.objective import Objective
from poleharness.nn.td import TDLambda, accumulate, td_error


@st.composite
def nets(draw):
    i, h = draw(st.integers(1, 4)), draw(st.integers(0, 4))
    return Network(i, h, 1, draw(st.sampled_from(["tanh", "logsig"])), draw(st.sampled_from(["linear", "logistic"])),
                   draw(st.sampled_from(["layered", "full"])))


@settings(max_examples=100)
@given(nets(), st.integers(0, 2**32 - 1), st.floats(-1.0, 0.0), st.floats(0.0, 1.0), st.floats(0.01, 2.0),
       st.booleans())
def test_lambda_zero_is_one_gradient_step_on_the_squared_td_error_with_the_target_fixed(net, seed, r, gamma, alpha,
                                                                                     terminal):
    rng = np.random.default_rng(seed)
    w = rng.normal(size=net.n_weights)
    x, x_next = rng.normal(size=net.n_in), rng.normal(size=net.n_in)
    td = TDLambda(net, alpha, gamma, 0.0)
    p, g = td.value_and_gradient(w, x)
    p_next = 0.0 if terminal else float(net.forward(w, x_next[None]).o[0, 0])
    target = r + gamma * p_next
    # gradient descent on 1/2 (target - p(x; w))^2, target held fixed: the sse objective on one pattern
    objective = Objective(net, x[None], np.array([[target]]))
    expected = w - alpha * objective.grad(w)
    got = w.copy()
    delta = td.update(got, g, p, r, p_next, terminal)
    assert delta == pytest.approx(target - p, rel=1e-12, abs=1e-15)
    assert np.allclose(got, expected, rtol=1e-12, atol=1e-14)
    assert np.array_equal(td.e, g)  # with lambda = 0 the trace is the current gradient


@settings(max_examples=60)
@given(nets(), st.integers(0, 2**32 - 1), st.floats(0.0, 1.0), st.integers(1, 25))
def test_trace_recursion_equals_the_explicit_sum_of_eq_3_64(net, seed, lam, steps):
    """r = 0, gamma = 1: dw(t) = alpha (p(t + 1) - p(t)) sum_k lambda^(t - k) dp/dw|_k (eq 3.64),
    along a random sequence of inputs, the weights moving as they learn."""
    rng = np.random.default_rng(seed)
    w = 0.5 * rng.normal(size=net.n_weights)
    xs = rng.normal(size=(steps + 1, net.n_in))
    alpha = 0.05
    td = TDLambda(net, alpha, 1.0, lam)
    grads = []
    for t in range(steps):
        p, g = td.value_and_gradient(w, xs[t])
        p_next = float(net.forward(w, xs[t + 1][None]).o[0, 0])
        grads.append(g)
        explicit = sum(lam ** (t - k) * grads[k] for k in range(t + 1))
        before = w.copy()
        delta = td.update(w, g, p, 0.0, p_next)
        assert delta == p_next - p
        scale = 1 + np.abs(explicit).max()
        assert np.allclose(td.e, explicit, rtol=1e-10, atol=1e-12 * scale)
        assert np.allclose(w - before, alpha * delta * explicit, rtol=1e-8, atol=1e-12 * scale * (1 + abs(delta)))


def test_gradient_of_a_logistic_output_is_o_one_minus_o_times_that_of_its_activation():
    rng = np.random.default_rng(1)
    logistic, linear = Network(3, 2, 1, output="logistic"), Network(3, 2, 1)
    w, x = rng.normal(size=logistic.n_weights), rng.normal(size=3)
    p, g = TDLambda(logistic, 0.1, 0.9, 0.5).value_and_gradient(w, x)
    a, g_a = TDLambda(linear, 0.1, 0.9, 0.5).value_and_gradient(w, x)
    assert p == 1.0 / (1.0 + np.exp(-a))
    assert np.allclose(g, p * (1 - p) * g_a, rtol=1e-14)


def test_td_error_and_trace_basics():
    assert td_error(0.0, 0.9, 2.0, 1.0, False) == 0.9 * 2.0 - 1.0
    assert td_error(-1.0, 0.9, 2.0, 0.25, True) == -1.25  # the prediction after a collapse is 0
    e = np.array([1.0, -2.0])
    accumulate(e, np.array([0.5, 0.5]), 0.5)
    assert e.tolist() == [1.0, -0.5]
    e = np.array([np.inf, np.nan])
    accumulate(e, np.array([0.5, 0.25]), 0.0)  # gamma lambda = 0: the gradient, not 0 * inf
    assert e.tolist() == [0.5, 0.25]


@pytest.mark.parametrize("lam", [0.0, 0.7])
def test_flops_charged_per_step(lam):
    net = Network(4, 5, 1, "logsig", "linear", "full")
    counter = FlopCounter()
    td = TDLambda(net, 0.2, 0.9, lam, counter)
    w, x = np.zeros(net.n_weights), np.ones(4)
    _, g = td.value_and_gradient(w, x)
    assert counter.spent == net.forward_flops(1) + backprop.gradient_flops(net, 1)
    td.update(w, g, 0.0, 0.0, 0.0)
    n = net.n_weights
    assert counter.spent == net.forward_flops(1) + backprop.gradient_flops(net, 1) + (2 * n if lam else 0) + 3 + 3 * n
    td.start()
    assert not td.e.any()
