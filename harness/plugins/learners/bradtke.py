"""Learners `bradtke-pi` and `bradtke-opt`: Bradtke's Q-learning for linear quadratic regulation
(section 4.2, eqs 4.14-4.19; Bradtke 1993, "Reinforcement learning applied to linear quadratic
regulation", NIPS 5).

Both represent the Q-function as a quadratic form of z = [x; u] (eq 4.19),
Q(x, u) = z^T H z = theta . phi(z), phi(z) the products z_i z_j for i <= j (so H_ii = theta_ii,
H_ij = H_ji = theta_ij / 2): p = (n + 1)(n + 2)/2 parameters (15 on the 4-state plant). The cost
of a step is c = -reward (the `lqr` plant reports -r(x, u) of eq 4.11). The policy is linear,
u = U x (eq 4.10), and acting adds exploration noise: u_t = U x_t + `noise` * N(0, 1), drawn
from the run's generator.

The Bellman equation of Q_U (eq 4.14 with v_U(x') = Q_U(x', U x')) makes every transition
(x_t, u_t, c_t, x_{t+1}) one linear equation in theta:

    c_t = theta . (phi(x_t, u_t) - gamma phi(x_{t+1}, U x_{t+1})) = theta . psi_t,

(at a collapse, psi_t = phi(x_t, u_t): nothing follows). theta is estimated by recursive least
squares, as Bradtke does, from theta = 0 and P = `rls_p0` I — in its QR (square-root) form
(Haykin, "Adaptive Filter Theory", QR-RLS): the information matrix I/p0 + sum psi psi^T is kept
as R^T R with R upper triangular, and R^T b = sum c psi; each transition appends the row
[psi, c] to [R | b] and re-triangularises (Givens rotations, `givens_append`), and
theta = R^-1 b. It gives the estimate of the textbook update (k = P psi / (1 + psi^T P psi),
theta += k e, P -= k psi^T P) without that update's loss of precision: the features of the
plant's small states are 1e-4 and below, so the prior's weight 1/p0 must be tiny (see `rls_p0`),
and the textbook P update then loses every digit. A transition with a non-finite number is not
learned from.

- `bradtke-pi`, policy-based Q-learning (eq 4.16 as a least-squares problem, Bradtke's
  "policy iteration"): U is held fixed while RLS estimates H_U from `evaluation_steps`
  transitions (counted across trials; each policy's RLS starts afresh), then improved by eq
  4.17, U_{k+1} = -(H^22)^-1 H^21, and the next evaluation begins. Bradtke proves convergence
  to U* from a stabilising U_0 given enough exploration; the default U_0 is table B.4's
  gains (stabilising on the `lqr` plant's default, the linearised cart-pole). Each U_k is kept
  in `history`.
- `bradtke-opt`, optimizing Q-learning (eq 4.15): the target's min over a of Q_t(x_{t+1}, a) is
  Q_t(x_{t+1}, U_t x_{t+1}) with U_t = -(H^22)^-1 H^21 of the current estimate, and the policy
  acted on is U_t, recomputed after every update (the thesis: "the best policy after each update
  of the optimizing Q-function is found"); one RLS runs over the whole run (optionally with a
  forgetting factor, `forgetting`: R is scaled by sqrt(lambda) before each row, a flop per
  entry). The first `warmup_steps` transitions hold the starting policy fixed, so the estimate
  starts as that policy's Q rather than as one fitted to a single transition. Bradtke found
  this only locally convergent.

Eq 4.17 needs H^22 > 0 (Q convex in u); when the estimate's H^22 is not positive (or the new
gains are not finite), U is kept and the refusal counted in `kept`. The discount gamma is the
plant's (`gamma` of `lqr`) unless given; on a plant without one, 0.95 (table 2.1).

Starting policy (`initial`): `table-b4` (k = (-19, -7, 1, 2), on a 4-state plant; zero gains
elsewhere), `zero`, or `optimal` (the plant's U*, for experiments started near the solution;
only a plant with `optimal_gain`, i.e. `lqr`); each gain is then multiplied by
(1 + `perturbation` N(0, 1)), drawn from the run's generator.

Flops, with p the parameter count and n the state size (poleharness.budget counts): acting,
dot(n) + 2 (U x, noise times sigma, the sum); learning, the features of both z's 2 (p + 1) and
U x' dot(n), psi 2p, and the QR update of the appended row by p Givens rotations, each a root,
two divisions and 6 flops per column of the remaining rows: sum_i (3 + 6 (p + 1 - i)) =
3p(p + 2) + 3p (`rls_flops`); an improvement, the back-substitution for theta p^2 and U n + 1
(`improve_flops`); bradtke-opt improves after every step.
"""

