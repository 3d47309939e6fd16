"""Learner `forward-model`: Jordan and Jacobs's (1990) forward modelling controller (section 4.1.5,
figure 4.4).

Two networks:

- The *forward model* M: input the coded state and the action (section 4.1.5's vector v),
  v = (|x|, sign x, |x_dot|, sign x_dot, |theta|, sign theta, |theta_dot|, sign theta_dot, a),
  one hidden layer of `hidden` tanh nodes, one logistic output p in (0, 1), the estimate of the
  reciprocal of the steps to the next collapse. The flat weights are `poleharness.nn.network`'s
  layout (W1 then W2, biases last), so `Network(9, hidden, 1, "tanh", "logistic")` computes the
  same function. Initial weights N(0, 0.04) (section 3.9.2).
- The *controller* C: linear state feedback, no hidden units (section 4.1.5), a = k.s + b on the
  scaled state s; initial weights zero (`initial_controller=zero`), or table B.4's regulator
  (`table-b4`: u = -19 theta - 7 theta_dot + x + 2 x_dot, a warm start that asks whether learning
  keeps a controller that balances; not from Jordan and Jacobs), or table B.4's without its
  damping (`table-b4-undamped`: the theta_dot gain 0) or without its theta gain
  (`table-b4-no-theta`), which ask which gain learning can supply. The force is
  u = clip(a + sigma z, +-`force`) with z ~ N(0, 1) the exploration noise on the control signal
  (`noise` = sigma); M's action input is u / `force`, in [-1, 1].

State scaling (both networks): x / 2.4 m, x_dot / 1.5 m/s, theta / 12 deg, theta_dot / 115 deg/s
(Anderson's 1989 scaling of the cart-pole state; the thesis gives none for Jordan and Jacobs);
the signs are of the unscaled variables, sign 0 = 0.

Learning, every step (one step of the trial loop at state s(i)):

1. `act`: a(i) = C(s(i)), u(i) with its noise, p(i) = M(v(i)).
2. The controller descends the distal error e_c = p(i) (section 4.1.5: "the difference between
   the output of the forward model and this ideal", 0): the derivative of p with respect to M's
   action input, back-propagated through M (`action_gradient`), seeds the back-propagation into
   C, k_j -= eta_c (dp/dv_a) (du/da) (1 / force) s_j, b -= eta_c (dp/dv_a) (du/da) / force, with
   du/da = 1, or 0 where the clip holds u at +-force (a saturated step does not move C). The
   noise is additive, so it does not change du/da. With `signal=logit` (not from a source) the
   distal error is instead the output's net input a2 = ln p / (1 - p), about -ln(steps to
   collapse): the same back-propagation without the output's factor p (1 - p), which is about
   1 / steps and so makes the step of e_c = p fade as balancing improves.
3. The model learns the previous step's pattern v(i - 1) towards eq 4.7's self-consistent target
   t(i - 1) = 1 / (1 / p(i) + 1) = p(i) / (1 + p(i)), with p(i) from step 1 (before this update),
   by one step of gradient descent on 1/2 (M(v(i - 1)) - t)^2 at the current weights, rate eta_m
   (`model_update`); with `model_loss=cross-entropy` on -(t ln M + (1 - t) ln(1 - M)) instead, the
   usual error of a logistic output (Bishop 1995, Neural Networks for Pattern Recognition, section
   6.7; its use here is the harness's), whose step lacks the factor p (1 - p) that makes the squared
   error's step fade where collapse is far. This is TD(0) on the prediction of eq 4.7; it is written here (the eq 4.7
   target is not the r + gamma p of TD(lambda)).
4. `learn`, after the plant's step: at a collapse, v(i) is learned towards 1 (eq 4.7 grounded: the
   prediction one step before a collapse is 1); otherwise v(i) is kept for step 3 of the next act.
   A trial that ends at max_steps leaves its last pattern unlearned.

The update functions are compiled (numba) and called by both the step-by-step path (`act`,
`learn`) and the compiled trial kernel (`forward_model_trial`), so both give the same trials; the
noise is drawn in blocks of `NOISE_BLOCK` from the run's generator, one draw per step, consumed
identically by both.

Divergence: weights that become NaN or infinite give a NaN force, which makes the plant's state
NaN: a collapse (`poleharness.plant.outside`), recorded as such. At the start of the next trial
the learner then re-draws all weights as at the start of the run (`restarts` counts it), so the
run goes on learning.

Flops per step (`step_flops`, H = hidden; the table of `poleharness.budget`): the scaled state
(4), its absolute values and signs (8), u / force (1): 13; the controller, dot(4) + 1: 8; noise
sigma z + a and the clip's two comparisons: 4; M's forward pass, `Network.forward_flops(1)`,
21 H + 4; dp/dv_a: 5 H + 3 (5 H with `signal=logit`); the controller's update: 3 + 2 * 4 + 1 = 12;
eq 4.7's target: 2; the model's update, a forward pass (21 H + 4), the output delta (5; 2 with
cross-entropy), per hidden node 4 + 2 + 2 * 9 + 1 (25 H) and the output bias (1): 46 H + 10. Total
72 H + 56 (416 with H = 5). Every step is charged the same (a collapse's grounded update replaces
the next step's), so the kernel's steps * flops_per_step is exact, except that a trial ending at
max_steps is charged one model update it does not make. `act` charges the whole step before it changes anything.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from poleharness import hookimpl
from poleharness.errors import HarnessError
from poleharness.learner import OnlineLearner, TrialKernel
from poleharness.nn.network import Network
from poleharness.params import MAX_HIDDEN, Param
from poleharness.plant import CART_POLE, SimulatedPlant, outside

#: N(0, 1) exploration draws taken from the run's generator at a time.
NOISE_BLOCK = 16384
#: The cart-pole state order the coding assumes (eq 6.1).
STATE_NAMES = ("theta", "theta_dot", "x", "x_dot")
#: Scales of (theta, theta_dot, x, x_dot): 12 deg, 115 deg/s, 2.4 m, 1.5 m/s (Anderson 1989).
SCALES = (math.radians(12.0), math.radians(115.0), 2.4, 1.5)
#: Inputs of the forward model: the coded state (8) and the action.
N_MODEL_IN = 9
ACTION = 8
# Indices of the packed constants `k` (LOGIT: 1.0 where the controller descends the logit, `signal`;
# CROSS_ENTROPY: 1.0 where the eq 4.7 network learns by cross-entropy, `model_loss`).
FORCE, SIGMA, ETA_MODEL, ETA_CONTROL, LOGIT, CROSS_ENTROPY = range(6)
#: The controller's distal error e_c (module docstring): p itself, or its logit.
SIGNALS = ("probability", "logit")
#: The error the eq 4.7 network descends towards its targets (module docstring).
LOSSES = ("squared", "cross-entropy")
#: The controller's initial weights: zero, or table B.4's gains (theta, theta_dot, x, x_dot) and no bias.
INITIAL_CONTROLLERS = {"zero": (0.0, 0.0, 0.0, 0.0), "table-b4": (-19.0, -7.0, 1.0, 2.0),
                       "table-b4-undamped": (-19.0, 0.0, 1.0, 2.0), "table-b4-no-theta": (0.0, -7.0, 1.0, 2.0)}

# Indices of the per-trial memory `mem`: whether v_prev holds a pattern to learn, the last target
# given to the model, the last p(i).
HAS_PREV, LAST_TARGET, LAST_P = range(3)


def initial_controller(name: str) -> np.ndarray:
    """The linear controller's weights (k.s on the scaled state s, then the bias) for `name`: the
    gains of INITIAL_CONTROLLERS[name] in N per unscaled unit, times the state's scales."""
    return np.append(np.array(INITIAL_CONTROLLERS[name]) * np.array(SCALES), 0.0)


