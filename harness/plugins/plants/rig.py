"""The simulated rig of chapter 5: the Cambridge pendulum of appendices C and E, with what makes a
rig a rig (friction along the track, sensor noise and drift, ADC quantisation, control delay).

Dynamics (appendix E, eqs E.1-E.2, "ignoring friction", plus the carriage friction of appendix C):
a point-mass pendulum (section B.3: "the real pendulum ... is best modelled as having point mass
at its end") on a carriage pulled by wires from a torque motor of shaft inertia I and pulley
radius a, driven by the motor torque T in N m:

    l theta_E'' = g sin theta_E - x'' cos theta_E                                  (E.1)
    J x'' = T/(m a) - F_f/m - l theta_E'' cos theta_E + l theta_E'^2 sin theta_E    (E.2)
    J = M/m + I/(m a^2) + 1                                                         (E.6)

where F_f is the carriage friction (zero in the thesis's equations). Figure E.1 draws theta the
other way from figure B.1: in E.1 a positive x'' *lowers* theta_E''. The harness keeps figure
B.1's convention for every plant (theta > 0 leans the pendulum towards -x, a positive input raises
theta''), so the state here is (theta, theta_dot, x, x_dot) with theta = -theta_E and x, T as in
figure E.1 (a positive torque pulls the carriage towards +x). Substituting E.1 into E.2:

    x'' = (T/(m a) - F_f/m + g s c - l theta'^2 s) / (J - c^2),  theta'' = (g s + x'' c) / l

with s = sin theta, c = cos theta (`accelerations`). Within each 20 ms sample period (50 Hz,
section 5.2.1) the continuous dynamics are integrated by classical Runge-Kutta (RK4) at the finer
internal step dt/`substeps` (2 ms by default), the torque held constant between commands.

Linearisation (`linearised`), from eqs E.3-E.4 (l theta_E'' = g theta_E - x'' and
J x'' = T/(m a) - l theta_E''): x'' = (-g theta_E + T/(m a)) / (J - 1) and
theta_E'' = g J theta_E / (l (J - 1)) - T / (l m a (J - 1)). Slip of the printed eq E.5: its input
column gives +1/(l m a (J-1)) for theta_E''; E.3-E.4 give **-1/(l m a (J-1))** (a torque that
accelerates the carriage towards +x swings the pendulum back). With the derived sign, table E.1's
gains (T = k.x, eq E.8) put every eigenvalue of A + B k in the left half-plane
(about -20.5 +- 19.3j, -2.88, -2.44 at the table C.1 constants); with the printed sign the closed
loop would be unstable (eigenvalues about 168.9 and 4.2). In the harness's coordinates the gains
are k_theta = -2.4 N m/rad, k_theta_dot = -0.21 N m s/rad, k_x = 1.15 N m/m, k_x_dot = 0.93 N m s/m
(`TABLE_E1`).

The rig's limits: software bounds |x| < 0.3 m and |theta| < 12 degrees on the *measured* state
(section 5.3.1; 0.6 m of the 0.80 m working track, appendix C); a hardware cut-out at the ends of
the working track (|x| >= 0.4 m) that switches the motor off until the rig is restarted (appendix
C: "once the cut-out was activated, the rig was beyond the control of the transputer"); end stops
at the ends of the 1 m track (section 5.1), where the carriage stops dead (its velocity is lost and
the pendulum takes the matching impulse, theta' -= x' cos(theta) / l). The motor torque saturates
at +-`torque_limit` = |k_a| k_m V_dac = 0.4 N m: the thesis gives no DAC range, so a +-10 V DAC
through table C.1's amplifier (k_a = -0.5 A/V) and motor (k_m = 0.08 N m/A) is assumed; the
linear controllers' torque is clipped there, and the bang-bang torque of section 5.2.1 (0.08 N m,
`BANG_BANG`) is well inside it.

Imperfections (each a parameter, each switchable off; `ideal=true` turns them all off). The thesis
gives the friction range and names the others without numbers, so the levels are this harness's
plausible choices, documented with each parameter:

- carriage friction: a Coulomb force of 1-3 N (appendix C: "the force required to move the
  carriage along the track at constant low velocity ranged between 1 and 3 N") that varies
  smoothly along the track: a seeded sum of four sinusoids in x (wavelengths 1, 1/2, 1/3 and 1/4
  of the 1 m track, amplitudes ~1/k) rescaled to [friction_min, friction_max] over the track and
  tabulated every 0.25 mm; its sign is the smooth z / sqrt(1 + z^2), z = x_dot / friction_v, a
  Coulomb law that RK4 integrates stably while dt/substeps * friction_max / (friction_v (M + I/a^2))
  stays under 2.5 (checked);
- sensor noise: Gaussian, independent per channel and sample;
- sensor drift: slow offsets, each a seeded sum of three sinusoids with periods around
  `drift_period`, zero at the restart (the calibration at the start of a run, section 5.3);
- ADC quantisation: `adc_bits` over the ranges +-pi rad, +-20 rad/s, +-0.5 m, +-2 m/s (the
  pendulum potentiometer covers a whole turn for the hanging start; the tachometers the swing-up);
  a measurement outside a range reads the range's end. The potentiometer reads the angle within
  one turn, (-pi, pi], whatever the ADC (a pendulum that has turned over reads as where it is;
  the true state keeps the turns);
- control delay: the torque computed from the sample taken at t_k is applied from t_k + `delay`;
  until then the previous command acts. The default, 2 ms, stands for the decoding and the ASE's
  output, which came before the learning that filled the rest of the 20 ms period (sections 5.2.3
  and 5.3.1); `delay=0.02` is the full period of section 5.2.3's test, and up to 0.1 s is allowed.

What the learner sees: `step_one` returns the *measured* state (true state + drift + noise,
quantised); the bounds are checked on it, as the transputer did.

How `step_one` stays a function of its inputs (so runs are pure functions of their seed and
parameters) while carrying the rig's hidden state: the true state, the last measurement, the time
since the restart, the cut-out latch and the queue of delayed commands live in the tail of the
parameter vector `p` (`HIDDEN`), which `step_one` updates. A call whose state is exactly the last
measurement it returned continues the rig's evolution; any other state *restarts* the rig there:
that state is taken as the true state, the clock and the drift start at zero (calibration), the
cut-out is reset and no earlier command is pending (the motor was off). So a compiled trial kernel,
which feeds each returned state back, runs one continuous rig, and a step from any other state (a
trial's start, a batch row, a conformance check) is the same pure function of that state whatever
came before. Randomness is counter-based, with no generator state: the noise of a sample is a
splitmix64 hash of (`rig_seed`, the time since the restart, the bit patterns of the true state),
turned into Gaussians by Box-Muller; the friction profile and the drift's sinusoids are drawn once
from `numpy.random.default_rng(rig_seed)`. Two identical histories measure identically, as a
deterministic simulator must; any difference in the true state changes the noise that follows.
`true_state()` reads the rig's true state after the last step.

The trial cycle (section 5.3.1; `rig_cycle`): the start `cycle`, the rig's default, runs every
trial as hanging at rest, a kick, table E.1's catch, the learner from the hand-over, a park and a
logging pause, on this same packed vector (so the rig runs on, continuously, through a whole
run); its parameters are the rig's (`hang_s` ... `pause_s`). The starts `upright` and `random`
start the learner there directly, as before.
"""

