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

The rig's options (chapter 5; all off by default, on in preset `rig`):

- `update_queue` (section 5.2.3): the weight update and trace decay run over a circular queue of
  the last `update_queue` boxes visited instead of over every box (the transputer could process
  only ~350 boxes a sample period; the rig used 200). `act` enters the occupied box at the
  queue's head, overwriting the oldest entry, so a box visited k times in the last 200 samples
  is in the queue k times, and one pass through the queue updates it k times: w_b += alpha r_hat
  e_b, e_b *= delta, then again with the decayed trace, and the same for v_b and x_bar_b ("the
  trace would decay faster, [but] the reinforcement would be applied more often"). Boxes not in
  the queue are neither updated nor decayed: a box leaves it with a trace at most
  (1 - delta) delta^200 ~ 1e-10 (x_bar: ~1e-20), kept until the box is visited again. The queue
  is not emptied between trials; a collapse still resets the traces of every box. 0 (the
  default) updates every box, as Barto et al. and section 2.3 do.
- `collapse_prediction` (section 5.3.2): at a collapse Barto et al. take p(t) = 0, "no box that
  corresponded to the state of a collapsed pendulum"; the rig's decoders cover the whole state
  space and their boxes do not align with the out-of-bounds boundary, and the thesis "changed
  [the learning scheme] to treat the reinforcement signal more generally": the collapsed state
  is decoded like any other and p(t) = v of its box, so r_hat = -1 + gamma v_b(t) - p(t - 1) and a
  box straddling the boundary sees r = 0 from its in-bounds states and r = -1 from its
  out-of-bounds ones ("a box in state space might experience different values of external
  reinforcement over time"). `box` does that; `zero` (the default) is Barto et al.'s. A state
  in no box (a bounded decoder) has p = 0 either way. The state learned from at a collapse is the
  one `learn` is given, the plant's first sample out of bounds (the rig's trial cycle learns its
  -1 at that step too, before the park: `poleharness.plugins.rig.cycle`).
- `stop_learning_after` (figure 5.3: learning stopped after 200 collapses): once the learner has
  learned from that many collapses (steps with `failed`, the plant's collapses that end trials),
  no weight, trace or queue entry changes again; the ASE goes on acting with its weights. 0 never
  stops. From then on a step costs only the decoding and eqs 2.11-2.12 and the force (below).
  `learn=false` holds the initial policy fixed from the start: with `initial_weights=prefill` and
  no noise, section 5.2.2's pre-filled test of a partitioning.
- `initial_weights=random` (section 5.3: "the ASE was initialised with random weights, the ACE
  ... with zero weights"): w_i ~ N(0, `initial_sd`^2), v = 0; `initial_weights=prefill` (section
  5.2.2): w_b = +-`prefill_weight`, the sign of table E.1's feedback k . c at box b's candidate
  point c (`poleharness.plugins.learners.prefill`: centres, and for semi-infinite boxes
  `prefill_beyond` times the neighbouring box's width beyond the inner edge), v = 0.
- `noise=0` (section 5.5.2: the rig "worked with no noise added to the control decision"):
  y = f(w_b), +1 where w_b = 0; the noise draws are still taken (the stream stays aligned).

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
several times slower): 8 n. Total 8 n + 12 + sum_j (2 + E_j) (`step_flops`); the sums of eqs
2.11 and 2.13 are lookups (x is one-hot). A collapse step decays the traces and then zeroes them
(stores, not flops), so every step costs the same and the kernel's steps * flops_per_step is
exact. `act` charges the whole step, before it changes anything, so a flop budget stops both
paths at the same step.
With `update_queue` = Q > 0 the update runs over Q entries instead of n boxes: 8 Q + 12 +
sum_j (2 + E_j) (the queue's empty slots in a run's first Q - 1 steps are charged as full ones,
the transputer's fixed pass; entering a box and the collapse's zeroing are stores, not flops).
After `stop_learning_after` collapses: 4 + sum_j (2 + E_j). Learning stops only at a collapse,
the end of a trial, so a trial's steps all cost the same.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from poleharness import hookimpl
from poleharness.decoder import Decoder, find_box
from poleharness.learner import TrialKernel
from poleharness.params import Param
from poleharness.plant import SimulatedPlant, outside
from poleharness.plugins.learners.boxes import BOXES_PARAMS, BoxesLearner
from poleharness.plugins.learners.prefill import prefilled_weights
from poleharness.plugins.rig.physics import BANG_BANG, TABLE_E1
from poleharness.preset import THESIS

#: N(0, 1) exploration draws taken from the run's generator at a time.
NOISE_BLOCK = 16384
#: The preset of chapter 5's rig (sections 5.2-5.3, 5.5.2).
RIG = "rig"

# Indices of the packed constant vector `AseAce.k` the compiled functions read.
(FORCE, SIGMA, ALPHA, BETA, GAMMA, DELTA, LAMBDA, ONE_MINUS_DELTA, ONE_MINUS_LAMBDA, RESET_ACE, COLLAPSE_BOX,
 STOP_AFTER, LEARN) = range(13)
# Indices of the learner's run state `AseAce.mem`: collapses learned from, and the queue's head.
COLLAPSES, HEAD = range(2)


#: Traces smaller than the smallest normal double are set to 0 (module docstring).
TINY = float(np.finfo(np.float64).tiny)


def step_flops(decoder: Decoder, queue: int = 0, learning: bool = True) -> int:
    """Flops of one step with `decoder` (module docstring): 8 n + 12 + sum_j (2 + E_j), with n the
    boxes updated (the queue's length if it has one); 4 + sum_j (2 + E_j) once learning stops."""
    decoding = sum(2 + len(edges) for edges in decoder.edges)
    if not learning:
        return 4 + decoding
    return 8 * (queue if queue > 0 else decoder.n_boxes) + 12 + decoding


@njit(cache=True)
def learning(k: np.ndarray, mem: np.ndarray) -> bool:
    """Whether the learner learns: `learn`, and no `stop_learning_after` or fewer collapses so far."""
    return _learns(k[LEARN], k[STOP_AFTER], mem[COLLAPSES])


# Speed (tests/benchmarks/test_ase_ace_speed.py measures it): a compiled call that passes arrays
# costs numba an atomic reference-count increment and decrement per array (NRT_incref/NRT_decref,
# which LLVM does not remove), far more than the per-box work. So the per-box helper `_updated`
# and `_learns` take scalars, `act_step` and `learn_step` are inlined into the trial kernel, and
# the queue's loop is a function of its own, so that the loop over every box (the default)
# compiles as tight as a loop with no queue to handle.
@njit(cache=True)
def _learns(learn: float, stop_after: float, collapses: float) -> bool:
    """`learning` from the three numbers it reads."""
    return learn != 0.0 and (stop_after == 0.0 or collapses < stop_after)


@njit(cache=True, inline="always")
def act_step(box: int, z: float, w: np.ndarray, v: np.ndarray, e: np.ndarray, xbar: np.ndarray, k: np.ndarray,
             queue: np.ndarray, mem: np.ndarray):
    """Step 1 of the update order: (y, p(t - 1)). Eqs 2.11-2.12 give y = f(w_b + sigma z) (z a
    N(0, 1) draw), then, while learning, the occupied box's traces take the current step's term
    of eqs 2.18 and 2.15 and the box enters the update queue (if there is one). In no box
    (box = -1) x = 0: y = f(sigma z), no trace changes, p = 0."""
    s = k[SIGMA] * z
    if box >= 0:
        s += w[box]
    y = 1.0 if s >= 0.0 else -1.0
    if box < 0:
        return y, 0.0
    if _learns(k[LEARN], k[STOP_AFTER], mem[COLLAPSES]):
        e[box] += k[ONE_MINUS_DELTA] * y
        xbar[box] += k[ONE_MINUS_LAMBDA]
        if queue.shape[0] > 0:
            head = int(mem[HEAD])
            queue[head] = box
            mem[HEAD] = (head + 1) % queue.shape[0]
    return y, v[box]


@njit(cache=True)
def _updated(w: float, v: float, e: float, xbar: float, a: float, b: float, delta: float,
             lam: float) -> tuple[float, float, float, float]:
    """One box's share of eqs 2.17 and 2.14 (w += a e, v += b x_bar), then the decay halves of
    eqs 2.18 and 2.15, traces below `TINY` flushed to 0: the box's new (w, v, e, x_bar)."""
    e_new = e * delta
    xbar_new = xbar * lam
    return (w + a * e, v + b * xbar, 0.0 if abs(e_new) < TINY else e_new, 0.0 if xbar_new < TINY else xbar_new)


@njit(cache=True)
def _update_queue(queue: np.ndarray, a: float, b: float, w: np.ndarray, v: np.ndarray, e: np.ndarray,
                  xbar: np.ndarray, delta: float, lam: float) -> None:
    """`_updated` for each filled entry of the update queue, in queue order (a box entered k times
    is updated k times)."""
    for j in range(queue.shape[0]):
        i = queue[j]
        if i >= 0:
            w[i], v[i], e[i], xbar[i] = _updated(w[i], v[i], e[i], xbar[i], a, b, delta, lam)


@njit(cache=True, inline="always")
def learn_step(p_prev: float, box: int, collapsed: bool, failed: bool, r: float, w: np.ndarray, v: np.ndarray,
               e: np.ndarray, xbar: np.ndarray, k: np.ndarray, queue: np.ndarray, mem: np.ndarray) -> None:
    """Step 3 of the update order: r_hat = r + gamma p(t) - p(t - 1) (eq 2.16) with p(t) = v_box
    (eq 2.13), at a collapse 0 or (`collapse_prediction=box`) v of the collapsed state's box; w
    (eq 2.17) and v (eq 2.14) and the traces' decay over every box or over the queue's entries;
    after a collapse the traces reset (x_bar only with `reset_ace_traces`) and a plant collapse
    (`failed`) is counted. Nothing at all once learning has stopped."""
    if not _learns(k[LEARN], k[STOP_AFTER], mem[COLLAPSES]):
        return
    if collapsed:
        p = v[box] if k[COLLAPSE_BOX] != 0.0 and box >= 0 else 0.0
    else:
        p = v[box]
    r_hat = r + k[GAMMA] * p - p_prev
    a = k[ALPHA] * r_hat
    b = k[BETA] * r_hat
    delta, lam = k[DELTA], k[LAMBDA]
    if queue.shape[0] == 0:
        for i in range(w.shape[0]):
            w[i], v[i], e[i], xbar[i] = _updated(w[i], v[i], e[i], xbar[i], a, b, delta, lam)
    else:
        _update_queue(queue, a, b, w, v, e, xbar, delta, lam)
    if collapsed:
        reset_ace = k[RESET_ACE] != 0.0
        for i in range(w.shape[0]):
            e[i] = 0.0
            if reset_ace:
                xbar[i] = 0.0
    if failed:
        mem[COLLAPSES] += 1.0


@njit  # not cached: numba's cache cannot key on the `step_one` function argument
def ase_ace_trial(step_one, p, bounds, edges, offsets, strides, low, high, w, v, e, xbar, k, queue, mem, noise,
                  cursor, state, max_steps):
    """Steps of one trial from `state` until a collapse, `max_steps` steps, or the end of the noise
    block: (steps, collapsed, state, cursor), `cursor` the next unused draw of `noise`."""
    box = find_box(state, edges, offsets, strides, low, high)
    steps = 0
    while steps < max_steps and cursor < noise.shape[0]:
        y, p_prev = act_step(box, noise[cursor], w, v, e, xbar, k, queue, mem)
        cursor += 1
        state = step_one(state, y * k[FORCE], p)
        steps += 1
        failed = outside(state, bounds)
        box = find_box(state, edges, offsets, strides, low, high)
        collapsed = failed or box < 0
        learn_step(p_prev, box, collapsed, failed, -1.0 if collapsed else 0.0, w, v, e, xbar, k, queue, mem)
        if failed:
            return steps, True, state, cursor
    return steps, False, state, cursor


class AseAce(BoxesLearner):
    """Barto et al.'s ASE/ACE actor-critic over a boxes decoder (eqs 2.11-2.18, table 2.1), with
    the rig's options of chapter 5 (preset `rig`)."""

    name = "ase-ace"
    presets = {
        #: thesis: section 2.3.4 resets only the ASE traces after a collapse.
        THESIS: {"reset_ace_traces": False},
        #: chapter 5's rig: the 864 boxes of table D.3 (figures 5.3, 5.4, 5.8; the task files
        #: choose the others), the bang-bang 0.08 N m (section 5.2.1), the queue of 200 (5.2.3),
        #: random ASE and zero ACE weights (5.3), the collapsed state's own box (5.3.2), no noise
        #: (5.5.2), and the thesis's ASE-only trace reset (2.3.4).
        RIG: {"decoder": "864", "force": BANG_BANG, "update_queue": 200, "initial_weights": "random",
              "collapse_prediction": "box", "noise": 0.0, "reset_ace_traces": False},
    }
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
        Param("noise", 0.01, "standard deviation of the Gaussian exploration noise, eq 2.11 (0 on the rig, "
              "section 5.5.2)", low=0.0,
              source="authors: Barto et al. 1983 (sigma = 0.01, as the CODECHECK translation of their paper has it; "
                     "eq 2.11 asks only for 'small variance'; section 5.5.2: the rig ran without noise)"),
        Param("reset_ace_traces", True, "also reset the ACE traces x_bar after a collapse (Barto et al.'s code; "
              "the thesis resets only the ASE traces)", kind=bool,
              source="authors: Barto et al.'s published code (the thesis, section 2.3.4, resets only the ASE traces)"),
        Param("initial_weights", "zeros", "initial ASE weights: zeros, random N(0, initial_sd^2) (section 5.3), or "
              "prefill: +-prefill_weight by the sign of table E.1's feedback at each box's candidate point "
              "(section 5.2.2); the ACE weights start at 0", kind=str, choices=("zeros", "random", "prefill"),
              source="authors: Barto et al.'s published code (all zeros; random: thesis section 5.3; prefill: "
                     "thesis section 5.2.2)"),
        Param("initial_sd", 0.01, "standard deviation of random initial ASE weights", low=0.0,
              source="harness: section 5.3 gives no distribution for its random weights; used only with "
                     "initial_weights=random"),
        Param("prefill_beyond", 0.5, "with initial_weights=prefill: a semi-infinite box's candidate point lies this "
              "many widths of the finite box next to it beyond its inner edge", low=0.0, low_open=True, high=100.0,
              source="harness: section 5.2.2 says only 'a suitable distance away from their inner edge'; 0.5 is "
                     "where the centre of a box as wide as its neighbour would be"),
        Param("prefill_weight", 1.0, "with initial_weights=prefill: the magnitude of each pre-filled ASE weight",
              low=0.0, low_open=True,
              source="harness: section 5.2.2 gives only the action's sign; without noise any magnitude acts alike"),
        Param("update_queue", 0, "update only the boxes in a circular queue of this many last visits, a box "
              "visited twice entered twice (section 5.2.3: 200 on the rig); 0 updates every box", kind=int, low=0,
              high=1_000_000,
              source="thesis: section 5.2.3 (200 on the rig, preset rig; 0, every box, as Barto et al. and "
                     "section 2.3)"),
        Param("collapse_prediction", "zero", "p(t) at a collapse: zero (Barto et al., no box for a collapsed state) "
              "or box (the collapsed state's own box, section 5.3.2)", kind=str, choices=("zero", "box"),
              source="thesis: section 5.3.2 (box, preset rig: the rig's boxes cover the state space; zero: "
                     "section 2.3.4 and Barto et al. 1983)"),
        Param("stop_learning_after", 0, "stop learning after this many collapses, the ASE acting on with its "
              "weights (figure 5.3: 200); 0 never stops", kind=int, low=0,
              source="thesis: figure 5.3 (200 there; 0, learning throughout, in every other figure)"),
        Param("learn", True, "learn; false holds the initial policy fixed (section 5.2.2's pre-filled test runs, "
              "initial_weights=prefill)", kind=bool,
              source="thesis: section 5.2.2 (pre-filled policies tested without learning; learning throughout "
                     "elsewhere)"),
    )

    def __init__(self, plant, rng, flops, registry=None, **overrides) -> None:
        super().__init__(plant, rng, flops, registry, **overrides)
        q = self.params
        n = self.n_boxes
        if q["initial_weights"] == "random":
            self.w = self.rng.normal(0.0, q["initial_sd"], n)
        elif q["initial_weights"] == "prefill":
            self.w = prefilled_weights(self.decoder, TABLE_E1, q["prefill_beyond"], q["prefill_weight"])
        else:
            self.w = np.zeros(n)
        self.v = np.zeros(n)
        self.e = np.zeros(n)
        self.xbar = np.zeros(n)
        self.k = np.array([q["force"], q["noise"], q["alpha"], q["beta"], q["gamma"], q["delta"], q["lambda"],
                           1.0 - q["delta"], 1.0 - q["lambda"], float(q["reset_ace_traces"]),
                           float(q["collapse_prediction"] == "box"), float(q["stop_learning_after"]),
                           float(q["learn"])])
        #: The update queue's box indices, -1 for a slot not yet filled (empty without a queue).
        self.queue = np.full(q["update_queue"], -1, dtype=np.int64)
        #: Run state the compiled functions update: collapses learned from, the queue's head.
        self.mem = np.zeros(2)
        self._noise = np.empty(0)
        self._cursor = 0
        self._p_prev = 0.0

    @property
    def learning(self) -> bool:
        """Whether the learner still learns (`stop_learning_after`)."""
        return bool(learning(self.k, self.mem))

    @property
    def collapses(self) -> int:
        """The plant collapses learned from so far."""
        return int(self.mem[COLLAPSES])

    @property
    def flops_per_step(self) -> int:
        """What a step costs now (module docstring): less once learning has stopped."""
        return step_flops(self.decoder, self.queue.shape[0], self.learning)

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
        y, self._p_prev = act_step(self.box(state), z, self.w, self.v, self.e, self.xbar, self.k, self.queue,
                                   self.mem)
        return y * self.k[FORCE]

    def learn(self, reward: float, next_state: np.ndarray, failed: bool) -> None:
        box = self.box(next_state)
        collapsed = failed or box < 0
        learn_step(self._p_prev, box, collapsed, failed, -1.0 if collapsed else reward, self.w, self.v, self.e,
                   self.xbar, self.k, self.queue, self.mem)

    def trial_kernel(self, plant: SimulatedPlant) -> TrialKernel:
        step_one, p, bounds = type(plant).step_one, plant.p, plant.bounds
        arrays = self.decoder.arrays

        def run(state: np.ndarray, max_steps: int) -> tuple[int, bool]:
            s, done = tuple(float(x) for x in state), 0
            while True:
                self._refill()
                steps, collapsed, s, self._cursor = ase_ace_trial(
                    step_one, p, bounds, *arrays, self.w, self.v, self.e, self.xbar, self.k, self.queue, self.mem,
                    self._noise, self._cursor, s, max_steps - done)
                done += steps
                if collapsed or done == max_steps:
                    return done, collapsed

        # a trial's steps all cost the same: learning stops only at a collapse, which ends it
        return TrialKernel(run, self.flops_per_step)


@hookimpl
def register_learners(register) -> None:
    register(AseAce)