def step_flops(hidden: int, signal: str = "probability", loss: str = "squared") -> int:
    """Flops of one step with `hidden` hidden nodes in the model (module docstring): 72 H + 56, 3 fewer
    with `signal` logit and 3 fewer with `loss` cross-entropy (no factor p (1 - p) in either)."""
    forward = Network(N_MODEL_IN, hidden, 1, "tanh", "logistic").forward_flops(1)
    slope = 0 if signal == "logit" else 3
    delta = 2 if loss == "cross-entropy" else 5
    return 13 + 8 + 4 + forward + (5 * hidden + slope) + 12 + 2 + (forward + delta + 25 * hidden + 1)


@njit(cache=True)
def _sign(v: float) -> float:
    return 1.0 if v > 0.0 else (-1.0 if v < 0.0 else 0.0)


@njit(cache=True)
def code_state(state, inv_scale: np.ndarray, scaled: np.ndarray, v: np.ndarray) -> None:
    """`scaled` = the state times `inv_scale` (controller input); v[0:8] = section 4.1.5's coding
    (|x|, sign x, |x_dot|, sign x_dot, |theta|, sign theta, |theta_dot|, sign theta_dot), scaled."""
    for j in range(4):
        scaled[j] = state[j] * inv_scale[j]
    v[0], v[1] = abs(scaled[2]), _sign(state[2])
    v[2], v[3] = abs(scaled[3]), _sign(state[3])
    v[4], v[5] = abs(scaled[0]), _sign(state[0])
    v[6], v[7] = abs(scaled[1]), _sign(state[1])