from __future__ import annotations

import math
from types import MappingProxyType

import numpy as np
from numba import njit

from poleharness import hookimpl
from poleharness.errors import HarnessError
from poleharness.params import Param
from poleharness.plant import CycleStart, SimulatedPlant, Start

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
DRIFT = NOISE + 4                                 # 4 x DRIFT_TERMS x (amplitude, cos, sin of omega dt, sin, cos of phase)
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
    g, l = p[G], p[L]
    x_acc = (torque * p[INV_MA] - friction(x, x_dot, p) * p[INV_M] + g * s * c - l * theta_dot * theta_dot * s) / (
        p[J] - c * c)
    return (g * s + x_acc * c) / l, x_acc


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


_STARTS = MappingProxyType({
    "cycle": CycleStart("cycle", "the trial cycle of section 5.3.1 (the default): hanging at rest mid-track, a kick, "
                        "table E.1's catch, the learner from the hand-over, a park and a pause (rig_cycle)",
                        (math.pi, 0.0, 0.0, 0.0)),
    "upright": Start("upright", "a caught start: upright, still and centred, as the catch hands over to the "
                     "learner (section 5.3.1)", (0.0, 0.0, 0.0, 0.0)),
    "random": Start("random", "each variable from U(-0.05, 0.05), seeded (as Gymnasium)"),
})

