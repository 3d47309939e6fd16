"""Learner `model-based`: identify a dynamics model from every transition so far, derive the
next regulator from the model (LQR on it, or policy search inside it), repeat (beyond the
thesis, in the spirit of PILCO, Deisenroth and Rasmussen 2011).

An online learner: it acts and observes every step and updates between trials.

- Trial 1 explores: u = `explore_sd` * N(0, 1) each step, drawn from the run's generator (random
  forces of the cart-pole's 10 N scale; from perturbed-barto the pole falls within about a
  second, which is what a fit of the dynamics near upright needs).
- After every trial (at the next `start_trial`) the model `model` is fitted to every transition
  (x_t, u_t, x_{t+1}) seen so far (non-finite rows dropped): `linear` (the default), the affine
  least-squares model x' = A x + B u + c on the features phi = (x, u, 1) (c absorbs a mean
  offset such as friction's); `gp`, a Gaussian process with that affine prior mean; `network`, a
  poleharness.nn network trained by the registered optimizer `net_optimizer`
  (`poleharness.plugins.learners.dynamics_models` documents each, its kernel or network and its
  hyperparameter fit, and what it charges). Every model first passes the affine fit's
  conditioning test (the GP's mean is that fit; the network's data are tested by it too).
- `policy = "lqr"` (the default): the regulator is the LQR gain of the model's linearisation
  about upright, (A, B), with state cost E = I, control cost `control_cost` and discount `gamma`
  (`poleharness.plugins.plants.lqr.discounted_lqr_gain`, scipy's Riccati solver), u = U x.
  `policy = "search:NAME"`: the registered policy-search learner NAME (e.g. search:cma-es), with
  its defaults and a generator drawn from the run's, runs its ask/tell loop on rollouts of the
  model from the last trial's start state, each at most `search_horizon` steps, at most
  `search_evaluations` of them (`poleharness.plugins.learners.model_search`); the regulator is
  its longest rollout's u = k.x + b (figure 6.1). A fresh search is made after every trial (the
  model changes; a choice: no state carries over). The next trial runs the regulator without
  noise.
- Every command, exploring or regulated, is clipped to +-`force_limit` when that is > 0 (e.g. the
  rig's 0.4 N m torque limit: the learner then fits the commands the plant applies, and the
  search's rollouts clip the same way).
- When no regulator can be derived — fewer than `min_transitions` transitions, a design matrix
  whose condition number exceeds `max_condition` (ill-conditioned: e.g. a trial that collapsed
  at once), a non-finite fit, for LQR an identified (A, B) that is not stabilisable or whose
  Riccati equation has no solution, or a gain whose closed loop on the identified (A, B) is not
  stable — the next trial explores again, and the reason is kept in `reasons` (one line each). A
  search whose longest rollout falls short of the horizon still runs that regulator (it is the
  best the model offers) and notes it in `reasons`. A regulator that does not hold the real plant
  just collapses, a recorded trial like any other; nothing raises.

Compiled: exploring trials run step by step (act draws the noise); regulated trials run in a
compiled kernel (`recorded_linear_trial`) with `act`'s arithmetic (`linear_force`, then the
clip), which records the states and forces for the next fit.

Flops (poleharness.budget counts): acting, dot(n) + 1 (the gains and bias) plus 2 for the clip,
or 1 (sd times the draw) plus the clip's 2 while exploring; the fits, what `dynamics_models` charges; LQR, 30 n^3
(a Riccati solve estimate; scipy is not instrumented); the search, what `model_search` charges.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from poleharness import hookimpl
from poleharness.budget import dot
from poleharness.errors import HarnessError, close_matches
from poleharness.learner import OnlineLearner, PolicySearchLearner, TrialKernel
from poleharness.nn.network import Network
from poleharness.params import MAX_HIDDEN, Param
from poleharness.plant import SimulatedPlant, outside
from poleharness.plugins.learners.dynamics_models import MODELS, DynamicsModel, NoModel, fit_gp, fit_linear, fit_network
from poleharness.plugins.learners.model_search import SearchResult, search_in_model
from poleharness.plugins.plants.lqr import discounted_lqr_gain, stabilisable
from poleharness.regulator import linear_force

#: The prefix of a `policy` that names a policy-search learner.
SEARCH = "search:"


@njit  # not cached: numba's cache cannot key on the `step_one` function argument
def recorded_linear_trial(step_one, p, bounds, gains, bias, limit, state, max_steps, states, forces):
    """A trial of u = gains . x + bias (`linear_force`), clipped to +-limit when limit > 0,
    recording the state before each step in `states[i]`, the force in `forces[i]` and the last
    state in `states[steps]`: (steps, collapsed)."""
    n = len(state)
    for steps in range(1, max_steps + 1):
        u = linear_force(gains, bias, 0.0, state)
        if limit > 0.0:
            u = min(max(u, -limit), limit)
        for j in range(n):
            states[steps - 1, j] = state[j]
        forces[steps - 1] = u
        state = step_one(state, u, p)
        if outside(state, bounds):
            for j in range(n):
                states[steps, j] = state[j]
            return steps, True
    for j in range(n):
        states[max_steps, j] = state[j]
    return max_steps, False


class ModelBased(OnlineLearner):
    """After every trial: a model of all transitions, a regulator from it; the first trial explores."""

    name = "model-based"
    description = __doc__
    default_start = "perturbed-barto"
    default_max_steps = 90_000  # 1800 s, the policy-search comparison's success (section 6.4)
    default_max_trials = 100
    parameters = (
        Param("explore_sd", 10.0, "sd of the exploring trials' random force, N", low=0.0, low_open=True, high=1e6,
              source="authors: Barto et al. 1983 (the cart-pole task's 10 N force)"),
        Param("model", "linear", "dynamics model: linear (least squares on (x, u, 1)), gp (a Gaussian process with "
              "that mean) or network", kind=str, choices=MODELS,
              source="harness: the simplest model that can regulate near upright (the affine model the gp "
                     "builds on)"),
        Param("policy", "lqr", "how the regulator comes from the model: lqr, or search:NAME (policy search inside "
              "the model with the registered policy-search learner NAME, e.g. search:cma-es)", kind=str,
              source="harness: LQR is exact for the linear model's quadratic cost (eq 4.11)"),
        Param("control_cost", 1.0, "F of the LQR cost x'x + F u^2", low=0.0, low_open=True, high=1e12,
              source="thesis: eq 4.11 (F = 1 with E = I, the lqr plant's defaults)"),
        Param("gamma", 1.0, "discount of the LQR cost (1: none)", low=0.0, low_open=True, high=1.0,
              source="harness: undiscounted, so the regulator also returns the trolley to the centre"),
        Param("min_transitions", 12, "fewer transitions than this: explore again", kind=int, low=1, high=10**9,
              source="harness: twice the n + 2 = 6 unknowns per state variable on the cart-pole"),
        Param("max_condition", 1e10, "a design matrix with a larger condition number is ill-conditioned: explore "
              "again", low=1.0, high=1e300,
              source="harness: far above what the exploring trials give, far below rank deficiency"),
        Param("force_limit", 0.0, "every command is clipped to +-force_limit (0: no clip), e.g. the rig's "
              "0.4 N m", low=0.0, high=1e12,
              source="harness: off, as on the barto plant, whose force is unbounded"),
        Param("gp_points", 200, "model gp: at most this many transitions (evenly spaced) in the GP", kind=int,
              low=2, high=5000, source="harness: a subset of data for speed (M^3 per likelihood evaluation)"),
        Param("gp_iterations", 50, "model gp: L-BFGS-B iterations of the hyperparameter fit", kind=int, low=1,
              high=10**6, source="harness: the fit of 7 log hyperparameters settles well within this"),
        Param("net_hidden", 5, "model network: hidden tanh nodes", kind=int, low=0, high=MAX_HIDDEN,
              source="harness: 5 as the thesis's default network (section 3.9.2)"),
        Param("net_optimizer", "scg", "model network: the registered optimizer that trains it", kind=str,
              source="thesis: section 3.9.5 (scaled conjugate gradient, section 3.7.2, among the candidates it "
                     "recommends)"),
        Param("net_iterations", 200, "model network: optimizer iterations per fit", kind=int, low=1, high=10**7,
              source="harness: warm-started from the previous fit, a few hundred iterations suffice"),
        Param("net_points", 2000, "model network: at most this many transitions (evenly spaced) in training",
              kind=int, low=2, high=10**7, source="harness: bounds each fit's cost on a long trial's data"),
        Param("net_alpha", 0.01, "model network: weight decay of the sum-of-squares error", low=0.0, high=1e6,
              source="harness: a little, against over-fitting the tens of transitions of the first trial"),
        Param("search_evaluations", 2000, "policy search: at most this many model rollouts per search", kind=int,
              low=1, high=10**7,
              source="harness: many times the trials the policy-search learners need on the plant "
                     "(results/control/policy-search-table.md)"),
        Param("search_horizon", 3000, "policy search: a rollout lasting this many steps ends the search", kind=int,
              low=1, high=10**7,
              source="harness: 60 s of the model: a linear closed loop that survives it grows by at most 12x "
                     "per 3000 steps"),
    )

    def __init__(self, plant, rng, flops, registry=None, **overrides) -> None:
        super().__init__(plant, rng, flops, registry, **overrides)
        self.n = len(plant.state_names)
        self.searcher = self._searcher_class()
        q = self.params
        if q["model"] == "network":
            self.optimizer = self._lookup("net_optimizer", "optimizers")()
            self.net = Network(self.n + 1, q["net_hidden"], self.n, "tanh", "linear", "full")
            self._net_w = self.net.initial_weights(self.rng)
        self.U: np.ndarray | None = None
        self.bias = 0.0
        self.model: DynamicsModel | None = None
        self.search: SearchResult | None = None
        self.reasons: list[str] = []
        self._chunks: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []  # (x, u, x') of finished trials
        self._trial: list[tuple[np.ndarray, float, np.ndarray]] = []
        self._x: np.ndarray | None = None
        self._u = 0.0
        self._recorded: tuple[np.ndarray, np.ndarray, int] | None = None
        self.trials = 0
        self._prepared = False

    def _lookup(self, param: str, kind: str, name: str | None = None):
        """The registered `kind` entry that parameter `param` names (or `name`), or a one-line error."""
        where = f"parameter {param!r} of learner {self.name!r}"
        name = self.params[param] if name is None else name
        if self.registry is None:
            raise HarnessError(f"{where}: no registry to look up {name!r} in")
        try:
            return self.registry.get(kind, name)
        except HarnessError as err:
            raise HarnessError(f"{where}: {err}") from None

    def _searcher_class(self) -> type[PolicySearchLearner] | None:
        """The policy-search learner `policy` names (None for lqr), or a one-line error."""
        policy = self.params["policy"]
        if policy == "lqr":
            return None
        where = f"parameter 'policy' of learner {self.name!r}"
        if not policy.startswith(SEARCH):
            raise HarnessError(f"{where}: {policy!r} is neither 'lqr' nor 'search:NAME' with NAME a policy-search "
                               f"learner{close_matches(policy, ['lqr', *self._searchers()])}")
        cls = self._lookup("policy", "learners", policy[len(SEARCH):])
        if not (isinstance(cls, type) and issubclass(cls, PolicySearchLearner)):
            raise HarnessError(f"{where}: learner {policy[len(SEARCH):]!r} is not a policy-search learner; choose "
                               f"{', '.join(self._searchers())}")
        return cls

    def _searchers(self) -> list[str]:
        """search:NAME for every registered policy-search learner (read from the registry's entries,
        so that a run's provenance does not list them as used)."""
        learners = {} if self.registry is None else self.registry.registered("learners")
        return [SEARCH + name for name, obj in sorted(learners.items())
                if isinstance(obj, type) and issubclass(obj, PolicySearchLearner)]

    # --- between trials ----------------------------------------------------------------------

    def _collect(self) -> None:
        """Move the last trial's transitions (step by step or from the kernel) into the data."""
        if self._trial:
            x = np.array([t[0] for t in self._trial])
            u = np.array([t[1] for t in self._trial])
            nxt = np.array([t[2] for t in self._trial])
            self._chunks.append((x, u, nxt))
            self._trial = []
        if self._recorded is not None:
            states, forces, steps = self._recorded
            self._chunks.append((states[:steps].copy(), forces[:steps].copy(), states[1:steps + 1].copy()))
            self._recorded = None

    def _fit(self, x: np.ndarray, u: np.ndarray, nxt: np.ndarray) -> DynamicsModel:
        """The model `model` of the transitions (raises `NoModel`)."""
        q = self.params
        if q["model"] == "linear":
            return fit_linear(x, u, nxt, q["max_condition"], self.flops)
        if q["model"] == "gp":
            return fit_gp(x, u, nxt, q["max_condition"], q["gp_points"], q["gp_iterations"], self.flops)
        fit_linear(x, u, nxt, q["max_condition"], self.flops)  # the same conditioning test as the others
        model = fit_network(x, u, nxt, self.net, self._net_w, self.optimizer, q["net_points"], q["net_iterations"],
                            q["net_alpha"], self.flops)
        self._net_w = model.w.copy()
        return model

    def _lqr(self, model: DynamicsModel) -> np.ndarray:
        """The LQR gain of the model's linearisation (raises `NoModel`)."""
        n = self.n
        A, B = model.linearisation()
        if not (np.all(np.isfinite(A)) and np.all(np.isfinite(B))):
            raise NoModel("the model's linearisation is not finite")
        if not stabilisable(A, B):
            raise NoModel("the identified (A, B) is not stabilisable")
        self.flops.charge(30 * n**3)
        try:
            U = discounted_lqr_gain(A, B, np.eye(n), np.array([[self.params["control_cost"]]]), self.params["gamma"])
        except (ValueError, np.linalg.LinAlgError) as exc:
            raise NoModel(f"no Riccati solution for the identified model: {exc}") from None
        U = U.ravel()
        if not (np.all(np.isfinite(U)) and np.abs(np.linalg.eigvals(A + B @ U[None, :])).max() < 1.0):
            raise NoModel("the gain does not stabilise the identified model")
        return U

    def _search(self, model: DynamicsModel) -> tuple[np.ndarray, float]:
        """(k, b) of the longest model rollout of a fresh policy search (raises `NoModel`)."""
        q = self.params
        searcher = self.searcher(self.plant, np.random.default_rng(self.rng.integers(2**63)), self.flops,
                                 self.registry)
        x0 = self._chunks[-1][0][0]
        self.search = search_in_model(searcher, model, x0, self.plant.bounds, q["search_horizon"],
                                      q["search_evaluations"], q["force_limit"], self.flops)
        if self.search.params is None:
            raise NoModel(f"policy search in the model ({q['policy']}) proposed nothing")
        if not self.search.reached:
            self.reasons.append(f"policy search in the model: no rollout lasted "
                                f"search_horizon={q['search_horizon']} steps (the longest, {self.search.steps}, "
                                f"in {self.search.evaluations} rollouts, runs)")
        gains, bias = searcher.regulator.weights(self.search.params)
        return gains, bias

    def _regulator(self) -> tuple[np.ndarray, float] | None:
        """The gains and bias derived from the model of all data so far, or None (and a reason)."""
        if not self._chunks:
            self.reasons.append("no transitions yet")
            return None
        x = np.concatenate([c[0] for c in self._chunks])
        u = np.concatenate([c[1] for c in self._chunks])
        nxt = np.concatenate([c[2] for c in self._chunks])
        keep = np.isfinite(u) & np.all(np.isfinite(x), axis=1) & np.all(np.isfinite(nxt), axis=1)
        x, u, nxt = x[keep], u[keep], nxt[keep]
        if len(u) < self.params["min_transitions"]:
            self.reasons.append(f"{len(u)} transitions, fewer than min_transitions={self.params['min_transitions']}")
            return None
        try:
            self.model = self._fit(x, u, nxt)
            if self.searcher is None:
                return self._lqr(self.model), 0.0
            return self._search(self.model)
        except NoModel as why:
            self.reasons.append(str(why))
            return None

    def _prepare(self) -> None:
        """Between trials, once: take in the last trial's data and derive the next regulator. The
        harness asks a compiled learner for its kernel before `start_trial`, so both call this;
        the second call of a trial (nothing acted since) does nothing."""
        if self._prepared:
            return
        self._collect()
        if self.trials > 0:
            regulator = self._regulator()
            self.U, self.bias = (None, 0.0) if regulator is None else regulator
        self.trials += 1
        self._prepared = True

    def start_trial(self, state: np.ndarray) -> None:
        self._prepare()
        self._x = None

    def policy_parameters(self) -> np.ndarray | None:
        """The trial's regulator (k, b) (b = 0 for LQR; None while exploring)."""
        return None if self.U is None else np.append(self.U, self.bias)

    # --- within a trial ------------------------------------------------------------------------

    @property
    def _act_flops(self) -> int:
        return dot(self.n) + 1 + (2 if self.params["force_limit"] > 0.0 else 0)

    def act(self, state: np.ndarray) -> float:
        self._prepared = False
        x = np.array(state, dtype=np.float64)
        limit = self.params["force_limit"]
        if self.U is None:
            self.flops.charge(1 + (2 if limit > 0.0 else 0))
            u = float(self.params["explore_sd"] * self.rng.standard_normal())
        else:
            self.flops.charge(self._act_flops)
            u = float(linear_force(self.U, self.bias, 0.0, x))
        if limit > 0.0:
            u = min(max(u, -limit), limit)
        self._x, self._u = x, u
        return u

    def learn(self, reward: float, next_state: np.ndarray, failed: bool) -> None:
        if self._x is not None:
            self._trial.append((self._x, self._u, np.array(next_state, dtype=np.float64)))

    def trial_kernel(self, plant: SimulatedPlant) -> TrialKernel | None:
        """A compiled regulated trial (None while exploring: those run step by step)."""
        self._prepare()
        if self.U is None:
            return None
        step_one, p, bounds, gains, bias = type(plant).step_one, plant.p, plant.bounds, self.U.copy(), self.bias
        limit, n = self.params["force_limit"], self.n

        def run(state: np.ndarray, max_steps: int) -> tuple[int, bool]:
            states, forces = np.empty((max_steps + 1, n)), np.empty(max_steps)
            steps, collapsed = recorded_linear_trial(step_one, p, bounds, gains, bias, limit, tuple(state), max_steps,
                                                     states, forces)
            self._recorded = (states, forces, int(steps))
            self._prepared = False
            return int(steps), bool(collapsed)

        return TrialKernel(run, self._act_flops)


@hookimpl
def register_learners(register) -> None:
    register(ModelBased)
