"""Learner `bptt`: back-propagation through time through a frozen network model (section 4.1.4,
figure 4.3; Nguyen and Widrow 1990), on the `lorry` plant (reach the dock) and on the cart-pole.

The learner, in three phases of one run:

1. *Identification*: trials on the plant with random actions, u ~ U(-u_max, u_max) each step
   (u_max = `action_limit`, or the plant's own: the lorry's `max_steer_deg` in radians, the
   cart-pole's 10 N), until `model_transitions` transitions (x_t, u_t, x_{t+1}) are recorded
   (non-finite ones dropped). These trials are run trials like any other (they count).
2. *Model*: a network M (one hidden layer of `model_hidden` tanh nodes, linear outputs) is fitted
   to the standardised transitions by the registered optimizer `model_optimizer` on the
   sum-of-squares error (`poleharness.nn.objective.Objective`), at most `model_iterations`
   iterations: inputs (z, v), z = (x - c) / s the state standardised by the recorded states' mean
   c and standard deviation s, v = u / u_max; targets the standardised change of state. The
   standardisation is folded into M's output weights (`fold_model`, exact), so that in the
   standardised coordinates z_{t+1} = z_t + M(z_t, v_t), the form the gradient below assumes.
   The columns of the states named by `model_ignores` are not given to M (zeroed in the fit and
   their input weights zeroed after it): by default the lorry's x and y, since its kinematics
   do not depend on the position and a model given them would extrapolate them to the states
   near the dock that random steering from the random start never visits. The model is then
   frozen.
3. *Controller*: a network C (`hidden` tanh nodes, linear output) gives v = tanh(C(z)), the
   action u = u_max v (the squashing keeps the action inside what the model was fitted on). Its
   weights (initially N(0, 0.04), section 3.9.2, the output layer's times
   `controller_output_scale`) are trained by the registered optimizer `controller_optimizer`, at
   most `controller_iterations` iterations a lesson, on the mean rollout error over `rollouts`
   training starts drawn at random from the states recorded in phase 1 (a fixed set: the
   objective is deterministic), in `lessons` lessons: lesson k of L starts each rollout the
   fraction k / L of the way from the target to its recorded state (`_lessons`), so the first
   lessons' trials are short and near the dock, the last the recorded states themselves. Each
   rollout runs through the frozen model only (figure 4.3's chain of C and M copies), and the
   gradient is exact BPTT (`rollout_gradient`).
   Then every later trial runs the trained controller on the plant, unchanged (the learner does
   not learn from those trials).

The error of a rollout (`objective`; `auto` lets the plant's kind choose):

- `final` (goal plants, the lorry's; Nguyen and Widrow's): a whole trial in the model, ended at
  the first model state that leaves the plant's bounds or meets its goal, or after
  `max_rollout` steps; E = (x_T - target)^T diag(q) (x_T - target), the distance of the final
  state from the dock.
- `per_step` (survival plants, the cart-pole's): a fixed horizon of `horizon` steps, never ended
  early, E = sum_{t=1..T} (x_t - target)^T diag(q) (x_t - target): a cost on the state's
  distance from upright at every step, so that collapsing early can never lower the error (a
  rollout that falls goes on accumulating cost).

Targets and weights (`objective_weights`): the lorry's dock (0, 0, 0, 0) with q = (1/dock_x^2,
1/dock_y^2, 1/dock_angle^2, 0), the squared distance in units of the plant's dock tolerances,
the cab angle free (Nguyen and Widrow's error is on the trailer's x, y and angle); the cart-pole's
upright (0, 0, 0, 0) with q = 1/scale^2 on Anderson's 1989 scales (12 deg, 115 deg/s, 2.4 m,
1.5 m/s; `forward_model.SCALES`). The choice of these weights is this harness's.

Differences from Nguyen and Widrow, documented choices: the thesis describes trials run on the
plant with the error propagated back through the model's copies; here the controller is trained
on rollouts through the model itself (the harness's choice: the gradient is then the exact
derivative of the error being minimised), by a registered batch optimizer rather than
per-trial gradient descent. Their lessons of increasing difficulty are a parameter (`lessons`),
1 lesson by default (the cart-pole's); tasks/control/lorry-bptt.toml runs 5 lessons (and, as a
second variant, 10) of 40 iterations with `controller_output_scale` = 0.1, chosen on tuning
seeds (results/control/lorry-bptt.md records the choice and the results): without the lessons,
or with the full-sized initial output (a controller that soon jack-knifes the lorry in the
model, where the BPTT gradient explodes), the controller does not learn to dock.

Networks are poleharness.nn's one-hidden-layer tanh networks with linear outputs, weights in its
flat layout (W1: H x (I + 1), then W2: O x (H + 1), biases last in each row). `rollout_gradient`
returns E and dE/dw_C by the backward recursion of BPTT: with the adjoint lambda_t = dE/dz_t and
a_t = 1 while the rollout runs (0 once it has ended, the state frozen),
  dE/dw_C += a_t (dM/dv)^T lambda_{t+1} (dv/dw_C at z_t),
  lambda_t = e_t'(z_t) + lambda_{t+1} + a_t (dM/dz + dM/dv dv/dz)^T lambda_{t+1},
each Jacobian-transpose product one backward pass through a network (checked against finite
differences, tests/plugins/learners/test_bptt.py).

Flops (poleharness.budget's table), per rollout row and step (`RolloutCost`): forward, the
controller's and the model's forward passes (`Network.forward_flops(1)`), the squashing (1), the
state update (n; the running mask that freezes an ended row is bookkeeping, not charged), for
`final` the end test (2n to unscale, 2n comparisons, 5 for the goal test); backward, the cost's
adjoint (4n, every step for `per_step`, the last for `final`), the model's input gradient
(matvec(H_m, n) + 3 H_m + matvec(n + 1, H_m)), its masking by the running mask (n + 1), the
squashing's derivative (3), the controller's backward pass (H_c + 1 + 4 H_c + H_c (n + 1) +
matvec(n, H_c)), the weight gradient's and the adjoint's sums (n_w + 2n); each rollout's error 4n
and the mean 1 per row. Every row charges only the steps it runs, before they are computed.
Standardising the data: 5 flops per value (mean, deviation, its square and sum, the division);
the fits are charged by their `Objective`s; acting, the controller's forward pass, the
standardisation (2n) and the squashing (2).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from poleharness import hookimpl
from poleharness.budget import FlopCounter, matvec
from poleharness.errors import HarnessError
from poleharness.learner import OnlineLearner
from poleharness.nn.network import Network
from poleharness.nn.objective import Objective
from poleharness.params import MAX_HIDDEN, MAX_PATTERNS, Param
from poleharness.plugins.learners.forward_model import SCALES, STATE_NAMES

OBJECTIVES = ("auto", "final", "per_step")
#: Flops of the goal test in the model (the lorry's at_dock: 2 abs, 3 comparisons).
GOAL_FLOPS = 5
#: The cart-pole's force limit, N (Barto et al. 1983).
CART_POLE_FORCE = 10.0


def _forward(net: Network, w: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(outputs, hidden) of a one-hidden-layer tanh network at the input rows v (P x I)."""
    W1, W2, _ = net.unpack(w)
    h = np.tanh(v @ W1[:, :-1].T + W1[:, -1])
    return h @ W2[:, :-1].T + W2[:, -1], h