_SEED_HIGH = 2**31 - 1
#: The sensors' channels: (name, unit, the largest noise or drift allowed).
_CHANNELS = (("theta", "rad", 1.0), ("theta_dot", "rad/s", 10.0), ("x", "m", 1.0), ("x_dot", "m/s", 10.0))


def _sensor_params(kind: str, what: str, defaults: tuple[float, ...], source: str) -> tuple[Param, ...]:
    """One parameter per sensor channel, `{kind}_{channel}` (0 turns it off on that channel)."""
    return tuple(Param(f"{kind}_{name}", default, f"{what} on {name}, {unit}", low=0.0, high=high,
                       source=source + f"{default:g} {unit} on {name}")
                 for (name, unit, high), default in zip(_CHANNELS, defaults))


_CYCLE = "harness: the thesis gives none (section 5.3.1); "
#: The trial cycle's parameters (`poleharness.plugins.plants.rig_cycle`, whose note explains each).
_CYCLE_PARAMS = (
    Param("hang_s", 0.2, "cycle: time hanging at rest, motor off, before the kick, s", low=0.0, high=60.0,
          source=_CYCLE + "'started with the pendulum stationary, hanging down'"),
    Param("kick_torque", 0.4, "cycle: the kick's torque, N m (at most the torque limit acts)", low=0.0, high=10.0,
          source=_CYCLE + "'a strong kick from the torque motor': the torque limit"),
    Param("kick_back_s", 0.06, "cycle: the kick's back-swing, -kick_torque for this long, s", low=0.0, high=2.0,
          source=_CYCLE + "a profile found by a search over whole samples at the default constants"),
    Param("kick_push_s", 0.16, "cycle: the kick's push, +kick_torque for this long, s", low=0.0, high=2.0,
          source=_CYCLE + "a profile found by a search over whole samples at the default constants"),
    Param("kick_brake_s", 0.14, "cycle: the kick's brake, -kick_torque for this long, s", low=0.0, high=2.0,
          source=_CYCLE + "a profile found by a search over whole samples at the default constants"),
    Param("swing_timeout", 1.0, "cycle: the pendulum must rise to the catch within this, s (else aborted)",
          low=0.02, high=60.0, source=_CYCLE + "a pendulum's swing takes about 0.7 s"),
    Param("catch_theta", 30.0, "cycle: table E.1's feedback catches the pendulum within this of upright, degrees",
          low=0.0, low_open=True, high=90.0, source=_CYCLE + "where table E.1's feedback catches the kicked pendulum"),
    Param("catch_lost_theta", 45.0, "cycle: the catch is lost (aborted) beyond this, degrees", low=0.0, low_open=True,
          high=180.0, source=_CYCLE + "half-way to horizontal"),
    Param("catch_timeout", 10.0, "cycle: the catch must hand over within this, s (else aborted)", low=0.02,
          high=600.0, source=_CYCLE + "the catch settles in 1-2 s"),
    Param("handover_theta", 2.0, "cycle: hand-over when |theta| is below this (upright), degrees", low=0.0,
          low_open=True, high=90.0, source=_CYCLE + "'upright, stationary and close enough to the centre'"),
    Param("handover_theta_dot", 0.5, "cycle: ... and |theta_dot| below this (still), rad/s", low=0.0, low_open=True,
          high=20.0, source=_CYCLE + "'upright, stationary and close enough to the centre'"),
    Param("handover_x", 0.05, "cycle: ... and |x| below this (centred), m", low=0.0, low_open=True, high=1.0,
          source=_CYCLE + "'upright, stationary and close enough to the centre'"),
    Param("handover_x_dot", 0.1, "cycle: ... and |x_dot| below this (still), m/s", low=0.0, low_open=True, high=10.0,
          source=_CYCLE + "'upright, stationary and close enough to the centre'"),
    Param("handover_hold", 5, "cycle: ... for this many samples in a row", kind=int, low=1, high=10_000,
          source=_CYCLE + "0.1 s, so noise alone does not hand over"),
    Param("park_omega", 4.0, "cycle: the park's carriage servo, a double pole at -park_omega, rad/s", low=0.0,
          low_open=True, high=100.0, source=_CYCLE + "'like a critically damped crane'; 4 rad/s stays within the "
                                                     "working track after a fall"),
    Param("park_swing", 2.0, "cycle: the park's swing damper, carriage acceleration per unit of theta_dot cos(theta), "
          "m/s^2 per rad/s", low=0.0, high=100.0, source=_CYCLE + "the pendulum has no pivot friction in the model"),
    Param("rest_theta_dot", 0.1, "cycle: at rest when |theta_dot| is below this, rad/s", low=0.0, low_open=True,
          high=20.0, source=_CYCLE + "'with the pendulum at rest'"),
    Param("rest_x_dot", 0.01, "cycle: ... and |x_dot| below this, m/s", low=0.0, low_open=True, high=10.0,
          source=_CYCLE + "'with the pendulum at rest'"),
    Param("rest_hold", 10, "cycle: ... for this many samples in a row", kind=int, low=1, high=10_000,
          source=_CYCLE + "0.2 s"),
    Param("park_timeout", 60.0, "cycle: the park ends after this even if not at rest, s", low=0.02, high=3600.0,
          source=_CYCLE + "parks take 15-30 s at the defaults"),
    Param("pause_s", 1.0, "cycle: the logging pause after the park, s", low=0.0, high=600.0,
          source=_CYCLE + "'the output of trial data to the host system for logging' took at least a sample"),
)