@njit(cache=True)
def model_forward(w1: np.ndarray, w2: np.ndarray, v: np.ndarray, z: np.ndarray) -> float:
    """p = logistic(W2 [tanh(W1 [v, 1]), 1]); the hidden outputs are left in `z`."""
    n_in = v.shape[0]
    a2 = w2[w1.shape[0]]
    for h in range(w1.shape[0]):
        a = w1[h, n_in]
        for i in range(n_in):
            a += w1[h, i] * v[i]
        z[h] = math.tanh(a)
        a2 += w2[h] * z[h]
    return 1.0 / (1.0 + math.exp(-a2))


@njit(cache=True)
def output_slope(p: float, logit: bool) -> float:
    """de_c/da2 at the logistic output's net input a2: p (1 - p) for e_c = p, 1 for e_c = logit p = a2."""
    return 1.0 if logit else p * (1.0 - p)


@njit(cache=True)
def action_gradient(w1: np.ndarray, w2: np.ndarray, z: np.ndarray, p: float, index: int, logit: bool) -> float:
    """de_c/dv[index] by back-propagation from the output to the input `index` (the action):
    `output_slope` times sum_h w2_h (1 - z_h^2) W1[h, index] (dp/dv[index] for e_c = p)."""
    g = 0.0
    for h in range(w1.shape[0]):
        g += w2[h] * (1.0 - z[h] * z[h]) * w1[h, index]
    return output_slope(p, logit) * g


@njit(cache=True)
def eq47_target(p_next: float) -> float:
    """Eq 4.7: t(i) = 1 / (1 / p(i + 1) + 1), written p / (1 + p) (the same value, finite at p = 0)."""
    return p_next / (1.0 + p_next)


@njit(cache=True)
def model_update(w1: np.ndarray, w2: np.ndarray, v: np.ndarray, z: np.ndarray, target: float, eta: float,
                 cross_entropy: float) -> float:
    """One gradient-descent step at the current weights on 1/2 (p(v) - target)^2, or (`cross_entropy`
    nonzero) on -(t ln p + (1 - t) ln(1 - p)), whose derivative at the output's net input is p - t
    (no factor p (1 - p)); returns p(v)."""
    p = model_forward(w1, w2, v, z)
    d = eta * (p - target) if cross_entropy != 0.0 else eta * (p - target) * p * (1.0 - p)
    n_in = v.shape[0]
    for h in range(w1.shape[0]):
        dz = d * w2[h] * (1.0 - z[h] * z[h])
        w2[h] -= d * z[h]
        for i in range(n_in):
            w1[h, i] -= dz * v[i]
        w1[h, n_in] -= dz
    w2[w1.shape[0]] -= d
    return p


