"""The `anderson-ac` learner and the `pole-anderson` plant: one step by hand, the compiled kernel
against the step-by-step path, flops, diverging updates undone (a collapse, the run goes on),
Anderson's restart state, and a bounded learning run."""

from __future__ import annotations

import math
from unittest import mock

import numpy as np
import pytest

from poleharness.budget import Budget, FlopCounter
from poleharness.engine.run import execute
from poleharness.engine.setup import RunSpec
from poleharness.errors import HarnessError
from poleharness.nn.network import Network
from poleharness.plugins.learners import anderson_ac
from poleharness.plugins.learners.anderson_ac import AndersonAC, BartoAnderson
from poleharness.plugins.plants.barto import Barto
from poleharness.registry.entries import Entry
from poleharness.registry.manager import Registry
from poleharness.results import validate

CMD = ["poleharness", "test"]


class Recorded(AndersonAC):
    name = "anderson-ac-recorded"
    made: list[AndersonAC] = []

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        Recorded.made.append(self)


class Stepped(Recorded):
    name = "anderson-ac-stepped"

    def trial_kernel(self, plant):
        return None


@pytest.fixture(scope="module")
def reg() -> Registry:
    registry = Registry.load(strict=False, warn=lambda m: None)
    plugin = registry.entry("learners", "anderson-ac").plugin
    for cls in (Recorded, Stepped):
        registry.entries["learners"].setdefault(cls.name, Entry("learners", cls.name, cls, plugin))
    return registry


def recorded_run(reg, learner, plant="barto", **kw):
    Recorded.made.clear()
    kw.setdefault("budget", Budget(max_trials=30, max_steps=300))
    doc = execute(RunSpec(plant=plant, learner=learner, **kw), reg, CMD)
    return doc, Recorded.made[-1]


