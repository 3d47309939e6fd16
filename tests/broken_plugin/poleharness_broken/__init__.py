"""poleharness-broken: entries that each break one rule of docs/plugins.md on purpose.

| entry                 | breaks                                              | `check plugin` fails |
|-----------------------|-----------------------------------------------------|----------------------|
| learner `unseeded`    | draws its proposals from an unseeded generator      | determinism          |
| learner `undercharger`| its act() charges 4 flops a step, its kernel says 8 | declared-flops       |
| learner `raiser`      | raises in act() at its fifth step                   | runs                 |
| optimizer `overspender` | adds to the flop counter's `_spent` itself        | budget, flop-ledger  |
| task `nan-targets`    | returns NaN targets                                 | data, finite         |
"""

from __future__ import annotations

import numpy as np

from poleharness import hookimpl
from poleharness.budget import axpy, dot
from poleharness.learner import OnlineLearner, PolicySearchLearner, TrialKernel
from poleharness.optimizer import Optimizer
from poleharness.regulator import linear_force, linear_trial
from poleharness.task import TrainingTask

GAINS = np.array([-19.0, -7.0, 1.0, 2.0])  # table B.4


class Unseeded(PolicySearchLearner):
    """Random search that ignores the run's generator: its runs cannot be repeated."""

    name = "unseeded"
    description = "Broken on purpose: random search from an unseeded generator"

    def propose(self) -> np.ndarray:
        self.flops.charge(2 * self.n_params)
        return 10.0 * np.random.default_rng().standard_normal(self.n_params)  # wrong: use self.rng

    def tell(self, params: np.ndarray, steps: int) -> None:
        """Learns nothing."""


class Undercharger(OnlineLearner):
    """The table B.4 regulator whose act() charges half of what its kernel declares."""

    name = "undercharger"
    description = "Broken on purpose: act() charges 4 flops a step, its trial kernel declares 8"
    parameters = ()
    default_start = "perturbed-barto"

    def act(self, state: np.ndarray) -> float:
        self.flops.charge(4)  # wrong: the step costs dot(4) + 1 = 8
        return linear_force(GAINS, 0.0, 0.0, state)

    def trial_kernel(self, plant) -> TrialKernel:
        def run(state, max_steps):
            steps, collapsed, _ = linear_trial(type(plant).step_one, plant.p, plant.bounds, GAINS, 0.0, 0.0,
                                               tuple(state), max_steps)
            return steps, collapsed

        return TrialKernel(run, dot(4) + 1)


class Raiser(OnlineLearner):
    """A learner whose act() raises at its fifth step."""

    name = "raiser"
    description = "Broken on purpose: raises in act() at its fifth step"
    parameters = ()
    default_start = "perturbed-barto"

    def __init__(self, plant, rng, flops, registry=None, **overrides) -> None:
        super().__init__(plant, rng, flops, registry, **overrides)
        self.steps = 0

    def act(self, state: np.ndarray) -> float:
        self.steps += 1
        if self.steps == 5:
            raise RuntimeError("the raiser raises at step 5")
        self.flops.charge(dot(4))
        return linear_force(GAINS, 0.0, 0.0, state)


class Overspender(Optimizer):
    """Steepest descent that adds its arithmetic to the counter's private total instead of charging
    it (`spent` is read-only, so it has to write `_spent`: a determined cheat)."""

    name = "overspender"
    description = "Broken on purpose: adds to flops.spent itself instead of calling charge()"

    def iterate(self, objective, w0):
        w = w0
        f, g = objective.f_and_grad(w)
        yield w, f
        while True:
            objective.flops._spent += 100 * axpy(w.size)  # wrong: bypasses the budget
            w = w - 0.01 * g
            f, g = objective.f_and_grad(w)
            yield w, f


class NanTargets(TrainingTask):
    """A regression task whose targets are NaN."""

    name = "nan-targets"
    description = "Broken on purpose: its targets are NaN"

    def data(self) -> tuple[np.ndarray, np.ndarray]:
        x = np.linspace(-1.0, 1.0, 11)[:, None]
        return x, np.full_like(x, np.nan)


@hookimpl
def register_learners(register) -> None:
    register(Unseeded)
    register(Undercharger)
    register(Raiser)


@hookimpl
def register_optimizers(register) -> None:
    register(Overspender)


@hookimpl
def register_tasks(register) -> None:
    register(NanTargets)