@njit(cache=True)
def linear_action(cw: np.ndarray, scaled: np.ndarray, noise: float, k: np.ndarray):
    """The linear controller's force (u, du/da): u = clip(k.s + b + sigma z, +-force) on the scaled
    state, du/da 1, or 0 where the clip holds u."""
    a = cw[4]
    for j in range(4):
        a += cw[j] * scaled[j]
    force = k[FORCE]
    u = a + k[SIGMA] * noise
    if u > force:
        return force, 0.0
    if u < -force:
        return -force, 0.0
    return u, 1.0


@njit(cache=True)
def control_update(cw: np.ndarray, scaled: np.ndarray, dp_dv: float, slope: float, k: np.ndarray) -> None:
    """Gradient descent on e_c = p for the linear controller, seeded with dp/dv_a (v_a = u / force):
    de_c/dk_j = dp/dv_a (du/da) (1 / force) s_j, and s_j = 1 for the bias."""
    c = k[ETA_CONTROL] * dp_dv * slope / k[FORCE]
    for j in range(4):
        cw[j] -= c * scaled[j]
    cw[4] -= c


@njit(cache=True)
def fm_act(state, noise: float, cw: np.ndarray, w1: np.ndarray, w2: np.ndarray, v: np.ndarray, v_prev: np.ndarray,
           z: np.ndarray, scaled: np.ndarray, mem: np.ndarray, inv_scale: np.ndarray, k: np.ndarray) -> float:
    """Steps 1-3 of the module's order at `state`: the force u(i), after the controller's update
    and the model's update of the previous pattern."""
    code_state(state, inv_scale, scaled, v)
    u, slope = linear_action(cw, scaled, noise, k)
    v[ACTION] = u / k[FORCE]
    p = model_forward(w1, w2, v, z)
    mem[LAST_P] = p
    control_update(cw, scaled, action_gradient(w1, w2, z, p, ACTION, k[LOGIT] != 0.0), slope, k)
    if mem[HAS_PREV] != 0.0:
        target = eq47_target(p)
        mem[LAST_TARGET] = target
        model_update(w1, w2, v_prev, z, target, k[ETA_MODEL], k[CROSS_ENTROPY])
    return u


@njit(cache=True)
def fm_learn(failed: bool, w1: np.ndarray, w2: np.ndarray, v: np.ndarray, v_prev: np.ndarray, z: np.ndarray,
             mem: np.ndarray, k: np.ndarray) -> None:
    """Step 4: at a collapse the last pattern learns towards 1 (eq 4.7 grounded); otherwise it is
    kept for the next step's update."""
    ground_or_keep(failed, w1, w2, v, v_prev, z, mem, k[ETA_MODEL], k[CROSS_ENTROPY])


@njit(cache=True)
def ground_or_keep(failed: bool, w1: np.ndarray, w2: np.ndarray, pattern: np.ndarray, pending: np.ndarray,
                   z: np.ndarray, mem: np.ndarray, eta: float, cross_entropy: float) -> None:
    """At a collapse `pattern` learns towards 1 (eq 4.7 grounded: the prediction one step before a
    collapse); otherwise it is kept in `pending` for its target at the next step."""
    if failed:
        mem[LAST_TARGET] = 1.0
        model_update(w1, w2, pattern, z, 1.0, eta, cross_entropy)
        mem[HAS_PREV] = 0.0
    else:
        pending[:] = pattern
        mem[HAS_PREV] = 1.0


@njit  # not cached: numba's cache cannot key on the `step_one` function argument
def forward_model_trial(step_one, p, bounds, cw, w1, w2, v, v_prev, z, scaled, mem, inv_scale, k, noise, cursor,
                        state, max_steps):
    """Steps of one trial from `state` until a collapse, `max_steps` steps, or the end of the noise
    block: (steps, collapsed, state, cursor)."""
    steps = 0
    while steps < max_steps and cursor < noise.shape[0]:
        u = fm_act(state, noise[cursor], cw, w1, w2, v, v_prev, z, scaled, mem, inv_scale, k)
        cursor += 1
        state = step_one(state, u, p)
        steps += 1
        failed = outside(state, bounds)
        fm_learn(failed, w1, w2, v, v_prev, z, mem, k)
        if failed:
            return steps, True, state, cursor
    return steps, False, state, cursor