class Rig(SimulatedPlant):
    """The chapter-5 rig (appendices C and E): eqs E.1-E.2 with motor inertia, torque input in N m,
    friction, sensor noise, drift, ADC quantisation and control delay (see the module note)."""

    name = "rig"
    description = __doc__
    state_names = ("theta", "theta_dot", "x", "x_dot")
    starts = _STARTS
    step_one = rig_step
    step_rows = rig_step_rows
    parameters = (
        Param("g", 9.81, "gravity, m/s^2", low=0.0, low_open=True, high=100.0,
              source="thesis: table B.3 (appendix E's g, given no value there)"),
        Param("l", 0.125, "pivot to pendulum centre of mass, m (a point mass, section B.3)", low=0.0, low_open=True,
              high=10.0, source="thesis: table C.1"),
        Param("a", 0.016, "pulley radius, m", low=0.0, low_open=True, high=1.0, source="thesis: table C.1"),
        Param("m", 0.230, "pendulum mass, kg", low=0.0, low_open=True, high=100.0, source="thesis: table C.1"),
        Param("M", 0.700, "trolley mass, kg", low=0.0, low_open=True, high=1000.0, source="thesis: table C.1"),
        Param("I", 80e-6, "motor shaft's moment of inertia, kg m^2 (the I/(m a^2) of eq E.6)", low=0.0, high=1.0,
              source="thesis: table C.1"),
        Param("k_m", 0.080, "torque motor constant, N m/A (sets the torque limit)", low=0.0, low_open=True,
              high=100.0, source="thesis: table C.1"),
        Param("k_a", -0.50, "amplifier constant, A/V (sets the torque limit; its sign is the board's)", low=-100.0,
              high=100.0, source="thesis: table C.1"),
        Param("dac_volts", 10.0, "DAC full scale, +-V: the torque saturates at |k_a| k_m dac_volts (0.4 N m)",
              low=0.0, low_open=True, high=1000.0,
              source="harness: the thesis gives no DAC range; +-10 V is the common full scale (appendix C)"),
        Param("track", 0.80, "working track length, m: the hardware cut-out at +-track/2", low=0.0, low_open=True,
              high=100.0, source="thesis: table C.1"),
        Param("track_total", 1.0, "whole track length, m: end stops at +-track_total/2", low=0.0, low_open=True,
              high=100.0, source="thesis: section 5.1 ('a track 1 m in length')"),
        Param("x_bound", 0.3, "software bound on |x| (measured), m", low=0.0, low_open=True, high=100.0,
              source="thesis: section 5.3.1"),
        Param("theta_bound", 12.0, "software bound on |theta| (measured), degrees", low=0.0, low_open=True,
              high=180.0, source="thesis: section 5.3.1"),
        Param("dt", 0.02, "sample period, s (50 Hz)", low=0.001, high=0.1, source="thesis: section 5.2.1"),
        Param("substeps", 10, "RK4 steps per sample period (2 ms at 50 Hz)", kind=int, low=1, high=1000,
              source="harness: 2 ms keeps RK4 stable on the friction's slope (rate ~300/s, h*rate 0.6) and "
                     "resolves the closed loop's ~30 rad/s to ~1e-8 per step"),
        Param("ideal", False, "turn every imperfection below off (eqs E.1-E.2 exactly)", kind=bool,
              source="harness: a switch for tests and the linearisation of appendix E"),
        Param("friction_min", 1.0, "smallest carriage friction along the track, N", low=0.0, high=100.0,
              source="thesis: appendix C ('ranged between 1 and 3 N')"),
        Param("friction_max", 3.0, "largest carriage friction along the track, N (0 turns friction off)", low=0.0,
              high=100.0, source="thesis: appendix C ('ranged between 1 and 3 N')"),
        Param("friction_v", 0.01, "velocity scale of the friction's smooth sign z/sqrt(1+z^2), z = x_dot/friction_v, "
              "m/s", low=1e-4, high=10.0,
              source="harness: a smooth Coulomb law; 0.01 m/s gives 97% of the force at 4 cm/s (appendix C's 'constant low velocity')"),
        *_sensor_params("noise", "sensor noise, standard deviation", (0.002, 0.02, 0.0005, 0.005),
                        "harness: the thesis gives none (section 5.3: the sensors 'were not of high quality'); "),
        *_sensor_params("drift", "sensor drift, amplitude (calibrated to 0 at the start)", (0.003, 0.01, 0.002, 0.002),
                        "harness: the thesis names drift without a size (section 5.3); "),
        Param("drift_period", 600.0, "typical period of the drift, s (each sinusoid 0.5-2 times it)", low=1.0,
              high=1e7, source="harness: slow against a trial, within the 84-minute run of section 5.4"),
        Param("adc_bits", 12, "ADC word length, bits (0 turns quantisation off)", kind=int, low=0, high=32,
              source="harness: the thesis gives no word length (section 5.1's four ADCs); 12 bits was usual"),
        Param("delay", 0.002, "control delay from sample to torque, s (0.02 = a full period)", low=0.0,
              high=MAX_DELAY, source="harness: the decoding and ASE output before the learning within the "
                                     "period (sections 5.2.3 and 5.3.1); the thesis gives no time"),
        *_CYCLE_PARAMS,
        Param("rig_seed", 0, "seed of the friction profile, the drift's sinusoids and the sensor noise", kind=int,
              low=0, high=_SEED_HIGH, source="harness: a rig is one machine; its imperfections are seeded"),
    )

    def __init__(self, **overrides: object) -> None:
        super().__init__(**overrides)
        q = self.params
        theta = math.radians(q["theta_bound"])
        self.bounds = np.array([[-theta, theta], [-np.inf, np.inf], [-q["x_bound"], q["x_bound"]],
                                [-np.inf, np.inf]])

    @property
    def J(self) -> float:
        """J = M/m + I/(m a^2) + 1 (eq E.6)."""
        q = self.params
        return q["M"] / q["m"] + q["I"] / (q["m"] * q["a"] ** 2) + 1.0

    @property
    def torque_limit(self) -> float:
        q = self.params
        return abs(q["k_a"]) * q["k_m"] * q["dac_volts"]

    def packed(self) -> np.ndarray:
        q = self.params
        if q["friction_max"] > 0.0 and q["friction_min"] > q["friction_max"]:
            raise HarnessError(f"plant {self.name!r}: friction_min={q['friction_min']:g} exceeds "
                               f"friction_max={q['friction_max']:g}")
        if q["track"] > q["track_total"]:
            raise HarnessError(f"plant {self.name!r}: the working track ({q['track']:g} m) is longer than the "
                               f"whole track ({q['track_total']:g} m)")
        delay = 0.0 if q["ideal"] else q["delay"]
        n = int(math.floor(delay / q["dt"] + 1e-9))
        if n > QUEUE - 1:
            raise HarnessError(f"plant {self.name!r}: delay={q['delay']:g} s is more than {QUEUE - 1} sample periods "
                               f"of dt={q['dt']:g} s")
        ideal = q["ideal"]
        stiffness = q["dt"] / q["substeps"] * q["friction_max"] / (q["friction_v"] * (q["M"] + q["I"] / q["a"] ** 2))
        if not ideal and stiffness > 2.5:
            raise HarnessError(f"plant {self.name!r}: substeps={q['substeps']} is too few for friction_max="
                               f"{q['friction_max']:g} N at friction_v={q['friction_v']:g} m/s (RK4 would be unstable: "
                               f"use substeps >= {math.ceil(q['substeps'] * stiffness / 2.5)})")
        p = np.zeros(SIZE)
        p[G], p[L], p[INV_MA], p[INV_M], p[J] = q["g"], q["l"], 1.0 / (q["m"] * q["a"]), 1.0 / q["m"], self.J
        p[DT], p[SUBSTEPS], p[TORQUE_LIMIT] = q["dt"], q["substeps"], self.torque_limit
        p[CUTOUT], p[END_STOP] = q["track"] / 2.0, q["track_total"] / 2.0
        rng = np.random.default_rng(q["rig_seed"])
        half = q["track_total"] / 2.0
        k = np.arange(1, FRICTION_TERMS + 1)
        wavenumbers = k * math.pi / half  # wavelengths 1, 1/2, 1/3, 1/4 of the whole track
        amplitudes = rng.standard_normal(FRICTION_TERMS) / k
        phases = rng.uniform(0.0, 2.0 * math.pi, FRICTION_TERMS)
        grid = np.linspace(-half, half, FRICTION_GRID)
        profile = (amplitudes[:, None] * np.sin(wavenumbers[:, None] * grid + phases[:, None])).sum(axis=0)
        profile = (profile - profile.min()) / (profile.max() - profile.min())
        p[FRICTION_ON] = 0.0 if ideal or q["friction_max"] == 0.0 else 1.0
        p[FRICTION_V], p[FRICTION_SCALE] = q["friction_v"], (FRICTION_GRID - 1) / q["track_total"]
        p[FRICTION_TABLE:FRICTION_TABLE + FRICTION_GRID] = q["friction_min"] + (q["friction_max"] - q["friction_min"]) * profile
        noise, drift = ([q[f"{kind}_{name}"] for name, _, _ in _CHANNELS] for kind in ("noise", "drift"))
        p[NOISE:NOISE + 4] = 0.0 if ideal else noise
        for i in range(4):
            weights = rng.uniform(0.5, 1.0, DRIFT_TERMS)
            periods = q["drift_period"] * rng.uniform(0.5, 2.0, DRIFT_TERMS)
            drift_phases = rng.uniform(0.0, 2.0 * math.pi, DRIFT_TERMS)
            # sum of weights * (sin(w t + phi) - sin phi) stays within +-2 sum(weights): scaled to +-amplitude
            scale = 0.0 if ideal else drift[i] / (2.0 * weights.sum())
            for j in range(DRIFT_TERMS):
                step, phase = 2.0 * math.pi / periods[j] * q["dt"], drift_phases[j]
                base = DRIFT + 5 * (DRIFT_TERMS * i + j)
                p[base:base + 5] = scale * weights[j], math.cos(step), math.sin(step), math.sin(phase), math.cos(phase)
        bits = 0 if ideal else q["adc_bits"]
        p[ADC_ON] = 1.0 if bits > 0 else 0.0
        p[ADC_RANGE:ADC_RANGE + 4] = ADC_RANGES
        p[ADC_LSB:ADC_LSB + 4] = [2.0 * r / 2.0 ** max(bits, 1) for r in ADC_RANGES]
        p[DELAY_N], p[DELAY_F] = n, max(delay - n * q["dt"], 0.0)
        p[SEED] = q["rig_seed"]
        return p

    def trial_cycle(self):
        """The trial cycle of section 5.3.1 (`rig_cycle.RigCycle`), the `cycle` start's."""
        from poleharness.plugins.plants.rig_cycle import RigCycle

        return RigCycle(self)

    def true_state(self) -> np.ndarray:
        """The rig's true state after the last step (the measured one is what `step_one` returned)."""
        return self.p[TRUE:TRUE + 4].copy()

    def friction_profile(self, x: np.ndarray) -> np.ndarray:
        """The size of the friction at each position, N (0 where friction is off)."""
        on = self.p[FRICTION_ON] != 0.0
        return np.array([friction_level(float(v), self.p) if on else 0.0 for v in np.atleast_1d(x)])


