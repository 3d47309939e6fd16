"""Learner `ice-ase`: an associative search element over the raw state (a linear unit, no boxes).

The ASE of Barto et al. 1983 (thesis eqs 2.11, 2.12, 2.17, 2.18) with the decoder replaced by the
state itself: y = f(w . s + sigma z), z ~ N(0, 1), f(v) = +1 if v >= 0 else -1, the force y *
`force`; the trace e = delta e + (1 - delta) y s, then w += alpha r e, with the reinforcement r = -1
at a collapse and 0 otherwise; the trace resets after a collapse. The weights persist across the
trials of a run.

Two paths with the same arithmetic: `act`/`learn`, driven step by step (any plant, live ones
included), and `trial_kernel`, a compiled loop over a simulated plant's `step_one`. Both take the
exploration noise from the run's generator in blocks of `NOISE_BLOCK` draws, one per step, so a
run is the same whichever path runs it.

Flops per step (poleharness.budget's table), all charged by `act` before it changes anything, so a
flop budget stops both paths at the same step: w . s (2*4 - 1 = 7), sigma z and its sum (2), the
threshold (1), the force (1); (1 - delta) y (1), the trace 3 per variable (12), alpha r (1), the
weight update a*x + y (8): 33.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from poleharness.budget import axpy, dot
from poleharness.learner import OnlineLearner, TrialKernel
from poleharness.params import Param
from poleharness.plant import SimulatedPlant, outside

NOISE_BLOCK = 4096
N_STATE = 4
#: Flops of one step (module docstring).
STEP_FLOPS = dot(N_STATE) + 2 + 1 + 1 + 1 + 3 * N_STATE + 1 + axpy(N_STATE)
# Indices of the constant vector k.
SIGMA, ALPHA, DELTA, FORCE = range(4)


@njit(cache=True)
def choose(w: np.ndarray, state, z: float, k: np.ndarray) -> float:
    """y = f(w . s + sigma z) (eqs 2.11-2.12 over the raw state)."""
    v = k[SIGMA] * z
    for i in range(w.shape[0]):
        v += w[i] * state[i]
    return 1.0 if v >= 0.0 else -1.0


@njit(cache=True)
def update(w: np.ndarray, e: np.ndarray, state, y: float, r: float, failed: bool, k: np.ndarray) -> None:
    """e = delta e + (1 - delta) y s (eq 2.18), w += alpha r e (eq 2.17); e = 0 after a collapse."""
    c = (1.0 - k[DELTA]) * y
    a = k[ALPHA] * r
    for i in range(w.shape[0]):
        e[i] = k[DELTA] * e[i] + c * state[i]
        w[i] += a * e[i]
        if failed:
            e[i] = 0.0


@njit  # not cached: it takes the plant's step_one as an argument
def ase_trial(step_one, p, bounds, w, e, k, noise, cursor, state, max_steps):
    """Steps of one trial until a collapse, `max_steps`, or the end of the noise block:
    (steps, collapsed, state, cursor)."""
    steps = 0
    while steps < max_steps and cursor < noise.shape[0]:
        y = choose(w, state, noise[cursor], k)
        cursor += 1
        after = step_one(state, y * k[FORCE], p)
        steps += 1
        failed = outside(after, bounds)
        update(w, e, state, y, -1.0 if failed else 0.0, failed, k)
        state = after
        if failed:
            return steps, True, state, cursor
    return steps, False, state, cursor


class IceAse(OnlineLearner):
    """An ASE over the raw state: a linear unit with Gaussian exploration (eqs 2.11-2.18, no boxes)."""

    name = "ice-ase"
    description = "An associative search element over the raw state: a linear unit with exploration noise"
    default_start = "random"
    parameters = (
        Param("alpha", 50.0, "learning rate alpha (eq 2.17)", low=0.0, low_open=True,
              source="harness: this example's choice (table 2.1's 1000 is for 162 boxes)"),
        Param("delta", 0.9, "trace decay delta (eq 2.18)", low=0.0, high=1.0, high_open=True,
              source="thesis: table 2.1"),
        Param("noise", 0.01, "standard deviation sigma of the exploration noise (eq 2.11)", low=0.0,
              source="harness: eq 2.11 asks only for small variance"),
        Param("force", 10.0, "magnitude of the bang-bang force, N", low=0.0, low_open=True,
              source="authors: Barto et al. 1983"),
    )

    def __init__(self, plant, rng, flops, registry=None, **overrides) -> None:
        super().__init__(plant, rng, flops, registry, **overrides)
        q = self.params
        self.k = np.array([q["noise"], q["alpha"], q["delta"], q["force"]])
        self.w = np.zeros(N_STATE)
        self.e = np.zeros(N_STATE)
        self._noise = np.empty(0)
        self._cursor = 0
        self._acted: tuple[np.ndarray, float] | None = None

    def _refill(self) -> None:
        if self._cursor == self._noise.shape[0]:
            self._noise = self.rng.standard_normal(NOISE_BLOCK)  # the run's seeded generator, never np.random
            self._cursor = 0

    def act(self, state: np.ndarray) -> float:
        self.flops.charge(STEP_FLOPS)
        self._refill()
        y = choose(self.w, state, self._noise[self._cursor], self.k)
        self._cursor += 1
        self._acted = (np.array(state, dtype=np.float64), y)
        return y * self.k[FORCE]

    def learn(self, reward: float, next_state: np.ndarray, failed: bool) -> None:
        state, y = self._acted
        update(self.w, self.e, state, y, -1.0 if failed else reward, failed, self.k)

    def trial_kernel(self, plant: SimulatedPlant) -> TrialKernel:
        step_one, p, bounds = type(plant).step_one, plant.p, plant.bounds

        def run(state: np.ndarray, max_steps: int) -> tuple[int, bool]:
            s, done = tuple(float(v) for v in state), 0
            while True:
                self._refill()
                steps, collapsed, s, self._cursor = ase_trial(
                    step_one, p, bounds, self.w, self.e, self.k, self._noise, self._cursor, s, max_steps - done)
                done += steps
                if collapsed or done == max_steps:
                    return done, collapsed

        return TrialKernel(run, STEP_FLOPS)