from __future__ import annotations

import math

import numpy as np
import scipy.linalg
from numba import njit

from poleharness import hookimpl
from poleharness.budget import dot
from poleharness.errors import HarnessError
from poleharness.learner import OnlineLearner
from poleharness.params import Param

#: Table B.4's gains on (theta, theta_dot, x, x_dot), u = k . s.
TABLE_B4 = (-19.0, -7.0, 1.0, 2.0)
DEFAULT_GAMMA = 0.95


def n_features(n: int) -> int:
    """p = (n + 1)(n + 2)/2: the upper triangle of H for z of size n + 1."""
    return (n + 1) * (n + 2) // 2


@njit(cache=True)
def features(x: np.ndarray, u: float) -> np.ndarray:
    """phi(z): z_i z_j for i <= j, row by row of the upper triangle (numpy's triu_indices order)."""
    n = x.shape[0] + 1
    z = np.empty(n)
    z[: n - 1] = x
    z[n - 1] = u
    out = np.empty(n * (n + 1) // 2)
    k = 0
    for i in range(n):
        for j in range(i, n):
            out[k] = z[i] * z[j]
            k += 1
    return out


@njit(cache=True)
def givens_append(Rb: np.ndarray, row: np.ndarray) -> None:
    """Re-triangularise [Rb; row] in place by Givens rotations (Rb p x (p + 1) upper triangular in
    its first p columns; `row` is overwritten): the QR-RLS update of one transition."""
    p = Rb.shape[0]
    for i in range(p):
        if row[i] == 0.0:
            continue
        r = math.hypot(Rb[i, i], row[i])
        c, s = Rb[i, i] / r, row[i] / r
        for j in range(i, p + 1):
            a, b = Rb[i, j], row[j]
            Rb[i, j] = c * a + s * b
            row[j] = c * b - s * a


def quadratic_matrix(theta: np.ndarray, size: int) -> np.ndarray:
    """H (symmetric) from theta: H_ii = theta_ii, H_ij = H_ji = theta_ij / 2."""
    H = np.zeros((size, size))
    H[np.triu_indices(size)] = theta
    return (H + H.T) / 2.0


def greedy_gain(theta: np.ndarray, n: int) -> np.ndarray | None:
    """U = -(H^22)^-1 H^21 (eq 4.17), or None when H^22 is not positive or U not finite."""
    H = quadratic_matrix(theta, n + 1)
    h22 = H[n, n]
    if not (h22 > 0.0):
        return None
    U = -H[n, :n] / h22
    return U if np.all(np.isfinite(U)) else None


def rls_flops(p: int, n: int) -> int:
    """One recursive least-squares step of p parameters, n states (module docstring)."""
    return 2 * (p + 1) + dot(n) + 2 * p + 3 * p * (p + 2) + 3 * p


def improve_flops(n: int) -> int:
    """theta by back-substitution, then eq 4.17."""
    return n_features(n) ** 2 + n + 1


class QuadraticRls:
    """The recursive least-squares estimate of theta in c = theta . psi, in QR form: R (upper
    triangular) and b with R^T R = I/p0 + sum psi psi^T and R^T b = sum c psi, one row appended
    and re-triangularised per transition (module docstring)."""

    def __init__(self, n: int, p0: float) -> None:
        self.n, self.p0 = n, p0
        self.reset()

    def reset(self) -> None:
        p = n_features(self.n)
        self.Rb = np.hstack([np.eye(p) / math.sqrt(self.p0), np.zeros((p, 1))])
        self.seen = 0

    @property
    def theta(self) -> np.ndarray:
        p = self.Rb.shape[0]
        return scipy.linalg.solve_triangular(self.Rb[:, :p], self.Rb[:, p])

    def update(self, psi: np.ndarray, cost: float) -> bool:
        """One RLS step on c = theta . psi; False (nothing changed) for non-finite data."""
        if not (math.isfinite(cost) and np.all(np.isfinite(psi))):
            return False
        Rb = self.Rb.copy()
        givens_append(Rb, np.append(psi, cost))
        if not np.all(np.isfinite(Rb)):
            return False
        self.Rb = Rb
        self.seen += 1
        return True


_COMMON = (
    Param("noise", 1.0, "exploration noise: sd of the N(0, 1) force added to U x, N", low=0.0, high=1e6,
          source="harness: Bradtke adds exploration noise without a value the thesis gives; 1 N is the scale of "
                 "table B.4's force at the 0.05-0.1 starts"),
    Param("gamma", None, "discount (eq 4.12); None: the plant's gamma, else 0.95", low=0.0, high=1.0,
          high_open=True, optional=True, source="thesis: table 2.1 (0.95, the ACE's, when the plant has no gamma)"),
    Param("rls_p0", 1e20, "initial RLS covariance P = rls_p0 I (the prior's weight is 1/rls_p0)", low=0.0,
          low_open=True, high=1e30,
          source="harness: the prior must weigh far less than the information of the states' smallest "
                 "features ((1e-4)^2 a transition); chosen after a sweep on seeds 20000-20009, none reported "
                 "(tasks/control/bradtke-tuning.toml; its results: results/control/bradtke-tuning.md); its "
                 "criterion, U's error, is not the trials-to-success rule of tasks/tuning/, so it is kept beside "
                 "the reported task files"),
    Param("initial", "table-b4", "starting policy: table-b4, zero or optimal (the plant's U*)", kind=str,
          choices=("table-b4", "zero", "optimal"),
          source="thesis: table B.4 (its gains; zero and optimal for experiments)"),
    Param("perturbation", 0.0, "each starting gain times (1 + perturbation N(0, 1))", low=0.0, high=1e3,
          source="harness: none; experiments perturb the start"),
)


class BradtkeBase(OnlineLearner):
    """What both Bradtke learners share: the quadratic Q, RLS, exploration, the starting policy."""

    default_start = "random"
    default_max_steps = 1000
    default_max_trials = 20

    def __init__(self, plant, rng, flops, registry=None, **overrides) -> None:
        super().__init__(plant, rng, flops, registry, **overrides)
        q = self.params
        self.n = len(plant.state_names)
        plant_gamma = plant.params.get("gamma") if hasattr(plant, "params") else None
        self.gamma = (q["gamma"] if q["gamma"] is not None
                      else (plant_gamma if plant_gamma is not None else DEFAULT_GAMMA))
        self.U = self._initial_gain()
        self.history: list[np.ndarray] = [self.U.copy()]
        self.kept = 0
        self.rls = QuadraticRls(self.n, q["rls_p0"])
        self._p = n_features(self.n)
        self.act_flops = dot(self.n) + 2
        self._x: np.ndarray | None = None
        self._u = 0.0

    def _initial_gain(self) -> np.ndarray:
        q = self.params
        if q["initial"] == "optimal":
            optimal = getattr(self.plant, "optimal_gain", None)
            if optimal is None:
                raise HarnessError(f"learner {self.name!r}: initial=optimal needs a plant that knows its U* "
                                   f"(lqr); plant {self.plant.name!r} does not")
            U = np.asarray(optimal(), dtype=np.float64).ravel()
        elif q["initial"] == "table-b4" and self.n == 4:
            U = np.array(TABLE_B4)
        else:
            U = np.zeros(self.n)
        if q["perturbation"] > 0.0:
            U = U * (1.0 + q["perturbation"] * self.rng.standard_normal(self.n))
        return U

    def start_trial(self, state: np.ndarray) -> None:
        self._x = None  # no transition spans two trials

    def policy_parameters(self) -> np.ndarray:
        """The gains U (u = U x), recorded as each trial's `policy`."""
        return self.U.copy()

    def act(self, state: np.ndarray) -> float:
        self.flops.charge(self.act_flops)
        x = np.asarray(state, dtype=np.float64)
        u = float(self.U @ x + self.params["noise"] * self.rng.standard_normal())
        self._x, self._u = x.copy(), u
        return u

    def _psi(self, next_state: np.ndarray, failed: bool, U: np.ndarray) -> np.ndarray:
        phi = features(self._x, self._u)
        if failed:
            return phi
        following = np.asarray(next_state, dtype=np.float64)
        return phi - self.gamma * features(following, float(U @ following))

    def _improve(self) -> None:
        self.flops.charge(improve_flops(self.n))
        U = greedy_gain(self.rls.theta, self.n)
        if U is None:
            self.kept += 1
        else:
            self.U = U


class BradtkePI(BradtkeBase):
    """Policy-based Q-learning (Bradtke 1993): RLS estimate of H_U, then U <- -(H22)^-1 H21 (eq 4.17), repeated."""

    name = "bradtke-pi"
    description = __doc__
    parameters = _COMMON + (
        Param("evaluation_steps", 100, "transitions RLS estimates each policy's H_U from before eq 4.17 improves it",
              kind=int, low=1, high=10**9,
              source="harness: Bradtke's schedule is not in the thesis; 100 is several times the 15 unknowns of H "
                     "on the 4-state plant"),
    )

    def learn(self, reward: float, next_state: np.ndarray, failed: bool) -> None:
        if self._x is None:
            return
        self.flops.charge(rls_flops(self._p, self.n))
        self.rls.update(self._psi(next_state, failed, self.U), -reward)
        if self.rls.seen >= self.params["evaluation_steps"]:
            self._improve()
            self.history.append(self.U.copy())
            self.rls.reset()


class BradtkeOpt(BradtkeBase):
    """Optimizing Q-learning (eq 4.15) with the quadratic Q: the greedy U of the estimate after every RLS update."""

    name = "bradtke-opt"
    description = __doc__
    parameters = _COMMON + (
        Param("warmup_steps", 100, "transitions that first estimate the starting policy's Q (U held fixed)", kind=int,
              low=0, high=10**9,
              source="harness: the Q estimate starts as the starting policy's (bradtke-pi's evaluation_steps); "
                     "from theta = 0 the first greedy policies are those of one or two transitions"),
        Param("forgetting", 1.0, "RLS forgetting factor lambda (1: none): older transitions weigh lambda^age",
              low=0.0, low_open=True, high=1.0,
              source="harness: none, Bradtke's plain RLS; < 1 lets the estimate follow the changing target policy"),
    )

    def learn(self, reward: float, next_state: np.ndarray, failed: bool) -> None:
        if self._x is None:
            return
        self.flops.charge(rls_flops(self._p, self.n) + self._p * (self._p + 1))
        if self.params["forgetting"] < 1.0:
            self.rls.Rb *= math.sqrt(self.params["forgetting"])
        if (self.rls.update(self._psi(next_state, failed, self.U), -reward)
                and self.rls.seen >= self.params["warmup_steps"]):
            self._improve()
            self.history.append(self.U.copy())


@hookimpl
def register_learners(register) -> None:
    register(BradtkePI)
    register(BradtkeOpt)


def convergence_table(summary_csv: str) -> str:
    """The markdown table of |U_k - U*| / |U*| against the policy-improvement step k (the trial's
    number; trial k records U_k) from a bench's control-summary.csv: per label, the median over
    seeds and the largest, and the trials that collapsed. U* is the run's plant's
    (`Lqr.optimal_gain`, from the document's plant parameters)."""
    from collections import defaultdict
    from pathlib import Path

    from poleharness.bench.summaries import read_summary
    from poleharness.plugins.plants.lqr import Lqr
    from poleharness.results import read

    root = Path(summary_csv).parent
    errors: dict[str, dict[int, list[float]]] = defaultdict(lambda: defaultdict(list))
    collapses: dict[str, int] = defaultdict(int)
    seeds: dict[str, list[int]] = defaultdict(list)
    for row in read_summary(Path(summary_csv)):
        doc = read(root / row["file"])
        plant = Lqr(**{k: v for k, v in doc["plant"]["params"].items() if v is not None})
        best = plant.optimal_gain().ravel()
        label = row["learner"]
        seeds[label].append(int(row["seed"]))
        for trial in doc["trials"]:
            U = np.array([math.nan if v is None else v for v in trial.get("policy", [math.nan] * best.size)])
            errors[label][trial["trial"]].append(float(np.linalg.norm(U - best) / np.linalg.norm(best)))
            collapses[label] += trial["ended"] == "collapse"
    labels = list(errors)
    steps = sorted({k for label in labels for k in errors[label]})
    head = "| k | " + " | ".join(f"{label}: median | max" for label in labels) + " |"
    lines = [head, "|---|" + "---|---|" * len(labels)]
    for k in steps:
        cells = []
        for label in labels:
            values = np.array(errors[label].get(k, [math.nan]))
            values = np.where(np.isnan(values), np.inf, values)
            cells += [f"{np.median(values):.2e}", f"{values.max():.2e}"]
        lines.append(f"| {k} | " + " | ".join(cells) + " |")
    notes = [f"- {label}: seeds {min(seeds[label])}-{max(seeds[label])}, {collapses[label]} collapsed trials"
             for label in labels]
    return "\n".join(lines + [""] + notes) + "\n"


if __name__ == "__main__":
    import sys

    print(convergence_table(sys.argv[1]), end="")