class NoiseStream:
    """N(0, 1) draws from a generator in blocks of `block`, consumed one per step by a learner's
    step-by-step path and its kernel alike (`draw`, or `block`/`cursor` handed to a kernel)."""

    def __init__(self, rng: np.random.Generator, block: int) -> None:
        self.rng, self.size = rng, block
        self.block, self.cursor = np.empty(0), 0

    def refill(self) -> None:
        """A new block once the current one is used up."""
        if self.cursor == self.block.shape[0]:
            self.block, self.cursor = self.rng.standard_normal(self.size), 0

    def draw(self) -> float:
        self.refill()
        self.cursor += 1
        return float(self.block[self.cursor - 1])

    def kernel(self, trial):
        """A `TrialKernel.run` over `trial(block, cursor, state, max_steps) -> (steps, collapsed,
        state, cursor)`, a compiled loop that stops at the end of a noise block: called again with
        a new block until the trial ends."""

        def run(state: np.ndarray, max_steps: int) -> tuple[int, bool]:
            s, done = tuple(float(x) for x in state), 0
            while True:
                self.refill()
                steps, collapsed, s, self.cursor = trial(self.block, self.cursor, s, max_steps - done)
                done += steps
                if collapsed or done == max_steps:
                    return done, collapsed

        return run


def unaffordable(flops) -> int:
    """A per-step charge no step of the remaining budget can pay: the kernel of a learner whose
    set-up the run's budget could not pay for takes no step (its trial stops on flops)."""
    return int(flops.limit - flops.spent) + 1 if flops.limit is not None else 1


def check_cart_pole(plant, learner: str) -> None:
    """The coding of section 4.1.5 is of the cart-pole's four variables (eq 6.1's order)."""
    if tuple(plant.state_names) != STATE_NAMES:
        raise HarnessError(f"learner {learner!r} codes the cart-pole state {STATE_NAMES}; plant {plant.name!r} has "
                           f"{tuple(plant.state_names)}")


#: What the a-priori defaults of eta_model, eta_control and noise say of how they were chosen.
EXPLORED = ("; not tuned: tasks/tuning/forward-model-sweep.toml explored other values on seed 10000 only "
            "(results/tuning/forward-model-sweep-summary.csv); the experiments run the best of them as a labelled "
            "variant beside the defaults")


