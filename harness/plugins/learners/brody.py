"""Learner `brody`: Brody's (1992) three networks (section 4.1.6, figure 4.5) — a world model
pre-trained on the whole state and action space and frozen, an evaluation network, and a linear
controller trained by back-propagating through the evaluator and the frozen model.

Networks (states scaled as `forward-model`'s: x / 2.4 m, x_dot / 1.5 m/s, theta / 12 deg,
theta_dot / 115 deg/s; the action input is u / `force`):

- *World model* W: (scaled state s, u / force) -> the scaled change of state over one step,
  so the predicted next state is s_hat' = s + W(s, u). 5 inputs, `model_hidden` tanh hidden nodes,
  4 linear outputs, full connectivity (direct links carry the nearly linear part of one Euler
  step). Pre-training: `model_samples` transitions (s, u) -> plant.step(s, u) with theta and x
  uniform inside table B.2's bounds (|theta| < 12 deg, |x| < 2.4 m), theta_dot uniform in
  +-115 deg/s and x_dot in +-1.5 m/s (table B.2 leaves the velocities unbounded: these are
  Anderson's 1989 scales, the range the balancing trials visit), u uniform in +-force; fitted by
  the registered optimizer `model_optimizer` on the sum-of-squares error within `model_flops`,
  from weights N(0, 0.04) drawn with `model_seed`. The world model is a pure function of those
  parameters and the plant's (cached: every run of a suite shares it, as Brody pre-trains once);
  each run is charged its flops (`pretrain_flops`, the optimizer's and the data's scaling, 13
  per sample), separately recorded from the learning's (`learning_flops`). Then W is frozen. A
  run whose flop budget cannot pay for the pre-training (model_flops + 13 per sample at most)
  pre-trains nothing and stops on its flop budget before its first step.
- *Evaluator* E: scaled state -> p in (0, 1), `hidden` tanh hidden nodes, a logistic output: the
  estimate of 1 / (steps to the next collapse), as Jordan and Jacobs's forward model (eq 4.7).
- *Controller* C: linear, no hidden units, the force u = clip(k.s + b + sigma z, +-force) (as
  `forward-model`'s, `linear_action`), from zero weights or table B.4's, whole or without one
  gain (`initial_controller`).

Every step at state s(i): u(i) = C(s(i)) with its noise; s_hat(i + 1) = s(i) + W(s(i), u(i));
p(i) = E(s_hat(i + 1)). The controller descends e_c = p(i): dp/du through E's input derivatives
and W's derivative with respect to its action input, seeding the back-propagation into C
(`control_update`, the clip's du/da included). With `signal=logit` (not from a source; see
`forward-model`) e_c is E's output net input ln p / (1 - p), the same gradient without p (1 - p).
The thesis does not say how the evaluator learns; `evaluator` chooses (both eq 4.7's
self-consistent targets, grounded to 1 at a collapse):

- `td-predicted` (default): TD on the predicted states: the pattern of step i is s_hat(i + 1),
  learned at the next step towards eq 4.7 of p(i + 1) (before this step's update), or towards 1
  when s(i + 1) is a collapse. E o W is then Jordan and Jacobs's forward model, with the action's
  effect given by the frozen world model instead of learned from the policy's manifold.
- `td-observed`: TD on the states visited: the pattern is the observed s(i + 1), learned after the
  next plant step towards eq 4.7 of E(s(i + 2)), or towards 1 when s(i + 1) is a collapse.

Each update is one gradient step on 1/2 (E(pattern) - t)^2, rate `eta_eval`
(`poleharness.plugins.learners.forward_model.model_update`), or with `eval_loss=cross-entropy` on
the cross-entropy, as forward-model's `model_loss`. The update functions are compiled
and called by both the step-by-step path and the trial kernel (`brody_trial`), so both give the
same trials. Divergence: non-finite weights give a NaN force, so the plant's state is NaN, a
collapse; the next trial re-draws the evaluator and the controller (`restarts`).

Flops per step (`step_flops`; Hw = model_hidden, He = hidden): scaling (4) and u / force (1); the
controller with its noise and clip, 12; W's forward pass (`Network.forward_flops(1)`) and the
sum s + W: 4; E's forward pass; dE/ds_hat, 11 He + 2 (11 He with `signal=logit`); dW/du, 11 Hw;
their dot product, 7; the controller's update, 12; eq 4.7's target, 2; E's update, a forward pass
and 15 He + 6 (15 He + 3 with cross-entropy); with `td-observed`, one more forward pass of E (the
target's). Every step is charged the same.
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np
from numba import njit

from poleharness import hookimpl
from poleharness.budget import FlopBudgetExhausted, FlopCounter
from poleharness.errors import HarnessError
from poleharness.learner import OnlineLearner, TrialKernel
from poleharness.nn.network import Network
from poleharness.nn.objective import Objective
from poleharness.params import MAX_HIDDEN, MAX_PATTERNS, Param
from poleharness.plant import CART_POLE, SimulatedPlant, outside
from poleharness.plugins.learners.forward_model import (
    CROSS_ENTROPY,
    FORCE,
    HAS_PREV,
    INITIAL_CONTROLLERS,
    LAST_P,
    LAST_TARGET,
    LOGIT,
    LOSSES,
    SCALES,
    SIGNALS,
    NoiseStream,
    check_cart_pole,
    control_update,
    eq47_target,
    ground_or_keep,
    initial_controller,
    linear_action,
    model_forward,
    model_update,
    output_slope,
    unaffordable,
)

#: N(0, 1) exploration draws taken from the run's generator at a time.
NOISE_BLOCK = 16384
#: Index of the evaluator's learning rate in the packed constants (after forward-model's four).
ETA_EVAL = 2
#: Half-widths of the pre-training samples, in the state's order (theta, theta_dot, x, x_dot):
#: table B.2's bounds for theta and x, Anderson's scales for the velocities.
SAMPLE_RANGE = SCALES
EVALUATORS = ("td-predicted", "td-observed")


def step_flops(model_hidden: int, hidden: int, evaluator: str, signal: str = "probability",
               loss: str = "squared") -> int:
    """Flops of one step (module docstring)."""
    world = Network(5, model_hidden, 4, "tanh", "linear", "full").forward_flops(1)
    evaluate = Network(4, hidden, 1, "tanh", "logistic").forward_flops(1)
    slope = 0 if signal == "logit" else 2
    flops = 5 + 12 + world + 4 + evaluate + (11 * hidden + slope) + 11 * model_hidden + 7 + 12 + 2
    flops += evaluate + 15 * hidden + (3 if loss == "cross-entropy" else 6)
    return flops + (evaluate if evaluator == "td-observed" else 0)


@njit(cache=True)
def world_step(w1, w2, w3, inp, z, s_hat, dw_du):
    """s_hat = inp[:4] + W(inp) (W: tanh hidden, linear outputs, direct links) and dW/du, the
    derivative of each output with respect to the action input inp[4]."""
    n_in, n_hidden = inp.shape[0], w1.shape[0]
    for h in range(n_hidden):
        a = w1[h, n_in]
        for i in range(n_in):
            a += w1[h, i] * inp[i]
        z[h] = math.tanh(a)
    for j in range(w2.shape[0]):
        o = w2[j, n_hidden]
        for h in range(n_hidden):
            o += w2[j, h] * z[h]
        for i in range(n_in):
            o += w3[j, i] * inp[i]
        s_hat[j] = inp[j] + o
    for j in range(w2.shape[0]):
        d = w3[j, n_in - 1]
        for h in range(n_hidden):
            d += w2[j, h] * (1.0 - z[h] * z[h]) * w1[h, n_in - 1]
        dw_du[j] = d


@njit(cache=True)
def evaluator_gradient(e1, e2, z, p, dw_du, logit):
    """de_c/du = sum_j de_c/ds_hat_j dW_j/du, de_c/ds_hat_j = `output_slope` sum_h e2_h (1 - z_h^2) E1[h, j]
    (p (1 - p) for e_c = p, 1 for its logit)."""
    g = 0.0
    for j in range(dw_du.shape[0]):
        d = 0.0
        for h in range(e1.shape[0]):
            d += e2[h] * (1.0 - z[h] * z[h]) * e1[h, j]
        g += d * dw_du[j]
    return output_slope(p, logit) * g


@njit(cache=True)
def brody_act(state, noise, cw, w1, w2, w3, e1, e2, inp, zw, s_hat, dw_du, ze, pending, mem, inv_scale, k,
              predicted):
    """One step's action: u(i), after the controller's update and (td-predicted) the evaluator's
    update of the previous step's pattern."""
    for j in range(4):
        inp[j] = state[j] * inv_scale[j]
    u, slope = linear_action(cw, inp, noise, k)
    inp[4] = u / k[FORCE]
    world_step(w1, w2, w3, inp, zw, s_hat, dw_du)
    p = model_forward(e1, e2, s_hat, ze)
    mem[LAST_P] = p
    control_update(cw, inp, evaluator_gradient(e1, e2, ze, p, dw_du, k[LOGIT] != 0.0), slope, k)
    if predicted and mem[HAS_PREV] != 0.0:
        target = eq47_target(p)
        mem[LAST_TARGET] = target
        model_update(e1, e2, pending, ze, target, k[ETA_EVAL], k[CROSS_ENTROPY])
    return u


