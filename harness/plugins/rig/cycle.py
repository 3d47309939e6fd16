"""The trial cycle of section 5.3.1 on the simulated rig: the phases around the learner's.

"A trial was started with the pendulum stationary, hanging down in the middle of the track. The
pendulum was then flicked upright by a strong kick from the torque motor, which lifted the
pendulum high enough for a linear state feedback controller to catch it upright and bring it
smoothly back to the centre of the track. When the pendulum was upright, stationary and close
enough to the centre of the track, the ASE/ACE controller was applied" ... "At this point a park
program took control of the pendulum, which moved it to the centre of the rig like a critically
damped crane. With the pendulum at rest a reinforcement signal of -1 was sent to the ACE" ...
"the output of trial data to the host system for logging. Once the data was transferred, the
pendulum was flicked upright once again, and another trial started."

The phases (`PHASES`), each a run of 20 ms samples of the rig (`rig_step`, so friction, noise,
drift, quantisation and delay act throughout, and every controller sees the *measured* state):

1. ``hang``: `hang_s` with the motor off, the pendulum hanging at rest. The first trial of a run
   (and the trial after a cut-out) restarts the rig hanging at rest mid-track, (pi, 0, 0, 0):
   calibrated, as at the start of a run (section 5.3); later trials continue the rig where the
   last park left it.
2. ``kick``: an open-loop torque profile of `kick_torque`: -T for `kick_back_s` (a back-swing),
   +T for `kick_push_s`, -T for `kick_brake_s` (each rounded to whole samples). The thesis gives
   no profile; a single push cannot lift the pendulum within the 0.4 N m torque limit and the
   track, and this one (found by a search over whole-sample durations at the default constants)
   raises it to the catch from anywhere within 5 cm of the centre for rig seeds 0-2.
3. ``swing``: the motor off until the measured |theta| < `catch_theta` (the pendulum rising
   towards upright); not within `swing_timeout` s: the trial is aborted ("kick": too weak).
4. ``catch``: table E.1's linear state feedback (T = k . state, eq E.8, clipped at the torque
   limit) until the measured state is upright, still and centred — |theta| < `handover_theta`,
   |theta_dot| < `handover_theta_dot`, |x| < `handover_x`, |x_dot| < `handover_x_dot` — for
   `handover_hold` samples in a row; then control passes to the learner from that measured state
   (the rig continues: it is the rig's own last measurement, see `rig`'s module note). Aborted
   ("catch lost") when the measured |theta| exceeds `catch_lost_theta` or |x| reaches the
   software bound `x_bound` (a kick too strong), ("catch timeout") after `catch_timeout` s.
5. ``learn``: the learner's phase (the harness's trial loop: the learner's compiled kernel or
   step by step), until the measured state leaves the software bounds (a collapse).
6. ``park``: a crane controller, carriage acceleration
   a = -`park_swing` theta_dot cos(theta) - w^2 x - 2 w x_dot, w = `park_omega`, applied as
   T = a (M + I/a_p^2 + m) a_p (a_p the pulley radius): critically damped in x (a double pole at
   -w) plus a swing damper (the pendulum's energy changes at l theta_dot x'' cos(theta) in the
   carriage's frame, so this term only removes it); it runs until the pendulum and carriage are
   at rest (|theta_dot| < `rest_theta_dot`, |x_dot| < `rest_x_dot` for `rest_hold` samples) or
   `park_timeout` s. The model has no pivot friction, so the park must damp the swing itself;
   the carriage friction makes the last of the swing slow to damp (a park takes 15-30 s at the
   defaults), and a strict `rest_theta_dot` (0.1 rad/s) matters: the kick is open loop, and a
   kick that starts while the pendulum still swings (by 0.3 rad/s, say) often fails to reach the
   catch.
   The friction leaves the carriage where it stops, within a few mm of the centre at the
   defaults (the next trial's "middle of the track"). A higher `park_swing` (10 and more)
   drives the carriage into a limit cycle or the cut-out.
7. ``pause``: the logging pause, `pause_s` (the thesis gives no duration), the park controller
   holding.

An aborted catch is followed by the park and the pause, and the next trial; a cut-out (the
carriage at the working track's end, the motor off until the rig is restarted) aborts the trial
("cut-out") at once, and the next trial restarts the rig.

The learner's -1. The learner is not stepped between the collapse and the end of the park, so
its weights and eligibility traces are the same at the end of the park as at the collapse step:
delivering the collapse's reinforcement at the collapse step (as every learner's `learn` and
kernel already do, with `failed` True) is the same arithmetic as delivering it with the
pendulum at rest, and it is credited, through the traces, to the last box the learner occupied
before the collapse (the box whose action led out of bounds; section 5.3.1). A learner whose
update at a collapse read the state *after* the park would differ; no learner in the harness
does (`ase-ace` takes p = 0 at a collapse, eq 2.13, or, with `collapse_prediction=box` as in its
`rig` preset, the prediction of the box of the first sample out of bounds, section 5.3.2: both
are read at the collapse step, before the park).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from poleharness.params import Param
from poleharness.plant import LEARNER_PHASE, Postlude, Prelude
from poleharness.plugins.rig.physics import HAS_OUTPUT, LATCH, MEASURED, TABLE_E1, TRUE, rig_step

_CYCLE = "harness: the thesis gives none (section 5.3.1); "
#: The trial cycle's parameters (the rig's, `poleharness.plugins.rig.rig`; this module's note explains each).
CYCLE_PARAMS = (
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


#: The phases of a trial, in order; a row's phase is its index here.
PHASES = ("hang", "kick", "swing", "catch", LEARNER_PHASE, "park", "pause")
HANG, KICK, SWING, CATCH, LEARN, PARK, PAUSE = range(len(PHASES))
#: How a prelude ends: 0 the hand-over, else the aborted trial's reason.
ABORTS = (None, "kick: the pendulum did not rise to the catch", "catch lost: the pendulum fell or reached the bound",
          "catch timeout: not upright, still and centred in time",
          "cut-out: the carriage reached the working track's end")
#: How a park ends.
PARK_ENDS = ("rest", "timeout", "cut-out")
#: Columns of a recorded row: phase, torque, measured state (4), true state (4).
ROW = 10

# Layout of the cycle's packed vector c (`RigCycle.packed`).
(C_HANG, C_T, C_BACK, C_PUSH, C_BRAKE, C_CATCH, C_SWING_N, C_LOST, C_XB, C_CATCH_N) = range(10)
C_HO = 10                          # 4 hand-over thresholds, in the state's order
(C_HOLD, C_OMEGA, C_KE, C_MASS, C_A) = range(14, 19)
C_REST = 19                        # 2 rest thresholds (theta_dot, x_dot)
(C_REST_HOLD, C_PARK_N, C_PAUSE, C_SIZE) = range(21, 25)


@njit(cache=True)
def _row(log: np.ndarray, n: int, phase: int, u: float, m: tuple, p: np.ndarray) -> int:
    """Record one sample in `log` (if it has room); the next row's index."""
    if n < log.shape[0]:
        log[n, 0], log[n, 1] = phase, u
        for i in range(4):
            log[n, 2 + i] = m[i]
            log[n, 6 + i] = p[TRUE + i]
    return n + 1


