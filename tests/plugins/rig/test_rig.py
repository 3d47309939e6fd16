"""The simulated rig of chapter 5: eqs E.1-E.2 against an independent transcription, mirror
symmetry, the linearisation of eqs E.3-E.4 against a finite-difference Jacobian, table E.1's
eigenvalues, the 10-minute hold with every imperfection on, the largest holding control delay, and
each imperfection doing what its parameter says."""

from __future__ import annotations

import math

import numpy as np
import pytest

from poleharness.budget import Budget
from poleharness.engine.run import execute
from poleharness.engine.setup import RunSpec
from poleharness.errors import HarnessError
from poleharness.plugins.rig.physics import (
    BANG_BANG,
    FRICTION_ON,
    TABLE_E1,
    TABLE_E1_PRINTED,
    accelerations,
    friction_level,
)
from poleharness.plugins.rig.rig import Rig

#: The map from eq E.7's state (x, x_dot, theta_E, theta_E_dot) to the harness's (theta, theta_dot,
#: x, x_dot), theta = -theta_E (an orthogonal matrix: its inverse is its transpose).
E_TO_HARNESS = np.array([[0.0, 0.0, -1.0, 0.0], [0.0, 0.0, 0.0, -1.0], [1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0]])

def linearised(rig: Rig, printed: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """(A, B) of the rig linearised at upright rest, x' = A x + B T, in the harness's order
    (theta, theta_dot, x, x_dot) and convention: eqs E.3-E.4 rearranged (eq E.5 with its slip
    corrected; `printed=True` gives eq E.5's input column as printed, for the record)."""
    q = rig.params
    g, length, m, a, J = q["g"], q["l"], q["m"], q["a"], rig.J
    # eq E.5's coordinates (x, x_dot, theta_E, theta_E_dot)
    A = np.array([[0.0, 1.0, 0.0, 0.0], [0.0, 0.0, -g / (J - 1.0), 0.0], [0.0, 0.0, 0.0, 1.0],
                  [0.0, 0.0, g * J / (length * (J - 1.0)), 0.0]])
    B = np.array([0.0, 1.0 / (m * a * (J - 1.0)), 0.0, (1.0 if printed else -1.0) / (length * m * a * (J - 1.0))])
    P = E_TO_HARNESS
    return P @ A @ P.T, P @ B

def closed_loop_eigenvalues(rig: Rig, gains=TABLE_E1, printed: bool = False) -> np.ndarray:
    """Eigenvalues of A + B k (eq E.9) for state feedback T = k . state in the harness's coordinates."""
    A, B = linearised(rig, printed)
    return np.linalg.eigvals(A + np.outer(B, np.asarray(gains, dtype=np.float64)))


def friction_profile(rig: Rig, x: np.ndarray) -> np.ndarray:
    """The size of the rig's friction at each position, N (0 where friction is off)."""
    on = rig.p[FRICTION_ON] != 0.0
    return np.array([friction_level(float(v), rig.p) if on else 0.0 for v in np.atleast_1d(x)])


#: Every imperfection off except the symmetric ones (quantisation, delay).
SYMMETRIC = {"friction_max": 0.0, "noise_theta": 0.0, "noise_theta_dot": 0.0, "noise_x": 0.0, "noise_x_dot": 0.0,
             "drift_theta": 0.0, "drift_theta_dot": 0.0, "drift_x": 0.0, "drift_x_dot": 0.0}
TEN_MINUTES = 30_000  # steps of 20 ms


def e_derivative(e: np.ndarray, T: float, q) -> np.ndarray:
    """Eqs E.1-E.2 transcribed as printed, in figure E.1's coordinates (x, x_dot, theta_E,
    theta_E_dot), solved as the linear system they are in (theta_E'', x'')."""
    x, xd, th, thd = e
    J = q["M"] / q["m"] + q["I"] / (q["m"] * q["a"] ** 2) + 1.0
    length, g = q["l"], q["g"]
    # E.1: l theta'' + cos(theta) x'' = g sin(theta); E.2: l cos(theta) theta'' + J x'' = T/(m a) + l theta'^2 sin
    # (l, here `length`: pivot to the pendulum's centre of mass)
    lhs = np.array([[length, math.cos(th)], [length * math.cos(th), J]])
    rhs = np.array([g * math.sin(th), T / (q["m"] * q["a"]) + length * thd ** 2 * math.sin(th)])
    thdd, xdd = np.linalg.solve(lhs, rhs)
    return np.array([xd, xdd, thd, thdd])


def e_sample(state: np.ndarray, T: float, q, substeps: int = 10) -> np.ndarray:
    """One 20 ms sample of the transcription by RK4 at dt/substeps, from and to harness coordinates."""
    e = E_TO_HARNESS.T @ np.asarray(state, dtype=np.float64)
    h = q["dt"] / substeps
    for _ in range(substeps):
        k1 = e_derivative(e, T, q)
        k2 = e_derivative(e + 0.5 * h * k1, T, q)
        k3 = e_derivative(e + 0.5 * h * k2, T, q)
        k4 = e_derivative(e + h * k3, T, q)
        e = e + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
    return E_TO_HARNESS @ e


def test_ideal_rig_equals_an_independent_transcription_of_eqs_e1_e2():
    rig = Rig(ideal=True)
    rng = np.random.default_rng(13)
    for _ in range(200):
        state = np.array([rng.uniform(-math.pi, math.pi), rng.uniform(-8, 8), rng.uniform(-0.3, 0.3),
                          rng.uniform(-1, 1)])
        T = float(rng.uniform(-0.4, 0.4))
        e = E_TO_HARNESS.T @ state
        deriv = E_TO_HARNESS @ e_derivative(e, T, rig.params)
        theta_acc, x_acc = accelerations(*state, T, rig.p)
        assert np.allclose([theta_acc, x_acc], [deriv[1], deriv[3]], rtol=1e-12, atol=1e-12)
        measured = rig.step(state, T)
        assert np.allclose(rig.true_state(), e_sample(state, T, rig.params), rtol=0.0, atol=1e-12)
        turn = rig.true_state()  # the pendulum's potentiometer reads the angle within one turn, (-pi, pi]
        turn[0] = math.atan2(math.sin(turn[0]), math.cos(turn[0]))
        assert np.allclose(measured, turn, rtol=0.0, atol=1e-12)
    assert np.array_equal(rig.step(np.zeros(4), 0.0), np.zeros(4))  # upright at rest is an equilibrium


def test_figure_b1_convention_a_positive_torque_raises_theta_and_pushes_towards_plus_x():
    rig = Rig(ideal=True)
    after = rig.step(np.zeros(4), 0.08)
    assert after[1] > 0 and after[3] > 0  # theta_dot and x_dot, as barto's U
    tilted = rig.step(np.array([0.1, 0.0, 0.0, 0.0]), 0.0)
    assert tilted[1] > 0  # theta > 0 falls further (leans towards -x, figure B.1)


def _mirror_runs(rig_a: Rig, rig_b: Rig, steps: int = 300):
    s, m = (0.05, -0.3, 0.02, 0.1), (-0.05, 0.3, -0.02, -0.1)
    k = np.array(TABLE_E1)
    a, b = [], []
    for _ in range(steps):
        s = Rig.step_one(s, float(k @ np.array(s)) + 0.3 * math.sin(s[0] * 40), rig_a.p)
        m = Rig.step_one(m, float(k @ np.array(m)) + 0.3 * math.sin(m[0] * 40), rig_b.p)
        a.append(s)
        b.append(m)
    return np.array(a), np.array(b)


def test_mirror_symmetry_without_friction_noise_and_drift():
    """x -> -x, theta -> -theta, T -> -T maps trajectories onto trajectories (quantisation, delay,
    the torque limit and the nonlinear terms all included); friction along the track breaks it."""
    a, b = _mirror_runs(Rig(**SYMMETRIC), Rig(**SYMMETRIC))
    assert np.array_equal(a, -b)
    assert np.abs(a).max() > 0.01  # it moved
    rubbed, free = _mirror_runs(Rig(**{**SYMMETRIC, "friction_max": 3.0}), Rig(**{**SYMMETRIC, "friction_max": 3.0}))
    assert not np.allclose(rubbed, -free, atol=1e-6)


def test_linearisation_of_e3_e4_is_the_finite_difference_jacobian_at_upright():
    rig = Rig(ideal=True)
    A, B = linearised(rig)

    def f(state, T):
        th, thd, x, xd = state
        tacc, xacc = accelerations(th, thd, x, xd, T, rig.p)
        return np.array([thd, tacc, xd, xacc])

    h = 1e-6
    jac = np.column_stack([(f(h * e, 0.0) - f(-h * e, 0.0)) / (2 * h) for e in np.eye(4)])
    jac_t = (f(np.zeros(4), h) - f(np.zeros(4), -h)) / (2 * h)
    assert np.allclose(jac, A, rtol=1e-7, atol=1e-6)
    assert np.allclose(jac_t, B, rtol=1e-7, atol=1e-6)
    # eq E.5 as printed differs only in the sign of theta_E'''s input entry (the slip the docstring notes)
    A_printed, B_printed = linearised(rig, printed=True)
    assert np.array_equal(A_printed, A)
    assert np.array_equal(B_printed[[0, 2, 3]], B[[0, 2, 3]]) and B_printed[1] == -B[1] != 0.0


def test_table_e1_gains_place_every_eigenvalue_in_the_left_half_plane():
    rig = Rig()
    # the gains of table E.1 mapped into the harness's coordinates: T = k_E . e = (k_E P^T) . state
    assert np.allclose(np.array(TABLE_E1_PRINTED) @ E_TO_HARNESS.T, TABLE_E1)
    eig = closed_loop_eigenvalues(rig)
    print("table E.1 closed-loop eigenvalues:", np.round(np.sort_complex(eig), 3))
    assert np.all(eig.real < 0)
    assert np.allclose(np.sort(eig.real), [-20.489, -20.489, -2.875, -2.444], atol=1e-3)
    printed = closed_loop_eigenvalues(rig, printed=True)
    print("with eq E.5's printed input column:", np.round(np.sort_complex(printed), 3))
    assert np.any(printed.real > 0)


def hold(registry, steps: int = TEN_MINUTES, start: str = "upright", **plant_params) -> dict:
    """A run of table E.1's linear feedback (the `linear` learner, its torque clipped at the
    rig's limit) on the rig: one trial of at most `steps` samples."""
    gains = dict(zip(("k_theta", "k_theta_dot", "k_x", "k_x_dot"), TABLE_E1, strict=True))
    spec = RunSpec(plant="rig", learner="linear", budget=Budget(max_trials=1, max_steps=steps), seed=0, start=start,
                   plant_params=plant_params, learner_params=gains)
    return execute(spec, registry, ["test"])


def held(document: dict) -> bool:
    return document["stop_reason"] == "success"


def test_table_e1_holds_the_nonlinear_rig_with_every_imperfection_on_for_ten_minutes(registry):
    doc = hold(registry)
    assert doc["plant"]["params"]["ideal"] is False and doc["plant"]["params"]["delay"] == 0.002
    assert held(doc) and doc["trials"][0]["steps"] == TEN_MINUTES and doc["trials"][0]["seconds"] == 600.0
    assert held(hold(registry, start="random"))
    for seed in (1, 2):
        assert held(hold(registry, rig_seed=seed))
    bang = dict(zip(("k_theta", "k_theta_dot", "k_x", "k_x_dot"), TABLE_E1, strict=True), bang=BANG_BANG)
    spec = RunSpec(plant="rig", learner="linear", budget=Budget(max_trials=1, max_steps=500), start="upright",
                   learner_params=bang)
    assert execute(spec, registry, ["test"])["trials"][0]["steps"] > 1  # the bang-bang form runs (section 5.2.1)


def largest_holding_delay(registry, low: float, high: float, resolution: float = 0.0005) -> float:
    """Bisection for the largest control delay at which table E.1 still holds the rig 10 minutes
    (every other imperfection at its default), given that `low` holds and `high` does not."""
    while high - low > resolution:
        mid = 0.5 * (low + high)
        low, high = (mid, high) if held(hold(registry, delay=mid)) else (low, mid)
    return low


def test_largest_control_delay_at_which_table_e1_still_holds(registry):
    assert held(hold(registry, delay=0.0))
    assert not held(hold(registry, delay=0.03))
    one_period = held(hold(registry, delay=0.02))
    largest = largest_holding_delay(registry, 0.002, 0.03)
    print(f"largest holding delay {largest * 1000:.1f} ms; a full period (20 ms) "
          f"{'holds' if one_period else 'does not hold'} for 10 minutes")
    assert 0.005 < largest < 0.03
    assert held(hold(registry, delay=largest))


# --- the imperfections, each doing what its parameter says ------------------------------------


def _run(rig: Rig, steps: int, start=(0.0, 0.0, 0.0, 0.0), torque=None):
    """Measured and true states of `steps` samples under table E.1, or a fixed torque, or
    `torque(i)` at sample i."""
    k = np.array(TABLE_E1)
    s = tuple(start)
    measured, true = [], []
    for i in range(steps):
        u = float(k @ np.array(s)) if torque is None else (torque(i) if callable(torque) else torque)
        s = Rig.step_one(s, u, rig.p)
        measured.append(s)
        true.append(rig.true_state())
    return np.array(measured), np.array(true)


def test_the_learner_sees_measured_states_noise_at_its_level_on_the_adc_grid():
    rig = Rig(drift_theta=0.0, drift_theta_dot=0.0, drift_x=0.0, drift_x_dot=0.0)
    measured, true = _run(rig, 3000)
    error = measured - true
    lsb = 2 * np.array([math.pi, 20.0, 0.5, 2.0]) / 2 ** 12
    noise = np.array([0.002, 0.02, 0.0005, 0.005])
    assert np.allclose(error.std(axis=0), np.sqrt(noise ** 2 + lsb ** 2 / 12), rtol=0.1)
    assert np.allclose(np.round(measured / lsb), measured / lsb, atol=1e-9)  # on the 12-bit grid
    again, _ = _run(Rig(drift_theta=0.0, drift_theta_dot=0.0, drift_x=0.0, drift_x_dot=0.0), 3000)
    assert np.array_equal(measured, again)  # the rig's randomness is a function of its seed and history
    other, _ = _run(Rig(drift_theta=0.0, drift_theta_dot=0.0, drift_x=0.0, drift_x_dot=0.0, rig_seed=1), 3000)
    assert not np.array_equal(measured, other)
    exact, true = _run(Rig(ideal=True), 50, start=(0.05, 0.0, 0.0, 0.0))
    assert np.array_equal(exact, true)


def test_drift_starts_calibrated_and_grows_slowly():
    rig = Rig(**{k: 0.0 for k in ("noise_theta", "noise_theta_dot", "noise_x", "noise_x_dot")}, adc_bits=0,
              friction_max=0.0, drift_period=60.0)
    measured, true = _run(rig, 6000, torque=0.0)  # hanging still would be dull: upright at rest is an equilibrium
    drift = measured - true
    assert np.all(np.abs(drift[0]) < np.array([0.003, 0.01, 0.002, 0.002]) * 0.01)  # calibrated at the restart
    assert np.all(np.abs(drift).max(axis=0) > np.array([0.003, 0.01, 0.002, 0.002]) * 0.2)
    assert np.all(np.abs(drift).max(axis=0) <= np.array([0.003, 0.01, 0.002, 0.002]) + 1e-15)
    assert np.all(np.abs(np.diff(drift, axis=0)).max(axis=0) < np.array([0.003, 0.01, 0.002, 0.002]) * 0.01)


def test_friction_lies_between_one_and_three_newtons_and_varies_smoothly_along_the_track():
    rig = Rig()
    x = np.linspace(-0.5, 0.5, 2001)
    force = friction_profile(rig, x)
    assert force.min() >= 1.0 and force.max() <= 3.0
    assert force.min() < 1.05 and force.max() > 2.95
    assert np.abs(np.diff(force)).max() < 0.05  # smooth: under 0.05 N per 0.5 mm
    assert not np.allclose(friction_profile(Rig(rig_seed=1), x), force)
    assert np.all(friction_profile(Rig(friction_max=0.0), x) == 0.0)
    # a pull under the friction (0.016 N m is 1 N at the pulley, against 3 N) only creeps, at the
    # velocity where 3 z / sqrt(1 + z^2) = 1, z = v / friction_v; without friction it accelerates at 1 N / 1.0125 kg
    rubbing = Rig(**{**SYMMETRIC, "friction_min": 3.0, "friction_max": 3.0}, adc_bits=0, delay=0.0)
    _, true = _run(rubbing, 50, start=(math.pi, 0.0, 0.0, 0.0), torque=0.016)
    assert true[-1, 3] == pytest.approx(0.01 / math.sqrt(8), rel=0.05)
    _, free = _run(Rig(**SYMMETRIC, adc_bits=0, delay=0.0), 50, start=(math.pi, 0.0, 0.0, 0.0), torque=0.016)
    assert free[-1, 3] > 0.5


def test_control_delay_holds_the_previous_command_for_the_delay():
    """With delay d, a torque step commanded at a sample acts only from d later: the carriage's
    velocity after one period is that of (dt - d) of torque (motor inertia included)."""
    for delay in (0.0, 0.005, 0.02, 0.03):
        rig = Rig(**SYMMETRIC, adc_bits=0, delay=delay)
        measured, _ = _run(rig, 2, start=(math.pi, 0.0, 0.0, 0.0), torque=0.08)  # hanging: tiny coupling
        acceleration = 0.08 / 0.016 / (0.7 + 80e-6 / 0.016 ** 2)  # hanging, the bob starts still: M + I/a^2
        on = [max(0.0, t - delay) for t in (0.02, 0.04)]
        assert measured[:, 3] == pytest.approx([acceleration * t for t in on], rel=0.02, abs=1e-9)


def test_cut_out_switches_the_motor_off_at_the_working_track_ends_and_end_stops_hold():
    start = (math.pi, 0.0, 0.35, 0.0)
    _, true = _run(Rig(ideal=True), 200, start, torque=0.4)
    assert 0.45 < true[:, 2].max() <= 0.5  # it reached the end stop, and no further
    cut = int(np.argmax(true[:, 2] >= 0.4)) + 1  # the first sample after the cut-out
    assert 0 < cut < 50
    # once cut out the motor is off: commanding the other way changes nothing
    _, reversed_ = _run(Rig(ideal=True), 200, start, torque=lambda i: 0.4 if i < cut else -0.4)
    assert np.array_equal(reversed_, true)
    _, uncut = _run(Rig(ideal=True, track=1.0), 200, start, torque=lambda i: 0.4 if i < cut else -0.4)
    assert not np.array_equal(uncut, true)


@pytest.mark.parametrize(("params", "message"), [
    ({"friction_min": 2.0, "friction_max": 1.0}, "plant 'rig': friction_min=2 exceeds friction_max=1"),
    ({"track": 1.2}, "plant 'rig': the working track (1.2 m) is longer than the whole track (1 m)"),
    ({"delay": 0.1, "dt": 0.01}, "plant 'rig': delay=0.1 s is more than 7 sample periods of dt=0.01 s"),
    ({"substeps": 1}, "plant 'rig': substeps=1 is too few for friction_max=3 N at friction_v=0.01 m/s (RK4 would be "
                      "unstable: use substeps >= 3)"),
])
def test_inconsistent_parameters_are_one_line_errors(params, message):
    with pytest.raises(HarnessError, match="^" + message.replace("(", r"\(").replace(")", r"\)") + "$"):
        Rig(**params)