@njit(cache=True)
def brody_learn(failed, next_state, e1, e2, s_hat, ze, pending, observed, mem, inv_scale, k, predicted):
    """After the plant's step: the pattern of this step (s_hat(i + 1), or the observed s(i + 1))
    learns towards 1 at a collapse, or waits for its target; td-observed first gives the previous
    observed pattern its target, eq 4.7 of E(s(i + 1))."""
    for j in range(4):
        observed[j] = next_state[j] * inv_scale[j]
    if not predicted and mem[HAS_PREV] != 0.0:
        target = eq47_target(model_forward(e1, e2, observed, ze))
        mem[LAST_TARGET] = target
        model_update(e1, e2, pending, ze, target, k[ETA_EVAL], k[CROSS_ENTROPY])
    pattern = s_hat if predicted else observed
    ground_or_keep(failed, e1, e2, pattern, pending, ze, mem, k[ETA_EVAL], k[CROSS_ENTROPY])


@njit  # not cached: numba's cache cannot key on the `step_one` function argument
def brody_trial(step_one, p, bounds, cw, w1, w2, w3, e1, e2, inp, zw, s_hat, dw_du, ze, pending, observed, mem,
                inv_scale, k, predicted, noise, cursor, state, max_steps):
    """Steps of one trial until a collapse, `max_steps` or the end of the noise block:
    (steps, collapsed, state, cursor)."""
    steps = 0
    while steps < max_steps and cursor < noise.shape[0]:
        u = brody_act(state, noise[cursor], cw, w1, w2, w3, e1, e2, inp, zw, s_hat, dw_du, ze, pending, mem,
                      inv_scale, k, predicted)
        cursor += 1
        state = step_one(state, u, p)
        steps += 1
        failed = outside(state, bounds)
        brody_learn(failed, state, e1, e2, s_hat, ze, pending, observed, mem, inv_scale, k, predicted)
        if failed:
            return steps, True, state, cursor
    return steps, False, state, cursor