@njit(cache=True)
def _sample(phase: int, s: tuple, u: float, p: np.ndarray, log: np.ndarray, n: int, counts: np.ndarray):
    """One sample of `phase` under torque u: (measured state, next row)."""
    m = rig_step(s, u, p)
    counts[phase] += 1
    return m, _row(log, n, phase, u, m, p)


@njit(cache=True)
def prelude(p: np.ndarray, c: np.ndarray, gains: np.ndarray, log: np.ndarray, counts: np.ndarray):
    """Hang, kick, swing and catch (see the module note): (code, measured state, rows recorded),
    code 0 the hand-over (the state is the learner's start), else an index of `ABORTS`."""
    n = 0
    if p[HAS_OUTPUT] == 0.0 or p[LATCH] != 0.0:  # a restart: hanging at rest mid-track, calibrated
        p[HAS_OUTPUT] = 0.0
        s = (math.pi, 0.0, 0.0, 0.0)
    else:
        s = (p[MEASURED], p[MEASURED + 1], p[MEASURED + 2], p[MEASURED + 3])
    for _ in range(int(c[C_HANG])):
        s, n = _sample(HANG, s, 0.0, p, log, n, counts)
    torque = c[C_T]
    back, push, brake = int(c[C_BACK]), int(c[C_PUSH]), int(c[C_BRAKE])
    for i in range(back + push + brake):
        s, n = _sample(KICK, s, torque if back <= i < back + push else -torque, p, log, n, counts)
    if p[LATCH] != 0.0:
        return 4, s, n
    for _ in range(int(c[C_SWING_N])):
        if abs(s[0]) < c[C_CATCH]:
            break
        s, n = _sample(SWING, s, 0.0, p, log, n, counts)
        if p[LATCH] != 0.0:
            return 4, s, n
    if not abs(s[0]) < c[C_CATCH]:
        return 1, s, n
    held = 0
    for _ in range(int(c[C_CATCH_N])):
        u = gains[0] * s[0] + gains[1] * s[1] + gains[2] * s[2] + gains[3] * s[3]
        s, n = _sample(CATCH, s, u, p, log, n, counts)
        if p[LATCH] != 0.0:
            return 4, s, n
        if not (abs(s[0]) <= c[C_LOST] and abs(s[2]) < c[C_XB]):
            return 2, s, n
        if (abs(s[0]) < c[C_HO] and abs(s[1]) < c[C_HO + 1] and abs(s[2]) < c[C_HO + 2]
                and abs(s[3]) < c[C_HO + 3]):
            held += 1
            if held >= c[C_HOLD]:
                return 0, s, n
        else:
            held = 0
    return 3, s, n