def linearised(rig: Rig, printed: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """(A, B) of the rig linearised at upright rest, x' = A x + B T, in the harness's order
    (theta, theta_dot, x, x_dot) and convention: eqs E.3-E.4 rearranged (eq E.5 with its slip
    corrected; `printed=True` gives eq E.5's input column as printed, for the record)."""
    q = rig.params
    g, l, m, a, J = q["g"], q["l"], q["m"], q["a"], rig.J
    # eq E.5's coordinates (x, x_dot, theta_E, theta_E_dot)
    A = np.array([[0.0, 1.0, 0.0, 0.0], [0.0, 0.0, -g / (J - 1.0), 0.0], [0.0, 0.0, 0.0, 1.0],
                  [0.0, 0.0, g * J / (l * (J - 1.0)), 0.0]])
    B = np.array([0.0, 1.0 / (m * a * (J - 1.0)), 0.0, (1.0 if printed else -1.0) / (l * m * a * (J - 1.0))])
    P = E_TO_HARNESS
    return P @ A @ P.T, P @ B


#: The map from eq E.7's state (x, x_dot, theta_E, theta_E_dot) to the harness's (theta, theta_dot,
#: x, x_dot), theta = -theta_E (an orthogonal matrix: its inverse is its transpose).
E_TO_HARNESS = np.array([[0.0, 0.0, -1.0, 0.0], [0.0, 0.0, 0.0, -1.0], [1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0]])


def closed_loop_eigenvalues(rig: Rig, gains=TABLE_E1, printed: bool = False) -> np.ndarray:
    """Eigenvalues of A + B k (eq E.9) for state feedback T = k . state in the harness's coordinates."""
    A, B = linearised(rig, printed)
    return np.linalg.eigvals(A + np.outer(B, np.asarray(gains, dtype=np.float64)))


@hookimpl
def register_plants(register) -> None:
    register(Rig)
