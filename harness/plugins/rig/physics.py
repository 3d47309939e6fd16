"""The simulated rig's compiled physics (appendices C and E; the module note of
`poleharness.plugins.rig.rig` explains each part): table E.1's gains, the packed parameter
layout, friction, the RK4 step with the motor's inertia, sensor noise, drift, ADC quantisation
and the control delay, `rig_step` and `rig_step_rows`. The plant (`rig`) and the trial cycle
(`cycle`) both build on it."""

from __future__ import annotations

import math

import numpy as np
from numba import njit

#: Table E.1's gains in the harness's order (theta, theta_dot, x, x_dot) and sign convention
#: (figure B.1: theta = -theta_E), T = k . state in N m.
TABLE_E1 = (-2.4, -0.21, 1.15, 0.93)
#: Table E.1 as printed, in eq E.7's order (x, x_dot, theta_E, theta_E_dot).
TABLE_E1_PRINTED = (1.15, 0.93, 2.4, 0.21)
#: The bang-bang torque of section 5.2.1, N m.
BANG_BANG = 0.08
#: The ADC's full-scale ranges per channel (+-), in the state's order (see the module note).
ADC_RANGES = (math.pi, 20.0, 0.5, 2.0)
#: The largest control delay allowed, s (five sample periods at 50 Hz).
MAX_DELAY = 0.1
#: Sinusoids of the friction profile and of each channel's drift.
FRICTION_TERMS, DRIFT_TERMS = 4, 3
#: Points of the friction table over the whole track (0.25 mm apart on the 1 m track).
FRICTION_GRID = 4001
#: Delayed commands kept: enough for MAX_DELAY at the shortest dt the parameters allow.
QUEUE = 8

# Layout of the packed vector p (constants first, then the hidden state `step_one` updates).
G, L, INV_MA, INV_M, J, DT, SUBSTEPS, TORQUE_LIMIT, CUTOUT, END_STOP = range(10)
FRICTION_ON, FRICTION_V, FRICTION_SCALE = range(10, 13)
FRICTION_TABLE = 13                               # FRICTION_GRID levels, N, evenly over the whole track
NOISE = FRICTION_TABLE + FRICTION_GRID            # 4 standard deviations
# DRIFT: 4 x DRIFT_TERMS x (amplitude, cos and sin of omega dt, sin and cos of phase)
DRIFT = NOISE + 4
ADC_ON = DRIFT + 4 * 5 * DRIFT_TERMS
ADC_LSB = ADC_ON + 1                              # 4 steps, then 4 ranges
ADC_RANGE = ADC_LSB + 4
DELAY_N, DELAY_F, SEED = ADC_RANGE + 4, ADC_RANGE + 5, ADC_RANGE + 6
HIDDEN = SEED + 1
TRUE, MEASURED, HAS_OUTPUT, CLOCK, LATCH, PENDING = (HIDDEN, HIDDEN + 4, HIDDEN + 8, HIDDEN + 9, HIDDEN + 10,
                                                     HIDDEN + 11)
DRIFT_NOW = PENDING + QUEUE                       # sin and cos of (omega t + phase) of each drift term
SIZE = DRIFT_NOW + 2 * 4 * DRIFT_TERMS

_M64 = np.uint64(0xFFFFFFFFFFFFFFFF)


@njit(cache=True)
def friction_level(x: float, p: np.ndarray) -> float:
    """The friction's size at position x, N: the profile's table interpolated linearly."""
    at = (x + p[END_STOP]) * p[FRICTION_SCALE]
    at = min(max(at, 0.0), FRICTION_GRID - 1.0)
    i = min(int(at), FRICTION_GRID - 2)
    return p[FRICTION_TABLE + i] + (at - i) * (p[FRICTION_TABLE + i + 1] - p[FRICTION_TABLE + i])


@njit(cache=True)
def friction(x: float, x_dot: float, p: np.ndarray) -> float:
    """The carriage friction force, N, opposing x_dot: `friction_level` times the smooth sign
    z / sqrt(1 + z^2), z = x_dot / friction_v (0 when friction is off)."""
    if p[FRICTION_ON] == 0.0:
        return 0.0
    z = x_dot / p[FRICTION_V]
    return friction_level(x, p) * z / math.sqrt(1.0 + z * z)