@lru_cache(maxsize=8)
def _pretrained(plant_type: type, plant_params: tuple, samples: int, hidden: int, optimizer_type: type,
                optimizer_params: tuple, flops: float, force: float, seed: int):
    """(weights, training error, flops spent) of the world model (module docstring); read only."""
    plant = plant_type(**dict(plant_params))
    rng = np.random.default_rng(seed)
    half = np.array(SAMPLE_RANGE)
    states = rng.uniform(-1.0, 1.0, (samples, 4)) * half
    forces = rng.uniform(-force, force, samples)
    nxt = plant.step(states, forces)
    inv = 1.0 / half
    x = np.column_stack([states * inv, forces / force])
    t = (nxt - states) * inv
    net = Network(5, hidden, 4, "tanh", "linear", "full")
    counter = FlopCounter(flops)
    objective = Objective(net, x, t, "sse", flops=counter)
    optimizer = optimizer_type(**dict(optimizer_params))
    w = np.array(optimizer.minimize(objective, net.initial_weights(rng)).w, dtype=np.float64)
    w.setflags(write=False)
    return w, objective.training_error(w), counter.spent + 13 * samples


class Brody(OnlineLearner):
    """Brody's world model, evaluator and linear controller (section 4.1.6, figure 4.5)."""

    name = "brody"
    needs = CART_POLE  # section 4.1.5's coding (`check_cart_pole` also asks for its names)
    description = __doc__
    default_max_trials = 5000
    #: Wall-time safeguard of command-line runs; bench suites set their own budgets.
    default_max_wall_s = 55.0
    parameters = (
        Param("model_hidden", 10, "tanh hidden nodes of the world model", kind=int, low=1, high=MAX_HIDDEN,
              source="harness: Brody 1992's sizes are not in the thesis; enough for one Euler step's nonlinearity"),
        Param("model_samples", 2000, "transitions sampled from the whole state and action space for pre-training",
              kind=int, low=10, high=MAX_PATTERNS, source="harness: section 4.1.6 gives no number"),
        Param("model_optimizer", "bfgslnsrch", "registered optimizer pre-training the world model", kind=str,
              source="harness: BFGS with lnsrch, the thesis's choice for small networks (section 6.5)"),
        Param("model_flops", 1e8, "flop budget of the world model's pre-training", low=0.0, low_open=True,
              source="harness: about a hundred BFGS evaluations on the 2000 samples"),
        Param("model_seed", 0, "seed of the pre-training samples and initial weights (one world model for every run)",
              kind=int, low=0, source="harness: Brody pre-trains one model before the control trials"),
        Param("hidden", 5, "tanh hidden nodes of the evaluator", kind=int, low=1, high=MAX_HIDDEN,
              source="harness: the thesis's default network (section 3.9.2)"),
        Param("evaluator", "td-predicted", "the evaluator's learning rule: td-predicted or td-observed (module "
              "docstring)", kind=str, choices=EVALUATORS,
              source="harness: the thesis (section 4.1.6) does not say how the evaluator learns"),
        Param("eta_eval", 1.0, "learning rate of the evaluator", low=0.0,
              source="harness: a priori, not tuned (forward-model's eta_model is 0.2; "
                     "results/tuning/chapter4-signal-brody.md runs brody with forward-model's rates)"),
        Param("eta_control", 0.2, "learning rate of the controller's gradient descent on e_c", low=0.0,
              source="harness: a priori, not tuned (forward-model's eta_control is 2.0; "
                     "results/tuning/brody-sweep-summary.csv explored 0.2-20 on seed 10000)"),
        Param("noise", 1.0, "standard deviation of the exploration noise on the control signal, N", low=0.0,
              source="harness: small: the pre-trained world model, not noise, supplies the action's effect "
                     "(section 4.1.6)"),
        Param("force", 10.0, "the continuous force is clipped to +-force, N", low=0.0, low_open=True,
              source="authors: Barto et al. 1983 (the +-10 N of the cart-pole task)"),
        Param("signal", "probability", "the controller's distal error e_c: probability (p) or logit "
              "(ln p / (1 - p)), as forward-model's", kind=str, choices=SIGNALS,
              source="thesis: section 4.1.6 (the evaluator's p, as Jordan and Jacobs's) for probability; logit is a "
                     "harness choice (issue 24's lead, in results/tuning/chapter4-signal-brody.md)"),
        Param("eval_loss", "squared", "the error the evaluator descends towards eq 4.7's targets: squared or "
              "cross-entropy, as forward-model's model_loss", kind=str, choices=LOSSES,
              source="harness: squared (the thesis does not say how the evaluator learns, section 4.1.6); "
                     "cross-entropy after Bishop 1995 section 6.7 (results/tuning/chapter4-loss.md)"),
        Param("initial_controller", "zero", "the controller's initial weights: zero, or table-b4 (the thesis's "
              "linear regulator, a warm start), or it without one gain (table-b4-undamped, table-b4-no-theta), "
              "as forward-model's", kind=str, choices=tuple(INITIAL_CONTROLLERS),
              source="harness: zero (Brody's initial weights are not in the thesis); the others are diagnostic warm "
                     "starts (results/tuning/chapter4-warm-start.md, chapter4-damping.md)"),
    )

    def __init__(self, plant, rng, flops, registry=None, **overrides) -> None:
        super().__init__(plant, rng, flops, registry, **overrides)
        check_cart_pole(plant, self.name)
        if not isinstance(plant, SimulatedPlant):
            raise HarnessError(f"learner {self.name!r} pre-trains its world model on a simulated plant's step; "
                               f"plant {plant.name!r} is not simulated")
        if registry is None:
            raise HarnessError(f"learner {self.name!r}: no registry to look up optimizer "
                               f"{self.params['model_optimizer']!r}")
        q = self.params
        try:
            optimizer = registry.get("optimizers", q["model_optimizer"])
        except HarnessError as err:
            raise HarnessError(f"parameter 'model_optimizer' of learner {self.name!r}: {err}") from None
        self.world = Network(5, q["model_hidden"], 4, "tanh", "linear", "full")
        #: Whether the run's budget paid for the pre-training (at most model_flops + 13 per sample);
        #: if not, nothing is pre-trained and the first trial stops on the flop budget at once.
        self.ready = flops.affordable(1) >= q["model_flops"] + 13 * q["model_samples"]
        if self.ready:
            self.world_w, self.model_error, self.pretrain_flops = _pretrained(
                type(plant), tuple(sorted(plant.params.items())), q["model_samples"], q["model_hidden"], optimizer,
                tuple(sorted(optimizer().params.items())), q["model_flops"], q["force"], q["model_seed"])
            flops.charge(self.pretrain_flops)
        else:
            self.world_w, self.model_error, self.pretrain_flops = np.zeros(self.world.n_weights), float("nan"), 0
        w1, w2, w3 = self.world.unpack(self.world_w)
        self.w1, self.w2, self.w3 = (np.ascontiguousarray(a) for a in (w1, w2, w3))
        self.evaluator_net = Network(4, q["hidden"], 1, "tanh", "logistic")
        self.k = np.array([q["force"], q["noise"], q["eta_eval"], q["eta_control"], float(q["signal"] == "logit"),
                           float(q["eval_loss"] == "cross-entropy")])
        self.predicted = q["evaluator"] == "td-predicted"
        self.inv_scale = 1.0 / np.array(SCALES)
        self.inp, self.s_hat, self.dw_du = np.zeros(5), np.zeros(4), np.zeros(4)
        self.zw, self.ze = np.zeros(q["model_hidden"]), np.zeros(q["hidden"])
        self.pending, self.observed, self.mem = np.zeros(4), np.zeros(4), np.zeros(3)
        self.restarts = 0
        self._initialise()
        self.noise = NoiseStream(self.rng, NOISE_BLOCK)
        self.flops_per_step = step_flops(q["model_hidden"], q["hidden"], q["evaluator"], q["signal"], q["eval_loss"])

    @property
    def learning_flops(self) -> int:
        """The run's flops other than the world model's pre-training."""
        return self.flops.spent - self.pretrain_flops

    def _initialise(self) -> None:
        """Evaluator weights N(0, 0.04), controller weights `initial_controller`."""
        self.eval_w = self.evaluator_net.initial_weights(self.rng)
        e1, e2, _ = self.evaluator_net.unpack(self.eval_w)
        self.e1, self.e2 = e1, e2[0]
        self.cw = initial_controller(self.params["initial_controller"])

    def start_trial(self, state: np.ndarray) -> None:
        self.mem[HAS_PREV] = 0.0
        if not (np.all(np.isfinite(self.eval_w)) and np.all(np.isfinite(self.cw))):
            self.restarts += 1
            self._initialise()

    def act(self, state: np.ndarray) -> float:
        if not self.ready:
            raise FlopBudgetExhausted("the run's flop budget cannot pay for the world model's pre-training")
        self.flops.charge(self.flops_per_step)
        return brody_act(tuple(float(s) for s in state), self.noise.draw(), self.cw, self.w1, self.w2, self.w3,
                         self.e1, self.e2, self.inp, self.zw, self.s_hat, self.dw_du, self.ze, self.pending, self.mem,
                         self.inv_scale, self.k, self.predicted)

    def learn(self, reward: float, next_state: np.ndarray, failed: bool) -> None:
        brody_learn(bool(failed), tuple(float(s) for s in next_state), self.e1, self.e2, self.s_hat, self.ze,
                    self.pending, self.observed, self.mem, self.inv_scale, self.k, self.predicted)

    def trial_kernel(self, plant: SimulatedPlant) -> TrialKernel:
        step_one, p, bounds = type(plant).step_one, plant.p, plant.bounds

        def trial(block, cursor, state, max_steps):
            return brody_trial(step_one, p, bounds, self.cw, self.w1, self.w2, self.w3, self.e1, self.e2, self.inp,
                               self.zw, self.s_hat, self.dw_du, self.ze, self.pending, self.observed, self.mem,
                               self.inv_scale, self.k, self.predicted, block, cursor, state, max_steps)

        return TrialKernel(self.noise.kernel(trial), self.flops_per_step if self.ready else unaffordable(self.flops))


@hookimpl
def register_learners(register) -> None:
    register(Brody)