def test_one_step_by_hand():
    """Forward passes, r_hat with v(t + 1) from the same weights, the sign-of-weight hidden
    updates and the actor's (q - p) factor, against numpy arithmetic written out here."""
    learner = AndersonAC(Barto(), np.random.default_rng(5), FlopCounter(), hidden=3)
    wc0, wa0 = learner.wc.copy(), learner.wa.copy()
    net = Network(4, 3, 1, "logsig", "linear", "full")
    scale = np.array([math.radians(12), math.radians(115), 2.4, 1.5])
    s0, s1 = np.array([0.01, -0.2, 0.3, 0.1]), np.array([0.012, -0.1, 0.302, 0.12])
    x0, x1 = (s0 + scale) / (2 * scale), (s1 + scale) / (2 * scale)
    u = np.random.default_rng(5)
    u.uniform(size=2 * net.n_weights)  # the initial weights
    draw = u.random(anderson_ac.NOISE_BLOCK)[0]

    def fwd(w, x):  # bias input 0.5: the Network's bias weights scaled by it
        w = w.copy()
        w1, w2, _ = net.unpack(w)
        w1[:, -1] *= 0.5
        w2[:, -1] *= 0.5
        f = net.forward(w, x[None])
        return float(f.o[0, 0]), f.z[0]

    learner.start_trial(s0)
    force = learner.act(s0)
    v0, y0 = fwd(wc0, x0)
    a0, z0 = fwd(wa0, x0)
    p0 = 1 / (1 + math.exp(-a0))
    q = 1.0 if draw <= p0 else 0.0
    assert force == (10.0 if q else -10.0)
    assert learner.mem[anderson_ac.V] == pytest.approx(v0, rel=1e-13)
    assert learner.mem[anderson_ac.P] == pytest.approx(p0, rel=1e-13)
    learner.learn(0.0, s1, False)
    v1, _ = fwd(wc0, x1)
    r_hat = 0.9 * v1 - v0

    def expected(w, z, factor, hidden_rate, output_rate):
        w1, w2, w3 = (m.copy() for m in net.unpack(w.copy()))
        out = w.copy()
        n1, n2, n3 = net.unpack(out)
        sign = np.where(w2[0, :-1] < 0, -1.0, 1.0)
        f = z * (1 - z) * sign
        n1[:, :-1] = w1[:, :-1] + hidden_rate * factor * np.outer(f, x0)
        n1[:, -1] = w1[:, -1] + hidden_rate * factor * f * 0.5
        n2[0, :-1] = w2[0, :-1] + output_rate * factor * z
        n2[0, -1] = w2[0, -1] + output_rate * factor * 0.5
        n3[0] = w3[0] + output_rate * factor * x0
        return out

    np.testing.assert_allclose(learner.wc, expected(wc0, y0, r_hat, 0.05, 0.2), rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(learner.wa, expected(wa0, z0, r_hat * (q - p0), 0.2, 1.0), rtol=1e-12, atol=1e-15)
    # a collapse: r_hat = -1 - v(t), the prediction after it 0
    learner.act(s1)
    v_t = learner.mem[anderson_ac.V]
    wc = learner.wc.copy()
    learner.learn(-1.0, np.array([0.5, 0, 0, 0]), True)
    g = np.empty_like(wc)
    anderson_ac.derivative(wc, 3, learner.x, 0.5, learner.yc, True, g)
    np.testing.assert_allclose(learner.wc, wc + learner.rates_c * (-1.0 - v_t) * g, rtol=1e-12, atol=1e-15)


CASES = [
    dict(seed=0),
    dict(seed=1, learner_params={"lambda": 0.7, "hidden_update": "gradient", "hidden": 4}),
    dict(seed=2, plant="pole-anderson", start="anderson-random", plant_params={"mu_p": 0.0, "mu_r": 0.0}),
    dict(seed=3, budget=Budget(max_trials=50, max_steps=100_000, max_flops=300_000)),
]


@pytest.mark.parametrize("case", CASES, ids=["default", "traces-gradient", "anderson-random", "flops"])
def test_kernel_equals_step_by_step_trials_and_weights(reg, case):
    with mock.patch.object(AndersonAC, "noise_block", 37):  # cross many blocks of draws inside trials
        fast, kernel = recorded_run(reg, "anderson-ac-recorded", **case)
        slow, stepped = recorded_run(reg, "anderson-ac-stepped", **case)
    assert fast["trials"] == slow["trials"]
    assert len(fast["trials"]) > 1 and fast["stop_reason"] == slow["stop_reason"]
    assert fast["stop_reason"] == ("flops" if "budget" in case else "max_trials")
    for name in ("wc", "wa", "ec"):
        assert np.array_equal(getattr(kernel, name), getattr(stepped, name)), name
    steps = sum(t["steps"] for t in fast["trials"])
    assert fast["metrics"]["flops"] == steps * kernel.flops_per_step


def test_flops_per_step_closed_form():
    """H = 5, I = 4, n = 35 weights a network: 3 forward passes, the derivatives, updates, test."""
    h, i, n = 5, 4, 35
    forward = h * (2 * i + 5) + 2 * h + 2 * i + 1
    derivative = h * (i + 5)
    assert AndersonAC(Barto(), np.random.default_rng(0), FlopCounter()).flops_per_step == (
        2 * 2 * i + 3 * forward + 4 + 1 + 3 + 2 * derivative + 3 * n + 2 + 3 * n + 2 * n + 2)
    traced = AndersonAC(Barto(), np.random.default_rng(0), FlopCounter(),
                        **{"lambda": 0.5, "hidden_update": "gradient"})
    assert traced.flops_per_step == 2 * 2 * i + 3 * forward + 4 + 1 + 3 + 2 * (derivative - h) + 2 * n + 8 * n + 4


@pytest.mark.parametrize("stepped", [False, True])
def test_a_diverging_update_is_undone_and_ends_its_trial_as_a_collapse(reg, stepped):
    """Learning rates of 1e300 overflow the weights at once: each such update is undone (the
    weights stay finite), its trial ends as a collapse one step later (the NaN force), and the run
    goes on to its trial budget."""
    name = "anderson-ac-stepped" if stepped else "anderson-ac-recorded"
    doc = execute(RunSpec(plant="barto", learner=name, budget=Budget(max_trials=20, max_steps=1000), seed=0,
                          learner_params={"beta": 1e300, "beta_h": 1e300}), reg, CMD)
    validate(doc)
    assert doc["stop_reason"] == "max_trials" and {t["ended"] for t in doc["trials"]} == {"collapse"}
    learner = Recorded.made[-1]
    assert np.all(np.isfinite(learner.wc)) and np.all(np.isfinite(learner.wa))
    assert learner.divergences >= 19


def test_kernel_equals_step_by_step_on_a_diverging_run(reg):
    kw = dict(budget=Budget(max_trials=20, max_steps=1000), learner_params={"beta": 1e300, "beta_h": 1e300})
    fast, a = recorded_run(reg, "anderson-ac-recorded", **kw)
    slow, b = recorded_run(reg, "anderson-ac-stepped", **kw)
    assert fast["trials"] == slow["trials"] and a.divergences == b.divergences
    assert np.array_equal(a.wc, b.wc) and np.array_equal(a.wa, b.wa)


def test_a_state_far_outside_the_scales_is_a_collapse_and_learns_nothing_non_finite(reg):
    """The conformance check's NaN plant starts at theta_dot = 1e200: the update from it overflows,
    is undone, and the trial is a collapse."""
    learner = AndersonAC(Barto(), np.random.default_rng(0), FlopCounter())
    wc, wa = learner.wc.copy(), learner.wa.copy()
    start = np.array([0.0, 1e200, 0.0, 0.0])
    learner.start_trial(start)
    learner.act(start)
    learner.learn(-1.0, np.full(4, np.nan), True)
    assert np.array_equal(learner.wc, wc) and np.array_equal(learner.wa, wa)
    learner.start_trial(np.zeros(4))
    assert learner.divergences == 1 and learner.mem[anderson_ac.DIVERGED] == 0.0


def test_anderson_random_start_is_uniform_over_the_bounds():
    plant = BartoAnderson()
    start = plant.start("anderson-random")
    draws = np.array([start.draw(np.random.default_rng(s), 4) for s in range(2000)])
    half = np.array([math.radians(12), 2.01, 2.4, 1.5])
    assert np.all(np.abs(draws) < half)
    assert np.all(draws.max(axis=0) > 0.95 * half) and np.all(draws.min(axis=0) < -0.95 * half)
    h = np.array(start.half_widths)
    assert np.array_equal(start.draw(np.random.default_rng(7), 4), np.random.default_rng(7).uniform(-h, h))
    assert set(Barto.starts) < set(plant.starts)
    assert dict(plant.params) == dict(Barto().params)


def test_bad_parameters_are_one_line_errors():
    with pytest.raises(HarnessError, match="hidden_update"):
        AndersonAC(Barto(), np.random.default_rng(0), FlopCounter(), hidden_update="value")
    with pytest.raises(HarnessError, match="gamma"):
        AndersonAC(Barto(), np.random.default_rng(0), FlopCounter(), gamma=1.5)


def test_a_bounded_learning_run_in_anderson_setting_improves(reg):
    """Anderson's setting (frictionless, random restarts), 5000 trials: the mean trial of the last
    1000 is several times that of the first 1000 (learning, not yet success: that takes ~10,000)."""
    doc = execute(RunSpec(plant="pole-anderson", learner="anderson-ac", start="anderson-random", seed=10001,
                          plant_params={"mu_p": 0.0, "mu_r": 0.0}, budget=Budget(max_trials=5000, max_steps=100_000)),
                  reg, CMD)
    steps = [t["steps"] for t in doc["trials"]]
    assert len(steps) == 5000 and np.mean(steps[-1000:]) > 3 * np.mean(steps[:1000])