@njit(cache=True)
def accelerations(theta: float, theta_dot: float, x: float, x_dot: float, torque: float, p: np.ndarray):
    """(theta'', x'') of eqs E.1-E.2 in figure B.1's convention (theta = -theta_E), friction included."""
    s, c = math.sin(theta), math.cos(theta)
    g, length = p[G], p[L]
    x_acc = (torque * p[INV_MA] - friction(x, x_dot, p) * p[INV_M] + g * s * c - length * theta_dot * theta_dot * s) / (
        p[J] - c * c)
    return (g * s + x_acc * c) / length, x_acc


@njit(cache=True)
def _rk4(th: float, thd: float, x: float, xd: float, torque: float, h: float, p: np.ndarray):
    """One classical Runge-Kutta step of h seconds under a constant torque."""
    a1, b1 = accelerations(th, thd, x, xd, torque, p)
    th2, thd2, x2, xd2 = th + 0.5 * h * thd, thd + 0.5 * h * a1, x + 0.5 * h * xd, xd + 0.5 * h * b1
    a2, b2 = accelerations(th2, thd2, x2, xd2, torque, p)
    th3, thd3, x3, xd3 = th + 0.5 * h * thd2, thd + 0.5 * h * a2, x + 0.5 * h * xd2, xd + 0.5 * h * b2
    a3, b3 = accelerations(th3, thd3, x3, xd3, torque, p)
    th4, thd4, x4, xd4 = th + h * thd3, thd + h * a3, x + h * xd3, xd + h * b3
    a4, b4 = accelerations(th4, thd4, x4, xd4, torque, p)
    w = h / 6.0
    return (th + w * (thd + 2.0 * thd2 + 2.0 * thd3 + thd4), thd + w * (a1 + 2.0 * a2 + 2.0 * a3 + a4),
            x + w * (xd + 2.0 * xd2 + 2.0 * xd3 + xd4), xd + w * (b1 + 2.0 * b2 + 2.0 * b3 + b4))


@njit(cache=True)
def _advance(th: float, thd: float, x: float, xd: float, torque: float, span: float, p: np.ndarray):
    """Integrate `span` seconds under `torque` at the internal step (at most dt/substeps): the
    cut-out is checked before every internal step, the end stops after it."""
    if span <= 0.0:
        return th, thd, x, xd
    n = int(math.ceil(span / (p[DT] / p[SUBSTEPS]) - 1e-9))
    n = max(n, 1)
    h = span / n
    for _ in range(n):
        if abs(x) >= p[CUTOUT]:
            p[LATCH] = 1.0
        th, thd, x, xd = _rk4(th, thd, x, xd, 0.0 if p[LATCH] != 0.0 else torque, h, p)
        if abs(x) > p[END_STOP]:
            x = p[END_STOP] if x > 0.0 else -p[END_STOP]
            thd -= xd * math.cos(th) / p[L]
            xd = 0.0
    return th, thd, x, xd


@njit(cache=True)
def _mix(z):
    """splitmix64's finaliser (Steele, Lea and Flood 2014): a well-mixed 64-bit hash of z."""
    z = (z + np.uint64(0x9E3779B97F4A7C15)) & _M64
    z = ((z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)) & _M64
    z = ((z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)) & _M64
    return z ^ (z >> np.uint64(31))


@njit(cache=True)
def _uniform(z) -> float:
    """A uniform draw in (0, 1] from the top 53 bits of z."""
    return (float(z >> np.uint64(11)) + 1.0) * (1.0 / 9007199254740992.0)


@njit(cache=True)
def _noise_key(p: np.ndarray):
    """The hash of (seed, clock, bit patterns of the true state) that keys a sample's noise."""
    bits = p.view(np.uint64)
    z = _mix(np.uint64(int(p[SEED])))
    z = _mix(z ^ np.uint64(int(p[CLOCK])))
    for i in range(4):
        z = _mix(z ^ bits[TRUE + i])
    return z