@njit(cache=True)
def _crane(s: tuple, c: np.ndarray) -> float:
    """The park's torque: critically damped in x plus the swing damper (module note, phase 6)."""
    w = c[C_OMEGA]
    acceleration = -c[C_KE] * s[1] * math.cos(s[0]) - w * w * s[2] - 2.0 * w * s[3]
    return acceleration * c[C_MASS] * c[C_A]


@njit(cache=True)
def postlude(p: np.ndarray, c: np.ndarray, log: np.ndarray, counts: np.ndarray):
    """Park and pause from the rig's last measurement: (index of `PARK_ENDS`, rows recorded). A
    latched cut-out ends it at once (the motor is off)."""
    n = 0
    if p[LATCH] != 0.0:
        return 2, n
    s = (p[MEASURED], p[MEASURED + 1], p[MEASURED + 2], p[MEASURED + 3])
    end, still = 1, 0
    for _ in range(int(c[C_PARK_N])):
        s, n = _sample(PARK, s, _crane(s, c), p, log, n, counts)
        if p[LATCH] != 0.0:
            return 2, n
        still = still + 1 if abs(s[1]) < c[C_REST] and abs(s[3]) < c[C_REST + 1] else 0
        if still >= c[C_REST_HOLD]:
            end = 0
            break
    for _ in range(int(c[C_PAUSE])):
        s, n = _sample(PAUSE, s, _crane(s, c), p, log, n, counts)
    return end, n


def _samples(seconds: float, dt: float) -> int:
    """A duration in whole samples (rounded)."""
    return int(round(seconds / dt))


class RigCycle:
    """The trial cycle of `rig` (`poleharness.plant.TrialCycle`): `begin` runs the phases before
    the learner's, `end` the park and pause after it, on the rig's own packed vector."""

    phases = PHASES

    def __init__(self, rig) -> None:
        self.rig = rig
        self.c = self.packed()
        self.gains = np.array(TABLE_E1, dtype=np.float64)

    def packed(self) -> np.ndarray:
        q, dt = self.rig.params, self.rig.dt
        c = np.zeros(C_SIZE)
        c[C_HANG] = _samples(q["hang_s"], dt)
        c[C_T] = q["kick_torque"]
        c[C_BACK], c[C_PUSH], c[C_BRAKE] = (_samples(q[k], dt) for k in ("kick_back_s", "kick_push_s", "kick_brake_s"))
        c[C_CATCH], c[C_SWING_N] = math.radians(q["catch_theta"]), _samples(q["swing_timeout"], dt)
        c[C_LOST], c[C_XB], c[C_CATCH_N] = (math.radians(q["catch_lost_theta"]), q["x_bound"],
                                            _samples(q["catch_timeout"], dt))
        c[C_HO:C_HO + 4] = (math.radians(q["handover_theta"]), q["handover_theta_dot"], q["handover_x"],
                            q["handover_x_dot"])
        c[C_HOLD] = q["handover_hold"]
        c[C_OMEGA], c[C_KE] = q["park_omega"], q["park_swing"]
        c[C_MASS], c[C_A] = q["M"] + q["I"] / q["a"] ** 2 + q["m"], q["a"]
        c[C_REST], c[C_REST + 1], c[C_REST_HOLD] = q["rest_theta_dot"], q["rest_x_dot"], q["rest_hold"]
        c[C_PARK_N], c[C_PAUSE] = _samples(q["park_timeout"], dt), _samples(q["pause_s"], dt)
        return c

    def _log(self, record: bool) -> np.ndarray:
        c = self.c
        rows = c[C_HANG] + c[C_BACK] + c[C_PUSH] + c[C_BRAKE] + c[C_SWING_N] + c[C_CATCH_N] + c[C_PARK_N] + c[C_PAUSE]
        return np.empty((int(rows) if record else 0, ROW))

    def begin(self, record: bool = False) -> Prelude:
        """Hang, kick, swing, catch; after an aborted catch also the park and the pause."""
        counts = np.zeros(len(PHASES), dtype=np.int64)
        log = self._log(record)
        code, state, n = prelude(self.rig.p, self.c, self.gains, log, counts)
        rows = log[:n]
        if code == 0:
            return Prelude(np.array(state, dtype=np.float64), self._counts(counts), None, rows)
        park = None
        if code != 4:
            end, m = postlude(self.rig.p, self.c, log[n:], counts)
            rows, park = log[:n + m], PARK_ENDS[end]
        return Prelude(None, self._counts(counts), ABORTS[code], rows, park)

    def end(self, record: bool = False) -> Postlude:
        """Park and pause after the learner's phase."""
        counts = np.zeros(len(PHASES), dtype=np.int64)
        log = self._log(record)
        code, n = postlude(self.rig.p, self.c, log, counts)
        return Postlude(self._counts(counts), PARK_ENDS[code], log[:n])

    @staticmethod
    def _counts(counts: np.ndarray) -> dict[str, int]:
        return {name: int(k) for name, k in zip(PHASES, counts, strict=True) if k}
