"""Learner `ase-ace`: Barto, Sutton and Anderson's (1983) Associative Search Element and Adaptive
Critic Element over a boxes decoder (section 2.3, eqs 2.11-2.18, table 2.1).

With x the decoder's one-hot occupancy vector (the box b(t) holding the state, or no box):

- ASE action (eqs 2.11-2.12): y(t) = f(sum_i w_i x_i + noise(t)) = f(w_b + sigma z), z ~ N(0, 1),
  f(s) = +1 if s >= 0 else -1; the force is y * `force` (10 N).
- ACE prediction (eq 2.13): p(t) = sum_i v_i x_i = v_b, taken as 0 at a collapse (section 2.3.4:
  "the prediction p(t) was zero"), and in no box.
- Internal reinforcement (eq 2.16): r_hat = r + gamma p(t) - p(t - 1), with r = -1 at a collapse
  and 0 otherwise.
- Every weight, every step: w_i += alpha r_hat e_i (eq 2.17), v_i += beta r_hat x_bar_i (eq 2.14).
- Traces: e_i = delta e_i + (1 - delta) y x_i (eq 2.18), x_bar_i = lambda x_bar_i + (1 - lambda) x_i
  (eq 2.15), both convex combinations, so e_i stays in [-1, 1] and x_bar_i in [0, 1].

Update order, that of Barto et al.'s published code (one step of the trial loop):

1. `act`: decode the state to box b; y from eqs 2.11-2.12; add the current step's term of eqs 2.18
   and 2.15 to the occupied box's traces, e_b += (1 - delta) y and x_bar_b += (1 - lambda);
   remember p(t - 1) = v_b.
2. the plant steps.
3. `learn`: decode the new state; p(t) = v of its box (0 at a collapse); r_hat (eq 2.16); update
   all w and v (eqs 2.17, 2.14) with the traces that already hold the action just taken; then
   the decay half of eqs 2.18 and 2.15, e_i *= delta and x_bar_i *= lambda, or after a collapse
   reset the traces to zero.

So the trace eq 2.17 multiplies is eq 2.18's e evaluated after the increment of step 1: the
increment (1 - delta) y x of the action taken and the decay delta e of the older ones, split
across the step; r_hat judges the transition that action caused. p(t - 1) is re-read after the
previous update (as in the code), not the p(t) that update used.

Choices where the thesis is silent or differs from Barto et al.'s code, all parameters:

- Barto et al.'s code codes the action as y in {0, 1} and increments e by (1 - delta)(y - 0.5),
  i.e. +-0.05; the thesis writes y = +-1 (eq 2.12) and this follows the thesis, so e moves by
  +-0.1, which doubles the effective alpha relative to the code. (The code also draws the action
  from a logistic of w_b rather than thresholding Gaussian noise; this follows the thesis and
  Barto et al.'s paper, sigma = `noise`.)
- The thesis resets only the ASE traces after a collapse; the code resets both.
  `reset_ace_traces` (true by default, as the code) chooses; false leaves x_bar decaying.
- Initial ASE weights: `initial_weights=zeros` (the code), or `random`: w_i ~ N(0,
  `initial_sd`^2) drawn from the run's generator before any noise. The ACE weights start at 0.
- A state in no box (outside a bounded decoder) is learned as a collapse (r = -1, p = 0, traces
  reset) even when the plant is still in bounds; acting there is eq 2.11 with x = 0, y =
  f(noise). With `barto162` on the `barto` plant the bounds coincide, so this never happens.

Weights persist across the trials of a run (they are the learning); the traces reset as above.
Exploration noise is a stream of N(0, 1) draws taken from the run's generator in blocks of
`NOISE_BLOCK`, one per step, consumed identically by `act` and the compiled trial kernel, so a
run is a pure function of its seed.

Flops per step, with n = n_boxes and E_j the edges of state variable j (poleharness.budget table):
decoding, at most 2 bound comparisons and one per edge for each variable, sum_j (2 + E_j);
eqs 2.11-2.12, sigma z, + w_b, the threshold: 3; the force y * 10 N: 1; the trace increments
(1 - delta) y + e_b and x_bar_b + (1 - lambda): 3 (the 1 - delta and 1 - lambda are constants
computed once); eq 2.16: 3; alpha r_hat and beta r_hat: 2; per box w_i += (alpha r_hat) e_i,
v_i += (beta r_hat) x_bar_i (2 each), the two decays (1 each) and their flush to zero below the
smallest normal double (1 each; `TINY`: delta times the smallest subnormals rounds back to
itself, so a trace would never reach 0 and every later step would do subnormal arithmetic,
several times slower): 8 n. Total 8 n + 12 + sum_j (2 + E_j) (`step_flops`); the sums of eqs 2.11 and 2.13 are lookups (x is
one-hot). A collapse step zeroes the traces instead of decaying them and is charged the same,
so every step costs the same and the kernel's steps * flops_per_step is exact. `act` charges the
whole step, before it changes anything, so a flop budget stops both paths at the same step.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from poleharness import hookimpl
from poleharness.decoder import Decoder, find_box
from poleharness.learner import TrialKernel
from poleharness.params import Param
from poleharness.preset import THESIS
from poleharness.plant import SimulatedPlant, outside
from poleharness.plugins.learners.boxes import BOXES_PARAMS, BoxesLearner

#: N(0, 1) exploration draws taken from the run's generator at a time.
NOISE_BLOCK = 16384

# Indices of the packed constant vector `AseAce.k` the compiled functions read.
FORCE, SIGMA, ALPHA, BETA, GAMMA, DELTA, LAMBDA, ONE_MINUS_DELTA, ONE_MINUS_LAMBDA, RESET_ACE = range(10)


#: Traces smaller than the smallest normal double are set to 0 (module docstring).
TINY = float(np.finfo(np.float64).tiny)


def step_flops(decoder: Decoder) -> int:
    """Flops of one step with `decoder` (module docstring): 8 n + 12 + sum_j (2 + E_j)."""
    return 8 * decoder.n_boxes + 12 + sum(2 + len(edges) for edges in decoder.edges)


@njit(cache=True)
def act_step(box: int, z: float, w: np.ndarray, v: np.ndarray, e: np.ndarray, xbar: np.ndarray, k: np.ndarray):
    """Step 1 of the update order: (y, p(t - 1)). Eqs 2.11-2.12 give y = f(w_b + sigma z) (z a
    N(0, 1) draw), then the occupied box's traces take the current step's term of eqs 2.18 and
    2.15. In no box (box = -1) x = 0: y = f(sigma z), no trace changes, p = 0."""
    s = k[SIGMA] * z
    if box >= 0:
        s += w[box]
    y = 1.0 if s >= 0.0 else -1.0
    if box < 0:
        return y, 0.0
    e[box] += k[ONE_MINUS_DELTA] * y
    xbar[box] += k[ONE_MINUS_LAMBDA]
    return y, v[box]


@njit(cache=True)
def learn_step(p_prev: float, box: int, collapsed: bool, r: float, w: np.ndarray, v: np.ndarray, e: np.ndarray,
               xbar: np.ndarray, k: np.ndarray) -> None:
    """Step 3 of the update order: r_hat = r + gamma p(t) - p(t - 1) (eq 2.16) with p(t) = v_box
    (eq 2.13), 0 at a collapse; all w (eq 2.17) and v (eq 2.14); then the traces decay (the
    delta and lambda halves of eqs 2.18 and 2.15) or, after a collapse, reset."""
    p = 0.0 if collapsed else v[box]
    r_hat = r + k[GAMMA] * p - p_prev
    a = k[ALPHA] * r_hat
    b = k[BETA] * r_hat
    if not collapsed:
        delta, lam = k[DELTA], k[LAMBDA]
        for i in range(w.shape[0]):
            w[i] += a * e[i]
            v[i] += b * xbar[i]
            e[i] *= delta
            if abs(e[i]) < TINY:
                e[i] = 0.0
            xbar[i] *= lam
            if xbar[i] < TINY:
                xbar[i] = 0.0
    elif k[RESET_ACE] != 0.0:
        for i in range(w.shape[0]):
            w[i] += a * e[i]
            v[i] += b * xbar[i]
            e[i] = 0.0
            xbar[i] = 0.0
    else:
        lam = k[LAMBDA]
        for i in range(w.shape[0]):
            w[i] += a * e[i]
            v[i] += b * xbar[i]
            e[i] = 0.0
            xbar[i] *= lam
            if xbar[i] < TINY:
                xbar[i] = 0.0


@njit  # not cached: numba's cache cannot key on the `step_one` function argument
def ase_ace_trial(step_one, p, bounds, edges, offsets, strides, low, high, w, v, e, xbar, k, noise, cursor, state,
                  max_steps):
    """Steps of one trial from `state` until a collapse, `max_steps` steps, or the end of the noise
    block: (steps, collapsed, state, cursor), `cursor` the next unused draw of `noise`."""
    box = find_box(state, edges, offsets, strides, low, high)
    steps = 0
    while steps < max_steps and cursor < noise.shape[0]:
        y, p_prev = act_step(box, noise[cursor], w, v, e, xbar, k)
        cursor += 1
        state = step_one(state, y * k[FORCE], p)
        steps += 1
        failed = outside(state, bounds)
        box = find_box(state, edges, offsets, strides, low, high)
        collapsed = failed or box < 0
        learn_step(p_prev, box, collapsed, -1.0 if collapsed else 0.0, w, v, e, xbar, k)
        if failed:
            return steps, True, state, cursor
    return steps, False, state, cursor


class AseAce(BoxesLearner):
    """Barto et al.'s ASE/ACE actor-critic over a boxes decoder (eqs 2.11-2.18, table 2.1)."""

    name = "ase-ace"
    #: thesis: section 2.3.4 resets only the ASE traces after a collapse.
    presets = {THESIS: {"reset_ace_traces": False}}
    description = __doc__
    parameters = BOXES_PARAMS + (
        Param("delta", 0.9, "ASE trace decay delta, eq 2.18 (table 2.1)", low=0.0, high=1.0, high_open=True,
              source="thesis: table 2.1"),
        Param("alpha", 1000.0, "ASE learning rate alpha, eq 2.17 (table 2.1)", low=0.0, low_open=True,
              source="thesis: table 2.1"),
        Param("lambda", 0.8, "ACE trace decay lambda, eq 2.15 (table 2.1)", low=0.0, high=1.0, high_open=True,
              source="thesis: table 2.1"),
        Param("gamma", 0.95, "ACE discount gamma, eqs 2.14 and 2.16 (table 2.1)", low=0.0, high=1.0,
              source="thesis: table 2.1"),
        Param("beta", 0.5, "ACE learning rate beta, eq 2.14 (table 2.1)", low=0.0, low_open=True,
              source="thesis: table 2.1"),
        Param("noise", 0.01, "standard deviation of the Gaussian exploration noise, eq 2.11", low=0.0,
              source="authors: Barto et al. 1983 (sigma = 0.01, as the CODECHECK translation of their paper has it; "
                     "eq 2.11 asks only for 'small variance')"),
        Param("reset_ace_traces", True, "also reset the ACE traces x_bar after a collapse (Barto et al.'s code; "
              "the thesis resets only the ASE traces)", kind=bool,
              source="authors: Barto et al.'s published code (the thesis, section 2.3.4, resets only the ASE traces)"),
        Param("initial_weights", "zeros", "initial ASE weights: zeros, or random N(0, initial_sd^2)", kind=str,
              choices=("zeros", "random"), source="authors: Barto et al.'s published code (all zeros)"),
        Param("initial_sd", 0.01, "standard deviation of random initial ASE weights", low=0.0,
              source="harness: used only with initial_weights=random, which neither the thesis nor the code uses"),
    )

    def __init__(self, plant, rng, flops, registry=None, **overrides) -> None:
        super().__init__(plant, rng, flops, registry, **overrides)
        q = self.params
        n = self.n_boxes
        if q["initial_weights"] == "random":
            self.w = self.rng.normal(0.0, q["initial_sd"], n)
        else:
            self.w = np.zeros(n)
        self.v = np.zeros(n)
        self.e = np.zeros(n)
        self.xbar = np.zeros(n)
        self.k = np.array([q["force"], q["noise"], q["alpha"], q["beta"], q["gamma"], q["delta"], q["lambda"],
                           1.0 - q["delta"], 1.0 - q["lambda"], float(q["reset_ace_traces"])])
        self.flops_per_step = step_flops(self.decoder)
        self._noise = np.empty(0)
        self._cursor = 0
        self._p_prev = 0.0

    def _refill(self) -> None:
        """A new block of N(0, 1) draws once the current one is used up."""
        if self._cursor == self._noise.shape[0]:
            self._noise = self.rng.standard_normal(NOISE_BLOCK)
            self._cursor = 0

    def act(self, state: np.ndarray) -> float:
        self.flops.charge(self.flops_per_step)
        self._refill()
        z = self._noise[self._cursor]
        self._cursor += 1
        y, self._p_prev = act_step(self.box(state), z, self.w, self.v, self.e, self.xbar, self.k)
        return y * self.k[FORCE]

    def learn(self, reward: float, next_state: np.ndarray, failed: bool) -> None:
        box = self.box(next_state)
        collapsed = failed or box < 0
        learn_step(self._p_prev, box, collapsed, -1.0 if collapsed else reward, self.w, self.v, self.e, self.xbar,
                   self.k)

    def trial_kernel(self, plant: SimulatedPlant) -> TrialKernel:
        step_one, p, bounds = type(plant).step_one, plant.p, plant.bounds
        arrays = self.decoder.arrays

        def run(state: np.ndarray, max_steps: int) -> tuple[int, bool]:
            s, done = tuple(float(x) for x in state), 0
            while True:
                self._refill()
                steps, collapsed, s, self._cursor = ase_ace_trial(
                    step_one, p, bounds, *arrays, self.w, self.v, self.e, self.xbar, self.k, self._noise,
                    self._cursor, s, max_steps - done)
                done += steps
                if collapsed or done == max_steps:
                    return done, collapsed

        return TrialKernel(run, self.flops_per_step)


@hookimpl
def register_learners(register) -> None:
    register(AseAce)