@njit(cache=True)
def _measure(p: np.ndarray):
    """The measured state after a step: true state + drift + noise, quantised by the ADC. Each
    drift term a (sin(omega t + phase) - sin(phase)) advances by one rotation of omega dt a step."""
    key = _noise_key(p)
    gauss = np.empty(4)
    for pair in range(2):
        u1 = _uniform(_mix(key ^ np.uint64(2 * pair + 1)))
        u2 = _uniform(_mix(key ^ np.uint64(2 * pair + 2)))
        radius = math.sqrt(-2.0 * math.log(u1))
        gauss[2 * pair] = radius * math.cos(2.0 * math.pi * u2)
        gauss[2 * pair + 1] = radius * math.sin(2.0 * math.pi * u2)
    out = np.empty(4)
    for i in range(4):
        v = p[TRUE + i] + p[NOISE + i] * gauss[i]
        for j in range(DRIFT_TERMS):
            term = DRIFT_TERMS * i + j
            base, now = DRIFT + 5 * term, DRIFT_NOW + 2 * term
            sin, cos = p[now], p[now + 1]
            p[now] = sin * p[base + 1] + cos * p[base + 2]
            p[now + 1] = cos * p[base + 1] - sin * p[base + 2]
            v += p[base] * (p[now] - p[base + 3])
        if i == 0 and not -math.pi < v <= math.pi:  # the potentiometer turns a whole turn: (-pi, pi]
            v -= 2.0 * math.pi * math.ceil((v - math.pi) / (2.0 * math.pi))
        if p[ADC_ON] != 0.0 and v == v:  # (a NaN stays NaN: a collapse)
            lsb, top = p[ADC_LSB + i], p[ADC_RANGE + i]
            v = min(max(v, -top), top)
            v = lsb * np.floor(abs(v) / lsb + 0.5) * (1.0 if v >= 0.0 else -1.0)
        out[i] = v
    return out


@njit(cache=True)
def rig_step(s: tuple, u: float, p: np.ndarray) -> tuple:
    """One 20 ms sample period of the rig under torque command `u` (N m): the next *measured*
    state. Continues the rig when `s` is the last measurement returned, else restarts it at `s`
    (see the module note); updates the hidden state in the tail of `p`."""
    theta, theta_dot, x, x_dot = s
    if (p[HAS_OUTPUT] != 0.0 and theta == p[MEASURED] and theta_dot == p[MEASURED + 1] and x == p[MEASURED + 2]
            and x_dot == p[MEASURED + 3]):
        theta, theta_dot, x, x_dot = p[TRUE], p[TRUE + 1], p[TRUE + 2], p[TRUE + 3]
    else:  # a restart at s: calibrated, cut-out reset, motor off before
        p[CLOCK] = 0.0
        p[LATCH] = 0.0
        for i in range(QUEUE):
            p[PENDING + i] = 0.0
        for term in range(4 * DRIFT_TERMS):
            p[DRIFT_NOW + 2 * term], p[DRIFT_NOW + 2 * term + 1] = p[DRIFT + 5 * term + 3], p[DRIFT + 5 * term + 4]
    limit = p[TORQUE_LIMIT]
    if u > limit:
        u = limit
    elif u < -limit:
        u = -limit
    n = int(p[DELAY_N])
    f = p[DELAY_F]
    dt = p[DT]
    # command u_k is applied from t_k + n dt + f: in [t_k, t_k + f) u_{k-n-1} acts, then u_{k-n}
    first = p[PENDING + n]
    second = u if n == 0 else p[PENDING + n - 1]
    theta, theta_dot, x, x_dot = _advance(theta, theta_dot, x, x_dot, first, f, p)
    theta, theta_dot, x, x_dot = _advance(theta, theta_dot, x, x_dot, second, dt - f, p)
    for i in range(QUEUE - 1, 0, -1):
        p[PENDING + i] = p[PENDING + i - 1]
    p[PENDING] = u
    p[CLOCK] += 1.0
    p[TRUE], p[TRUE + 1], p[TRUE + 2], p[TRUE + 3] = theta, theta_dot, x, x_dot
    m = _measure(p)
    p[MEASURED], p[MEASURED + 1], p[MEASURED + 2], p[MEASURED + 3] = m[0], m[1], m[2], m[3]
    p[HAS_OUTPUT] = 1.0
    return m[0], m[1], m[2], m[3]


@njit(cache=True)
def rig_step_rows(states: np.ndarray, u: np.ndarray, p: np.ndarray, out: np.ndarray) -> None:
    """`rig_step` of every row in turn (sequential: each row is a restart at that row's state)."""
    for i in range(states.shape[0]):
        out[i, 0], out[i, 1], out[i, 2], out[i, 3] = rig_step(
            (states[i, 0], states[i, 1], states[i, 2], states[i, 3]), u[i], p)

#: The largest rig seed (`rig_seed`; the link draws one below it from the run's seed).
SEED_HIGH = 2**31 - 1