def _backward(net: Network, w: np.ndarray, v: np.ndarray, h: np.ndarray,
              g: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(dE/dw summed over rows, dE/dv per row) at inputs v (P x I), hidden h, given g = dE/d(outputs)."""
    W1, W2, _ = net.unpack(w)
    ones = np.ones((v.shape[0], 1))
    gW2 = g.T @ np.hstack([h, ones])
    dh = (g @ W2[:, :-1]) * (1.0 - h * h)
    gW1 = dh.T @ np.hstack([v, ones])
    return np.concatenate([gW1.ravel(), gW2.ravel()]), dh @ W1[:, :-1]


@dataclass(frozen=True)
class RolloutCost:
    """Flops per rollout row and step (module docstring)."""

    forward: int
    backward: int
    cost: int  # one state's error term, or its adjoint

    @classmethod
    def of(cls, controller: Network, model: Network, ends: bool) -> RolloutCost:
        n, hc, hm = controller.n_in, controller.n_hidden, model.n_hidden
        forward = controller.forward_flops(1) + 1 + model.forward_flops(1) + n + ((4 * n + GOAL_FLOPS) if ends else 0)
        model_back = matvec(hm, n) + 3 * hm + matvec(n + 1, hm)
        control_back = hc + 1 + 4 * hc + hc * (n + 1) + matvec(n, hc)
        backward = model_back + (n + 1) + 3 + control_back + controller.n_weights + 2 * n
        return cls(forward, backward, 4 * n)


@dataclass
class Rollout:
    """A batch of rollouts through the model: states zs[t] (P x n), the controller's and the
    model's hidden values, the squashed actions, and the running masks a_t."""

    zs: list[np.ndarray]
    hc: list[np.ndarray]
    hm: list[np.ndarray]
    vs: list[np.ndarray]
    running: list[np.ndarray]


def rollout(controller: Network, wc: np.ndarray, model: Network, wm: np.ndarray, z0: np.ndarray, horizon: int,
            squash: bool = False, ended: Callable[[np.ndarray], np.ndarray] | None = None,
            flops: FlopCounter | None = None, cost: RolloutCost | None = None) -> Rollout:
    """`horizon` steps from the rows of z0 (P x n): v_t = C(z_t) (tanh of it if `squash`),
    z_{t+1} = z_t + a_t M(z_t, v_t); a row stops (a_t = 0 from then on) at the first state for
    which `ended` is true. Each step charges `flops` for the rows it runs, before it runs."""
    z = np.atleast_2d(np.asarray(z0, dtype=np.float64))
    run = ~ended(z) if ended is not None else np.ones(z.shape[0], dtype=bool)
    out = Rollout([z], [], [], [], [])
    for _ in range(horizon):
        if flops is not None:
            flops.charge(int(run.sum()) * cost.forward)
        a, hc = _forward(controller, wc, z)
        v = np.tanh(a) if squash else a
        dz, hm = _forward(model, wm, np.hstack([z, v]))
        mask = run.astype(np.float64)
        z = z + mask[:, None] * dz
        out.zs.append(z)
        out.hc.append(hc)
        out.hm.append(hm)
        out.vs.append(v)
        out.running.append(mask)
        if ended is not None:
            run = run & ~ended(z)
            if not run.any():
                break  # every row has ended: the rest would change nothing
    return out


def rollout_error(r: Rollout, q: np.ndarray, target: np.ndarray, kind: str) -> np.ndarray:
    """The error of each row (module docstring): `per_step` sums every step's, `final` is the last state's."""
    steps = r.zs[1:] if kind == "per_step" else r.zs[-1:]
    return sum(((z - target) ** 2) @ q for z in steps)


def rollout_backward(r: Rollout, controller: Network, wc: np.ndarray, model: Network, wm: np.ndarray,
                     q: np.ndarray, target: np.ndarray, kind: str, squash: bool = False,
                     flops: FlopCounter | None = None, cost: RolloutCost | None = None) -> np.ndarray:
    """dE/dwc of the summed rows' error by back-propagation through time (module docstring)."""
    n = r.zs[0].shape[1]
    grad = np.zeros_like(wc)
    lam = np.zeros_like(r.zs[0])
    horizon = len(r.vs)
    for t in range(horizon, 0, -1):
        mask = r.running[t - 1]
        if flops is not None:
            rows = int(mask.sum())
            flops.charge(rows * cost.backward
                         + (r.zs[0].shape[0] * cost.cost if kind == "per_step" or t == horizon else 0))
        if kind == "per_step" or t == horizon:
            lam = lam + 2.0 * q * (r.zs[t] - target)
        z, v = r.zs[t - 1], r.vs[t - 1]
        _, g_in = _backward(model, wm, np.hstack([z, v]), r.hm[t - 1], lam)
        g_in = g_in * mask[:, None]
        g_z, g_v = g_in[:, :n], g_in[:, n:]
        g_a = g_v * (1.0 - v * v) if squash else g_v
        g_wc, g_cz = _backward(controller, wc, z, r.hc[t - 1], g_a)
        grad += g_wc
        lam = lam + g_z + g_cz  # the identity's, the model's and the controller's paths
    return grad


def rollout_gradient(controller: Network, wc: np.ndarray, model: Network, wm: np.ndarray, x0: np.ndarray,
                     horizon: int, q: np.ndarray, target: np.ndarray, kind: str = "per_step", squash: bool = False,
                     ended: Callable[[np.ndarray], np.ndarray] | None = None) -> tuple[float, np.ndarray]:
    """(E, dE/dwc) of `horizon`-step rollouts from x0 (n, or P x n rows, errors summed) through
    the frozen model (module docstring)."""
    r = rollout(controller, wc, model, wm, x0, horizon, squash, ended)
    error = float(rollout_error(r, q, target, kind).sum())
    return error, rollout_backward(r, controller, wc, model, wm, q, target, kind, squash)


class RolloutObjective(Objective):
    """The mean rollout error over fixed start rows, a function of the controller's weights, for
    the registered optimizers: f by the forward rollout, the gradient by BPTT. Each charges its
    flops step by step as it runs (so `f_flops` and `grad_flops` are 0); no Hv (the optimizers
    used need only gradients)."""

    def __init__(self, controller: Network, model: Network, wm: np.ndarray, starts: np.ndarray, horizon: int,
                 q: np.ndarray, target: np.ndarray, kind: str, ended: Callable[[np.ndarray], np.ndarray] | None,
                 flops: FlopCounter) -> None:
        super().__init__(controller, starts, np.zeros((starts.shape[0], 1)), "sse", flops=flops)
        self.model, self.wm, self.horizon, self.q, self.target, self.kind, self.ended = (
            model, wm, horizon, q, target, kind, ended)
        self.cost = RolloutCost.of(controller, model, ended is not None)

    def f_flops(self) -> int:
        return 0

    def grad_flops(self) -> int:
        return 0

    def _evaluate(self, w: np.ndarray) -> tuple[Rollout, float]:
        r = rollout(self.net, w, self.model, self.wm, self.x, self.horizon, True, self.ended, self.flops, self.cost)
        self.flops.charge(self.patterns * (self.cost.cost * (self.horizon if self.kind == "per_step" else 1) + 1))
        with np.errstate(over="ignore", invalid="ignore"):  # a wild controller: inf, which stops the optimizer
            return r, float(rollout_error(r, self.q, self.target, self.kind).mean())

    def _backward(self, point) -> tuple[np.ndarray, None]:
        g = rollout_backward(point.fwd, self.net, point.w, self.model, self.wm, self.q, self.target, self.kind,
                             True, self.flops, self.cost)
        return g / self.patterns, None

    def hvp(self, w: np.ndarray, v: np.ndarray) -> np.ndarray:
        raise HarnessError("the bptt rollout objective has no Hessian-vector product: choose an optimizer that "
                           "uses only gradients (scg, bfgslnsrch, gd, ...)")

    def training_error(self, w: np.ndarray) -> float:
        """The mean rollout error, not charged (the last evaluation's when w is its point)."""
        if self._last is not None and np.array_equal(self._last.w, w):
            return self._last.f
        r = rollout(self.net, np.asarray(w, dtype=np.float64), self.model, self.wm, self.x, self.horizon, True,
                    self.ended)
        with np.errstate(over="ignore", invalid="ignore"):
            return float(rollout_error(r, self.q, self.target, self.kind).mean())


def fold_model(model: Network, w: np.ndarray, scale: np.ndarray, delta_mean: np.ndarray,
               delta_sd: np.ndarray) -> np.ndarray:
    """The weights of M in the standardised state z = (x - c) / scale: a network fitted to
    (Delta x - delta_mean) / delta_sd gives Delta z = (delta_sd M + delta_mean) / scale, which is
    M with its output rows scaled by delta_sd / scale and delta_mean / scale added to the biases."""
    folded = np.array(w, dtype=np.float64)
    _, W2, _ = model.unpack(folded)
    W2 *= (delta_sd / scale)[:, None]
    W2[:, -1] += delta_mean / scale
    return folded


def objective_weights(plant) -> tuple[np.ndarray, np.ndarray]:
    """(target, q) of the rollout error for `plant` (module docstring)."""
    names = tuple(plant.state_names)
    if names == ("x", "y", "theta_s", "phi"):
        p = plant.params
        tolerances = np.array([p["dock_x"], p["dock_y"], math.radians(p["dock_angle_deg"])])
        return np.zeros(4), np.append(1.0 / tolerances**2, 0.0)
    if names == STATE_NAMES:
        return np.zeros(4), 1.0 / np.array(SCALES) ** 2
    raise HarnessError(f"learner 'bptt' knows the errors of the lorry (x, y, theta_s, phi) and the cart-pole "
                       f"{STATE_NAMES}; plant {plant.name!r} has {names}")


def plant_action_limit(plant) -> float:
    """The plant's own action bound: the lorry's steering limit in radians, the cart-pole's 10 N."""
    if "max_steer_deg" in plant.params:
        return math.radians(plant.params["max_steer_deg"])
    return CART_POLE_FORCE


def standardise_flops(rows: int, columns: int) -> int:
    return 5 * rows * columns


class BPTT(OnlineLearner):
    """Nguyen and Widrow's model and controller networks, the controller trained by BPTT through
    the frozen model (section 4.1.4, figure 4.3)."""

    name = "bptt"
    description = __doc__
    default_max_trials = 200
    parameters = (
        Param("objective", "auto", "the rollout error: final (whole trials, the last state's distance from the dock), "
              "per_step (a fixed horizon, every step's distance from upright), or auto (final on a goal plant, "
              "per_step otherwise)", kind=str, choices=OBJECTIVES,
              source="thesis: section 4.1.4 (the final state's error); per_step is the harness's choice for the "
                     "cart-pole"),
        Param("model_transitions", 10_000, "random-action transitions recorded before the model is fitted", kind=int,
              low=10, high=MAX_PATTERNS, source="harness: a priori; Nguyen and Widrow's emulator saw far more (tens "
              "of thousands of runs, in a 1991 reproduction's account)"),
        Param("model_hidden", 25, "tanh hidden nodes of the model network", kind=int, low=1, high=MAX_HIDDEN,
              source="authors: Nguyen and Widrow 1990 (25 hidden units; thesis section 4.1.4)"),
        Param("model_optimizer", "scg", "registered optimizer fitting the model", kind=str,
              source="harness: scaled conjugate gradients, needing only gradients (chapter 3)"),
        Param("model_iterations", 300, "most iterations of the model's fit", kind=int, low=1, high=10**7,
              source="harness: a priori"),
        Param("hidden", 25, "tanh hidden nodes of the controller network", kind=int, low=1, high=MAX_HIDDEN,
              source="authors: Nguyen and Widrow 1990 (25 hidden units; thesis section 4.1.4)"),
        Param("controller_optimizer", "scg", "registered optimizer training the controller (gradients only)",
              kind=str, source="harness: scaled conjugate gradients on the deterministic rollout error"),
        Param("controller_iterations", 100, "most iterations of the controller's training", kind=int, low=1,
              high=10**7, source="harness: a priori"),
        Param("lessons", 1, "lessons of increasing difficulty, each `controller_iterations` iterations, lesson k of "
              "L starting the fraction k / L of the way from the target to the recorded states (1: one lesson "
              "from the recorded states)", kind=int, low=1, high=1000,
              source="authors: Nguyen and Widrow 1990 trained in lessons, near the dock first (their number is not "
                     "in the stored material); 1 by default, a priori"),
        Param("controller_output_scale", 1.0, "factor on the controller's initial output-layer weights (below 1: "
              "the untrained controller steers nearly straight)", low=0.0, high=1.0,
              source="harness: 1 keeps section 3.9.2's N(0, 0.04)"),
        Param("model_ignores", "auto", "comma-separated state names the model is not given (auto: the lorry's "
              "x,y, whose kinematics do not depend on the position; none otherwise)", kind=str,
              source="harness: Nguyen and Widrow's emulator saw the whole state; the lorry's equations are "
                     "translation-invariant, and a model given x and y extrapolates them towards the dock"),
        Param("rollouts", 32, "training starts (rollouts averaged in the error), drawn from the recorded states",
              kind=int, low=1, high=100_000, source="harness: a priori"),
        Param("max_rollout", 1500, "the objective final's longest whole trial in the model, steps", kind=int, low=1,
              high=10**6, source="harness: twice the longest lorry trial from the random start (150 / 0.2 steps)"),
        Param("horizon", 100, "the objective per_step's fixed horizon, steps", kind=int, low=1, high=10**6,
              source="harness: 2 s of the cart-pole (dt = 0.02 s)"),
        Param("action_limit", 0.0, "bound on the action, |u| <= it (0: the plant's own: the lorry's max_steer_deg in "
              "radians, the cart-pole's 10 N)", low=0.0, high=1e6,
              source="authors: the plant's (Barto et al. 1983's 10 N; the lorry's steering limit)"),
    )

    def __init__(self, plant, rng, flops, registry=None, **overrides) -> None:
        super().__init__(plant, rng, flops, registry, **overrides)
        q = self.params
        if registry is None:
            raise HarnessError(f"learner {self.name!r}: no registry to look up its optimizers")
        self.optimizers = {}
        for key in ("model_optimizer", "controller_optimizer"):
            try:
                self.optimizers[key] = registry.get("optimizers", q[key])
            except HarnessError as err:
                raise HarnessError(f"parameter {key!r} of learner {self.name!r}: {err}") from None
        self.target, self.q = objective_weights(plant)
        self.kind = q["objective"] if q["objective"] != "auto" else ("final" if plant.has_goal else "per_step")
        self.limit = q["action_limit"] or plant_action_limit(plant)
        self.n = len(plant.state_names)
        self.controller = Network(self.n, q["hidden"], 1)
        self.model = Network(self.n + 1, q["model_hidden"], self.n)
        self.wc: np.ndarray | None = None
        self.transitions: list[tuple[np.ndarray, float, np.ndarray]] = []
        self._x: np.ndarray | None = None
        self._u = 0.0
        self.exploring_trials = 0
        self.model_error = math.nan
        self.training: dict = {}

    # --- phases 2 and 3, once, at the first trial after enough transitions --------------------

    def _data(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        x = np.array([t[0] for t in self.transitions])
        u = np.array([t[1] for t in self.transitions])
        nxt = np.array([t[2] for t in self.transitions])
        keep = np.all(np.isfinite(x), axis=1) & np.isfinite(u) & np.all(np.isfinite(nxt), axis=1)
        return x[keep], u[keep], nxt[keep]

    def _ended(self, c: np.ndarray, s: np.ndarray) -> Callable[[np.ndarray], np.ndarray]:
        """Whether each standardised state row is out of the plant's bounds or at its goal."""
        bounds, plant = self.plant.bounds, self.plant
        rows = getattr(type(plant), "goal_rows", None)  # a compiled batch goal test, where the plant has one

        def ended(z: np.ndarray) -> np.ndarray:
            x = c + s * z
            out = ~np.all((bounds[:, 0] < x) & (x < bounds[:, 1]), axis=1)
            if rows is not None:
                return out | rows(np.ascontiguousarray(x), plant.p)
            return out | np.array([plant.at_goal(row) for row in x], dtype=bool)

        return ended

    def _train(self) -> None:
        x = self._fit_model()
        self._fit_controller(x)

    def _ignored(self) -> np.ndarray:
        """The state columns the model does not see (`model_ignores`; auto: the lorry's x and y,
        since its kinematics do not depend on the position, none otherwise)."""
        names = self.params["model_ignores"]
        if names == "auto":
            names = "x,y" if tuple(self.plant.state_names) == ("x", "y", "theta_s", "phi") else ""
        ignored = [n for n in names.split(",") if n]
        unknown = [n for n in ignored if n not in self.plant.state_names]
        if unknown:
            raise HarnessError(f"parameter 'model_ignores' of learner {self.name!r}: {unknown[0]!r} is not a state "
                               f"of plant {self.plant.name!r} ({', '.join(self.plant.state_names)})")
        return np.array([self.plant.state_names.index(n) for n in ignored], dtype=int)

    def _fit_model(self) -> np.ndarray:
        """Phase 2 (module docstring): fit and freeze M; returns the recorded states."""
        q = self.params
        x, u, nxt = self._data()
        rows = len(x)
        self.flops.charge(standardise_flops(rows, 2 * self.n + 1))
        self.c, s = x.mean(axis=0), x.std(axis=0)
        self.s = np.where(s > 0, s, 1.0)
        delta = nxt - x
        d_mean, d_sd = delta.mean(axis=0), delta.std(axis=0)
        d_sd = np.where(d_sd > 0, d_sd, 1.0)
        inputs = np.column_stack([(x - self.c) / self.s, u / self.limit])
        ignored = self._ignored()
        inputs[:, ignored] = 0.0  # no gradient reaches their weights, zeroed below
        fit = Objective(self.model, inputs, (delta - d_mean) / d_sd, "sse", flops=self.flops)
        result = self.optimizers["model_optimizer"]().minimize(fit, self.model.initial_weights(self.rng),
                                                               q["model_iterations"])
        self.model_error = fit.training_error(result.w)
        self.wm = fold_model(self.model, result.w, self.s, d_mean, d_sd)
        self.model.unpack(self.wm)[0][:, ignored] = 0.0
        self.training = {"transitions": rows, "model_error": self.model_error, "model_stop": result.stop_reason,
                         "lessons": []}
        return x

    def _fit_controller(self, x: np.ndarray) -> None:
        """Phase 3 (module docstring): train C lesson by lesson through the frozen model."""
        q = self.params
        final = self.kind == "final"
        q_z, target_z = self.q * self.s**2, (self.target - self.c) / self.s
        ended = self._ended(self.c, self.s) if final else None
        w = self.controller.initial_weights(self.rng)
        self.controller.unpack(w)[1][:] *= q["controller_output_scale"]
        self.training["lessons"] = []
        for starts in self._lessons(x):
            objective = RolloutObjective(self.controller, self.model, self.wm, (starts - self.c) / self.s,
                                         q["max_rollout"] if final else q["horizon"], q_z, target_z, self.kind,
                                         ended, self.flops)
            trained = self.optimizers["controller_optimizer"]().minimize(objective, w, q["controller_iterations"])
            if np.all(np.isfinite(trained.w)) and math.isfinite(trained.f):
                w = trained.w
            self.training["lessons"].append((trained.curve[0]["objective"], trained.f, trained.stop_reason))
        self.wc = w

    def _lessons(self, x: np.ndarray) -> list[np.ndarray]:
        """The training starts of each lesson: `rollouts` recorded states drawn at random (one
        set for every lesson), lesson k of L moving them to target + (k / L) (x - target), the
        fraction k / L of their way from the target (on the lorry, from the dock: Nguyen and
        Widrow's lessons start near the dock and move away); the last lesson is the recorded
        states themselves, and one lesson is only that."""
        lessons = self.params["lessons"]
        pool = x[self.rng.integers(0, len(x), self.params["rollouts"])]
        self.flops.charge(lessons * 3 * pool.size)  # the difference, its scaling, the sum
        return [self.target + (k / lessons) * (pool - self.target) for k in range(1, lessons + 1)]

    # --- the trial loop ---------------------------------------------------------------------------

    def start_trial(self, state: np.ndarray) -> None:
        self._x = None
        if self.wc is None and len(self.transitions) >= self.params["model_transitions"]:
            self._train()
        if self.wc is None:
            self.exploring_trials += 1

    def policy_parameters(self) -> np.ndarray | None:
        """The controller's weights once trained (None while exploring)."""
        return None if self.wc is None else self.wc.copy()

    def act(self, state: np.ndarray) -> float:
        x = np.array(state, dtype=np.float64)
        if self.wc is None:
            self.flops.charge(2)
            u = float(self.limit * self.rng.uniform(-1.0, 1.0))
            self._x, self._u = x, u
            return u
        self.flops.charge(self.controller.forward_flops(1) + 2 * self.n + 2)
        a, _ = _forward(self.controller, self.wc, ((x - self.c) / self.s)[None, :])
        return float(self.limit * np.tanh(a[0, 0]))

    def learn(self, reward: float, next_state: np.ndarray, failed: bool) -> None:
        if self._x is not None:
            self.transitions.append((self._x, self._u, np.array(next_state, dtype=np.float64)))
            self._x = None


@hookimpl
def register_learners(register) -> None:
    register(BPTT)


def docking_table(summary_csv: str) -> str:
    """The markdown table of a bench's bptt runs (control-summary.csv): per run, the exploring
    trials (no policy recorded) and their steps, then the controlled trials and how they ended
    (`goal`, `collapse`, `timeout`, `max_steps`: the outcomes the runs have); the last row the
    totals, with the share of the controlled trials that succeeded (a goal, or on a survival
    plant `max_steps`)."""
    from collections import Counter
    from pathlib import Path

    from poleharness.bench.summaries import read_summary
    from poleharness.results import read

    root = Path(summary_csv).parent
    rows, total = [], Counter()
    for row in read_summary(Path(summary_csv)):
        trials = read(root / row["file"])["trials"]
        explored = [t for t in trials if "policy" not in t]
        ended = Counter(t["ended"] for t in trials if "policy" in t)
        rows.append((row["learner"], row["seed"], len(explored), sum(t["steps"] for t in explored), ended))
        total.update(ended)
    kinds = [k for k in ("goal", "max_steps", "collapse", "timeout", "flops", "wall", "aborted") if total[k]]
    lines = ["| label | seed | exploring trials | their steps | controlled trials | " + " | ".join(kinds) + " |",
             "|---|---|---|---|---|" + "---|" * len(kinds)]
    for label, seed, explored, steps, ended in rows:
        lines.append(f"| {label} | {seed} | {explored} | {steps} | {sum(ended.values())} | "
                     + " | ".join(str(ended[k]) for k in kinds) + " |")
    controlled = sum(total.values())
    rate = (total["goal"] + total["max_steps"]) / controlled if controlled else math.nan
    lines.append(f"| all | {len(rows)} runs | {sum(r[2] for r in rows)} | {sum(r[3] for r in rows)} | {controlled} | "
                 + " | ".join(str(total[k]) for k in kinds) + " |")
    succeeded = total["goal"] + total["max_steps"]
    return "\n".join(lines) + f"\n\nSucceeded: {succeeded} of {controlled} controlled trials ({rate:.1%}).\n"


if __name__ == "__main__":
    import sys

    print(docking_table(sys.argv[1]), end="")
