"""The network library: derivatives against finite differences, Hessian properties, flop counts."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from poleharness.budget import FlopBudgetExhausted, FlopCounter
from poleharness.errors import HarnessError
from poleharness.nn import backprop
from poleharness.nn.derivatives import error_bars, gradient_fd, hessian, input_derivatives, jacobian
from poleharness.nn.network import ACTIVATION_FLOPS, Network
from poleharness.nn.objective import Objective

from helpers.derivatives import hessian_fd


@st.composite
def problems(draw, misfit=True):
    """A random network, loss, data, weights and direction."""
    i, h, o = draw(st.integers(1, 4)), draw(st.integers(1, 5)), draw(st.integers(1, 3))
    softmax = o > 1 and draw(st.booleans())
    net = Network(i, h, o, draw(st.sampled_from(["tanh", "logsig"])), "softmax" if softmax else "linear",
                  draw(st.sampled_from(["layered", "full"])))
    p = draw(st.integers(1, 8))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    x = rng.normal(size=(p, i))
    t = np.eye(o)[rng.integers(0, o, p)] if softmax else rng.normal(size=(p, o))
    alpha, beta = (draw(st.sampled_from([0.0, 0.3])), draw(st.sampled_from([1.0, 2.5]))) if misfit else (0.0, 1.0)
    objective = Objective(net, x, t, "logprob" if softmax else "sse", alpha=alpha, beta=beta)
    return objective, rng.normal(size=net.n_weights), rng.normal(size=net.n_weights), rng.normal(size=net.n_weights)


def rel(a: np.ndarray, b: np.ndarray, floor: float = 1e-12) -> float:
    """Relative difference of norms; `floor` is the size below which differences are rounding
    (a central difference of a value of size F with step h is only good to ~1e-16 F / h)."""
    return float(np.linalg.norm(a - b) / max(np.linalg.norm(a), np.linalg.norm(b), floor))


@settings(max_examples=150)
@given(problems())
def test_gradient_and_hv_agree_with_central_differences(problem):
    objective, w, v, _ = problem
    floor = 1e-4 * (1 + abs(objective.f(w)))  # central differences with h = 1e-5 round at ~1e-11 of f
    assert rel(objective.grad(w), gradient_fd(objective, w, 1e-5), floor) < 1e-5
    eps = 1e-5
    hv_fd = (objective.grad(w + eps * v) - objective.grad(w - eps * v)) / (2 * eps)
    assert rel(objective.hvp(w, v), hv_fd, floor) < 1e-5


@settings(max_examples=100)
@given(problems(), st.floats(-3, 3), st.floats(-3, 3))
def test_hv_is_linear_and_symmetric(problem, a, b):
    objective, w, u, v = problem
    hu, hv = objective.hvp(w, u), objective.hvp(w, v)
    combined = objective.hvp(w, a * u + b * v)
    assert np.allclose(combined, a * hu + b * hv, rtol=1e-9, atol=1e-9 * (1 + np.abs(hu).max() + np.abs(hv).max()))
    assert u @ hv == pytest.approx(v @ hu, rel=1e-9, abs=1e-9 * (1 + abs(u @ hv)))


@settings(max_examples=60)
@given(problems())
def test_hessian_from_hv_columns_equals_the_finite_difference_hessian_and_is_symmetric(problem):
    objective, w, _, _ = problem
    exact = hessian(objective, w)
    assert np.allclose(exact, exact.T, rtol=1e-10, atol=1e-10 * (1 + np.abs(exact).max()))
    assert rel(exact, hessian_fd(objective, w, 1e-5), 1e-4 * (1 + abs(objective.f(w)))) < 1e-5


@given(problems(misfit=False))
def test_jacobians_agree_with_central_differences(problem):
    objective, w, _, _ = problem
    net, x, eps = objective.net, objective.x, 1e-6
    floor = 1e-3 * (1 + np.abs(net.forward(w, x).o).max())  # rounding of the differences ~1e-10 of the outputs
    jac = jacobian(net, w, x, FlopCounter())
    fd = np.stack([(net.forward(w + eps * e, x).o - net.forward(w - eps * e, x).o) / (2 * eps)
                   for e in np.eye(net.n_weights)], axis=2)
    assert rel(jac, fd, floor) < 1e-6
    dx = input_derivatives(net, w, x, FlopCounter())
    fd = np.stack([(net.forward(w, x + eps * e).o - net.forward(w, x - eps * e).o) / (2 * eps)
                   for e in np.eye(net.n_in)], axis=2)
    assert rel(dx, fd, floor) < 1e-6


@given(st.integers(1, 6), st.integers(1, 6), st.integers(1, 4), st.integers(1, 300),
       st.sampled_from(["tanh", "logsig"]), st.sampled_from(["layered", "full"]), st.booleans())
def test_flop_counts_equal_closed_forms_in_weight_and_pattern_counts(i, h, o, p, act, con, softmax):
    """Forward: 2 flops per non-bias weight and pattern (a product and a sum, the bias sum standing
    in for the first) plus the activations; backward: per non-bias weight P products and P - 1 sums,
    per bias P - 1 sums, back to the hidden layer H dot products of length O and sigma' (2) and a
    product per hidden node and pattern; R pass: twice the output-layer work of A.7/A.9 plus A.5,
    A.6 and A.8 per hidden node."""
    softmax = softmax and o > 1
    net = Network(i, h, o, act, "softmax" if softmax else "linear", con)
    full = con == "full"
    nonbias = h * i + o * h + (o * i if full else 0)
    assert nonbias == net.n_weights - h - o
    forward = 2 * p * nonbias + p * h * ACTIVATION_FLOPS[act] + (p * (5 * o - 2) if softmax else 0)
    assert net.forward_flops(p) == forward
    backward = (2 * p - 1) * nonbias + (p - 1) * (h + o) + 2 * p * h * o + 2 * p * h
    assert backprop.gradient_flops(net, p) == backward
    second = 2 if act == "tanh" else 3
    r_forward = 2 * p * h * i + p * h + 4 * p * o * h + (2 * p * o * i if full else 0)
    r_backward = (2 * (2 * p - 1) * o * h + o * h + (p - 1) * o + ((2 * p - 1) * o * i if full else 0)
                  + 2 * p * h * (2 * o - 1) + p * h * (5 + second) + (2 * p - 1) * h * i + (p - 1) * h)
    assert backprop.r_forward_flops(net, p) + backprop.r_backward_flops(net, p) == r_forward + r_backward


def test_evaluations_charge_their_counts_and_reuse_the_last_point():
    net = Network(1, 5, 1)
    x = np.linspace(-3, 3, 31)[:, None]
    counter = FlopCounter()
    objective = Objective(net, x, np.sin(x), flops=counter)
    w = net.initial_weights(np.random.default_rng(0))
    objective.f(w)
    assert counter.spent == objective.f_flops()
    objective.grad(w)  # same point: only the backward pass
    assert counter.spent == objective.f_flops() + objective.grad_flops()
    objective.hvp(w, w)
    assert counter.spent == objective.f_flops() + objective.grad_flops() + objective.hvp_flops()
    objective.f_and_grad(w)  # nothing new
    assert counter.spent == objective.f_flops() + objective.grad_flops() + objective.hvp_flops()
    assert dict(objective.evaluations) == {"f": 1, "grad": 1, "hvp": 1, "f_and_grad": 1}


def test_budget_refuses_an_evaluation_it_cannot_pay_for():
    net = Network(1, 5, 1)
    x = np.linspace(-3, 3, 31)[:, None]
    objective = Objective(net, x, np.sin(x), flops=FlopCounter(objective_flops := 867))
    assert Objective(net, x, np.sin(x)).f_flops() == objective_flops + 1
    with pytest.raises(FlopBudgetExhausted):
        objective.f(net.initial_weights(np.random.default_rng(0)))
    assert objective.flops.spent == 0


def test_error_bars_widen_where_there_are_no_data():
    import scipy.optimize

    from poleharness.plugins.tasks.errorbars import ErrorBars

    task = ErrorBars()
    net = task.network()
    objective = task.objective(net, FlopCounter())
    fit = scipy.optimize.minimize(objective.f_and_grad, net.initial_weights(np.random.default_rng(0)), jac=True,
                                  method="BFGS")
    means = task.extras(objective, fit.x)["mean_variance"]
    assert means["gap"] > 10 * means["data"] and means["outside"] > 10 * means["data"]
    bars = error_bars(objective, fit.x, np.array([[0.0], [2.0]]))
    assert bars.shape == (2, 1) and bars[0, 0] > bars[1, 0] > 0


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (dict(n_in=0, n_hidden=5, n_out=1), "positive whole number of inputs"),
        (dict(n_in=1, n_hidden=5, n_out=1, activation="relu"), "unknown activation 'relu'"),
        (dict(n_in=1, n_hidden=5, n_out=1, output="softmax"), "softmax outputs need at least 2"),
        (dict(n_in=1, n_hidden=5, n_out=1, connectivity="dense"), "unknown connectivity 'dense'"),
    ],
)
def test_bad_architectures(kwargs, message):
    with pytest.raises(HarnessError, match=message):
        Network(**kwargs)


def test_loss_must_fit_the_outputs():
    net = Network(2, 3, 2, output="softmax")
    with pytest.raises(HarnessError, match="the sse objective needs linear outputs, not softmax"):
        Objective(net, np.zeros((3, 2)), np.zeros((3, 2)), "sse")


# --- the grown network: no hidden nodes (a linear network), logistic outputs -----------------------

@st.composite
def grown_problems(draw):
    """A network with no hidden nodes or a logistic output (or both), sse data, weights, direction."""
    i, h, o = draw(st.integers(1, 4)), draw(st.integers(0, 3)), draw(st.integers(1, 3))
    output = draw(st.sampled_from(["linear", "logistic"])) if h else "logistic"
    if h and output == "linear":
        h = 0  # a linear network: the new shape with the old output
    net = Network(i, h, o, draw(st.sampled_from(["tanh", "logsig"])), output,
                  draw(st.sampled_from(["layered", "full"])))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    p = draw(st.integers(1, 8))
    x = rng.normal(size=(p, i))
    t = rng.uniform(0.05, 0.95, (p, o)) if output == "logistic" else rng.normal(size=(p, o))
    alpha, beta = draw(st.sampled_from([0.0, 0.3])), draw(st.sampled_from([1.0, 2.5]))
    objective = Objective(net, x, t, "sse", alpha=alpha, beta=beta)
    return objective, rng.normal(size=net.n_weights), rng.normal(size=net.n_weights)


@settings(max_examples=120)
@given(grown_problems())
def test_grown_networks_gradient_hv_and_jacobians_agree_with_central_differences(problem):
    """The checks above, on networks without hidden nodes and with logistic outputs."""
    objective, w, v = problem
    test_gradient_and_hv_agree_with_central_differences.hypothesis.inner_test((objective, w, v, v))
    test_hessian_from_hv_columns_equals_the_finite_difference_hessian_and_is_symmetric.hypothesis.inner_test(
        (objective, w, v, v))
    test_jacobians_agree_with_central_differences.hypothesis.inner_test((objective, w, v, v))


@given(st.integers(1, 6), st.integers(1, 4), st.integers(1, 300), st.sampled_from(["linear", "logistic"]))
def test_linear_network_flop_counts_equal_closed_forms(i, o, p, output):
    """No hidden nodes: forward 2 flops per direct link and pattern (the bias sum standing in for
    the first) plus 4 per logistic output; backward P products and P - 1 sums per link, P - 1 sums
    per bias; R pass the forward's products again and the output layer of A.7."""
    net = Network(i, 0, o, output=output)
    assert net.connectivity == "full" and net.n_weights == o * (i + 1)
    assert net.forward_flops(p) == 2 * p * o * i + (4 * p * o if output == "logistic" else 0)
    assert backprop.gradient_flops(net, p) == (2 * p - 1) * o * i + (p - 1) * o
    assert backprop.r_forward_flops(net, p) == 2 * p * o * i
    assert backprop.r_backward_flops(net, p) == (2 * p - 1) * o * i + (p - 1) * o


