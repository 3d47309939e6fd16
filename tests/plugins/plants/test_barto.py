"""The cart-pole of appendix B: symmetry, batch/single agreement, bounds, Florian's friction."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from poleharness.errors import HarnessError
from poleharness.plugins.plants.barto import Barto, Geva, accelerations

finite = st.floats(-3.0, 3.0, allow_nan=False)
states = st.tuples(finite, st.floats(-20, 20), st.floats(-3, 3), st.floats(-20, 20))
forces = st.floats(-20.0, 20.0, allow_nan=False)
frictions = st.sampled_from(["thesis", "florian"])
frictionless = st.booleans()


def plant_for(friction: str, zero: bool) -> Barto:
    return Barto(friction=friction, **({"mu_p": 0.0, "mu_r": 0.0} if zero else {"mu_p": 0.002, "mu_r": 0.5}))


@given(states, forces, frictions, frictionless)
def test_mirror_symmetry(s, u, friction, zero):
    """(s, u) -> (-s, -u) gives exactly -next: the equations are odd in state and force."""
    plant = plant_for(friction, zero)
    s = np.array(s)
    assert np.array_equal(plant.step(-s, -u), -plant.step(s, u))


@given(st.lists(st.tuples(states, forces), min_size=1, max_size=40), frictions, frictionless)
def test_batch_steps_equal_single_steps_exactly(rows, friction, zero):
    plant = plant_for(friction, zero)
    batch = np.array([r[0] for r in rows])
    u = np.array([r[1] for r in rows])
    single = np.array([plant.step(batch[i], u[i]) for i in range(len(rows))])
    assert np.array_equal(plant.step(batch, u), single)


@given(states)
def test_collapse_is_leaving_table_b2_bounds(s):
    """Barto bounds: |theta| < 12 degrees and |x| < 2.4 m, open intervals; velocities free."""
    plant = Barto()
    inside = abs(s[0]) < math.radians(12) and abs(s[2]) < 2.4
    assert plant.failed(np.array(s)) is (not inside)


@given(st.lists(states, min_size=1, max_size=30))
def test_batch_collapse_check_equals_single(rows):
    plant = Barto()
    batch = np.array(rows)
    assert plant.failed(batch).tolist() == [plant.failed(r) for r in batch]


def test_geva_bounds_are_90_degrees_and_nan_is_a_collapse():
    assert not Geva().failed(np.array([math.radians(89), 0, 0, 0]))
    assert Geva().failed(np.array([math.radians(90), 0, 0, 0]))
    assert Barto().failed(np.array([0.0, math.nan, 0.0, 0.0]))
    assert Barto().failed(np.array([0.0, 0.0, -2.4, 0.0]))


def test_parameters_follow_table_b3_with_the_documented_corrections():
    barto = Barto()
    assert dict(barto.params) == {
        "g": 9.81, "M": 1.0, "m": 0.1, "l": 0.5, "I": None, "mu_p": 2e-6, "mu_r": 5e-4,
        "dt": 0.02, "friction": "thesis",
    }
    assert barto.inertia == pytest.approx(0.1 * 0.25 / 3)
    assert Barto(I=0.0).inertia == 0.0
    assert Geva().params["mu_r"] == 0.0 and Geva().params["mu_p"] == 0.0


def test_upright_equilibrium_and_gravity_direction():
    plant = Barto(mu_p=0.0, mu_r=0.0)
    assert np.array_equal(plant.step(np.zeros(4), 0.0), np.zeros(4))
    # theta > 0 leans towards -x (figure B.1): gravity makes it fall further.
    nxt = plant.step(np.array([0.1, 0.0, 0.0, 0.0]), 0.0)
    assert nxt[1] > 0
    # a positive force accelerates the trolley to +x and raises theta_ddot (eq B.23).
    nxt = plant.step(np.zeros(4), 10.0)
    assert nxt[3] > 0 and nxt[1] > 0


def test_euler_step_matches_eqs_b23_b24_by_hand():
    """One step computed directly from the printed equations (mu_p in the torque balance)."""
    g, M, m, length, mu_p, mu_r, dt = 9.81, 1.0, 0.1, 0.5, 2e-6, 5e-4, 0.02
    inertia = m * length * length / 3
    th, thd, x, xd, u = 0.05, -0.3, 0.2, 0.7, 7.0
    sgn = 1.0
    num = -mu_p * thd / (m * length) + g * math.sin(th) + math.cos(th) / (M + m) * (
        u - mu_r * sgn - m * length * thd**2 * math.sin(th)
    )
    th_acc = num / (length * (inertia / (m * length * length) + 1 - math.cos(th) ** 2 * m / (M + m)))
    x_acc = (u - mu_r * sgn + m * length * (th_acc * math.cos(th) - thd**2 * math.sin(th))) / (M + m)
    expected = [th + dt * thd, thd + dt * th_acc, x + dt * xd, xd + dt * x_acc]
    assert Barto().step(np.array([th, thd, x, xd]), u) == pytest.approx(expected, rel=1e-14, abs=1e-15)


@settings(max_examples=300)
@given(states, forces)
def test_florian_friction_satisfies_newton_euler_with_coulomb_friction(s, u):
    """The corrected model's accelerations solve the force and torque balances (eqs B.2–B.4)
    with trolley friction mu_c |N| sign(x_dot) on the true normal force N."""
    plant = Barto(friction="florian", mu_r=0.8, mu_p=0.01)
    g, M, m, length, inertia, mu_p, mu_r = plant.p[:7]
    th, thd, _x, xd = s
    th_acc, x_acc = accelerations(th, thd, xd, u, plant.p)
    mu_c = mu_r / ((M + m) * g)
    normal = (M + m) * g - m * length * (th_acc * math.sin(th) + thd**2 * math.cos(th))
    friction = mu_c * abs(normal) * np.sign(xd)
    torque = (inertia + m * length * length) * th_acc - (m * g * length * math.sin(th)
                                                         + m * length * math.cos(th) * x_acc - mu_p * thd)
    force = (M + m) * x_acc - (u + m * length * (th_acc * math.cos(th) - thd**2 * math.sin(th)) - friction)
    scale = 1.0 + abs(u) + m * length * thd**2 + (M + m) * g
    assert abs(torque) < 1e-9 * scale
    assert abs(force) < 1e-9 * scale


@given(states, forces)
def test_florian_model_equals_thesis_model_without_friction(s, u):
    s = np.array(s)
    assert np.allclose(plant_for("florian", True).step(s, u), plant_for("thesis", True).step(s, u), rtol=1e-13,
                       atol=1e-13)


@pytest.mark.parametrize(
    "overrides, message",
    [
        ({"mass": "1"}, "unknown parameter of plant 'barto' 'mass'"),
        ({"M": "heavy"}, "bad value 'heavy' for parameter 'M' of plant 'barto': expected a number"),
        ({"M": "0"}, "must be > 0"),
        ({"mu_r": "-1"}, "must be >= 0"),
        ({"dt": "nan"}, "must be finite"),
        ({"friction": "sticky"}, "must be one of thesis, florian"),
    ],
)
def test_bad_plant_parameters_are_rejected(overrides, message):
    with pytest.raises(HarnessError, match=message.replace("(", r"\(").replace(")", r"\)")):
        Barto(**overrides)


def test_unknown_parameter_suggests_close_match():
    with pytest.raises(HarnessError, match=r"did you mean 'mu_r'"):
        Barto(mu_rr="0")