class ForwardModel(OnlineLearner):
    """Jordan and Jacobs's forward model (eq 4.7) training a linear controller (section 4.1.5)."""

    name = "forward-model"
    needs = CART_POLE  # section 4.1.5's coding (`check_cart_pole` also asks for its names)
    description = __doc__
    default_max_trials = 5000
    #: Wall-time safeguard of command-line runs; bench suites set their own budgets.
    default_max_wall_s = 55.0
    parameters = (
        Param("hidden", 5, "tanh hidden nodes of the forward model", kind=int, low=1, high=MAX_HIDDEN,
              source="harness: the thesis's default network (section 3.9.2); Jordan and Jacobs's size is not given"),
        Param("eta_model", 0.2, "learning rate of the forward model (one gradient step per pattern)", low=0.0,
              source="harness: a priori, a rate for one-pattern gradient steps on a logistic output" + EXPLORED),
        Param("eta_control", 2.0, "learning rate of the controller's gradient descent on e_c = p", low=0.0,
              source="harness: a priori, large because dp/da is small (p is about 1/steps)" + EXPLORED),
        Param("noise", 1.0, "standard deviation of the exploration noise on the control signal, N", low=0.0,
              source="harness: a priori, a tenth of the force; Jordan and Jacobs added noise to the control signal "
                     "(section 4.1.6) but its size is not given" + EXPLORED),
        Param("force", 10.0, "the continuous force is clipped to +-force, N", low=0.0, low_open=True,
              source="authors: Barto et al. 1983 (the +-10 N of the cart-pole task)"),
        Param("signal", "probability", "the controller's distal error e_c: probability (p, section 4.1.5) or "
              "logit (ln p / (1 - p), whose gradient does not fade as p = 1/steps falls)", kind=str, choices=SIGNALS,
              source="thesis: section 4.1.5 (e_c = p) for probability; logit is a harness choice (issue 24's lead, in "
                     "results/tuning/chapter4-signal-forward-model.md)"),
        Param("model_loss", "squared", "the error the model descends towards eq 4.7's targets: squared or "
              "cross-entropy (no fading factor p (1 - p))", kind=str, choices=LOSSES,
              source="harness: squared, a supervised step as section 4.1.5 describes (its error is not given); "
                     "cross-entropy after Bishop 1995 section 6.7 (results/tuning/chapter4-loss.md)"),
        Param("initial_controller", "zero", "the controller's initial weights: zero, or table-b4 (the thesis's "
              "linear regulator, a warm start), or table B.4's without one gain (table-b4-undamped: theta_dot's; "
              "table-b4-no-theta: theta's)", kind=str, choices=tuple(INITIAL_CONTROLLERS),
              source="harness: zero (Jordan and Jacobs's initial weights are not in the thesis); the others are "
                     "diagnostic warm starts (results/tuning/chapter4-warm-start.md, chapter4-damping.md)"),
    )

    def __init__(self, plant, rng, flops, registry=None, **overrides) -> None:
        super().__init__(plant, rng, flops, registry, **overrides)
        check_cart_pole(plant, self.name)
        q = self.params
        self.net = Network(N_MODEL_IN, q["hidden"], 1, "tanh", "logistic")
        self.k = np.array([q["force"], q["noise"], q["eta_model"], q["eta_control"], float(q["signal"] == "logit"),
                           float(q["model_loss"] == "cross-entropy")])
        self.inv_scale = 1.0 / np.array(SCALES)
        self.v, self.v_prev = np.zeros(N_MODEL_IN), np.zeros(N_MODEL_IN)
        self.z, self.scaled, self.mem = np.zeros(q["hidden"]), np.zeros(4), np.zeros(3)
        self.restarts = 0
        self._initialise()
        self.noise = NoiseStream(self.rng, NOISE_BLOCK)
        self.flops_per_step = step_flops(q["hidden"], q["signal"], q["model_loss"])

    def _initialise(self) -> None:
        """Model weights N(0, 0.04), controller weights `initial_controller`."""
        self.model_w = self.net.initial_weights(self.rng)
        w1, w2, _ = self.net.unpack(self.model_w)
        self.w1, self.w2 = w1, w2[0]
        self.cw = initial_controller(self.params["initial_controller"])

    @property
    def gains(self) -> np.ndarray:
        """The controller's (k_theta, k_theta_dot, k_x, k_x_dot, b) in N per unscaled unit."""
        return np.append(self.cw[:4] * self.inv_scale, self.cw[4])

    def start_trial(self, state: np.ndarray) -> None:
        self.mem[HAS_PREV] = 0.0
        if not (np.all(np.isfinite(self.model_w)) and np.all(np.isfinite(self.cw))):
            self.restarts += 1
            self._initialise()

    def act(self, state: np.ndarray) -> float:
        self.flops.charge(self.flops_per_step)
        return fm_act(tuple(float(s) for s in state), self.noise.draw(), self.cw, self.w1, self.w2, self.v,
                      self.v_prev, self.z, self.scaled, self.mem, self.inv_scale, self.k)

    def learn(self, reward: float, next_state: np.ndarray, failed: bool) -> None:
        fm_learn(bool(failed), self.w1, self.w2, self.v, self.v_prev, self.z, self.mem, self.k)

    def trial_kernel(self, plant: SimulatedPlant) -> TrialKernel:
        step_one, p, bounds = type(plant).step_one, plant.p, plant.bounds

        def trial(block, cursor, state, max_steps):
            return forward_model_trial(step_one, p, bounds, self.cw, self.w1, self.w2, self.v, self.v_prev, self.z,
                                       self.scaled, self.mem, self.inv_scale, self.k, block, cursor, state, max_steps)

        return TrialKernel(self.noise.kernel(trial), self.flops_per_step)


@hookimpl
def register_learners(register) -> None:
    register(ForwardModel)