@given(st.integers(1, 6), st.integers(1, 6), st.integers(1, 4), st.integers(1, 50),
       st.sampled_from(["tanh", "logsig"]), st.sampled_from(["layered", "full"]))
def test_logistic_output_flop_counts(i, h, o, p, act, con):
    """A logistic output adds 4 flops per output and pattern to the forward pass of the same
    network with linear outputs; sse on it adds o (1 - o) and a product to each delta (3) and 9
    flops per output and pattern to the R pass; back-propagation itself is unchanged."""
    linear, logistic = Network(i, h, o, act, "linear", con), Network(i, h, o, act, "logistic", con)
    assert logistic.forward_flops(p) == linear.forward_flops(p) + 4 * p * o
    assert backprop.gradient_flops(logistic, p) == backprop.gradient_flops(linear, p)
    x, rng = np.zeros((p, i)), np.random.default_rng(0)
    a, b = Objective(linear, x, rng.normal(size=(p, o))), Objective(logistic, x, rng.uniform(size=(p, o)))
    assert b.f_flops() == a.f_flops() + 4 * p * o
    assert b.grad_flops() == a.grad_flops() + 3 * p * o
    assert b.hvp_flops() == a.hvp_flops() + 9 * p * o


def test_linear_network_is_w3_x_plus_b_and_logistic_output_is_in_the_unit_interval():
    rng = np.random.default_rng(3)
    net = Network(4, 0, 2)
    w = rng.normal(size=net.n_weights)
    _, w2, w3 = net.unpack(w)
    x = rng.normal(size=(7, 4))
    fwd = net.forward(w, x)
    assert fwd.z.shape == (7, 0)
    assert np.array_equal(fwd.o, x @ w3.T + w2[:, -1])  # bit for bit: 0 + b + W3 x = W3 x + b
    assert Network(4, 0, 2) == Network(4, 0, 2, connectivity="full")
    sig = Network(4, 3, 2, "tanh", "logistic")
    out = sig.forward(rng.normal(size=sig.n_weights), x)
    assert np.array_equal(out.o, 1.0 / (1.0 + np.exp(-out.a2)))
    assert 0 < out.o.min() < 0.5 < out.o.max() < 1


def test_logistic_outputs_take_sse_only():
    net = Network(2, 3, 2, output="logistic")
    with pytest.raises(HarnessError, match="the logprob objective needs softmax outputs, not logistic"):
        Objective(net, np.zeros((3, 2)), np.eye(2)[[0, 1, 0]], "logprob")
    with pytest.raises(HarnessError,
                       match=r"the sse objective needs linear outputs, not softmax \(logistic outputs fit it too\)"):
        Objective(Network(2, 3, 2, output="softmax"), np.zeros((3, 2)), np.zeros((3, 2)), "sse")
    with pytest.raises(HarnessError, match="positive whole number of hidden nodes, got -1"):
        Network(2, -1, 1)
