"""Why bptt does not dock the lorry (results/control/lorry-bptt.md): on a tuning seed (30002, never
reported), identify the model as the learner does, then measure (1) the model's open-loop drift
from the plant under random steering, (2) the BPTT gradient's norm at the controller's initial
weights against the rollout's length, (3) how the initial controller's whole trials in the model
end. Run: `.venv/bin/python scripts/bptt_lorry_diagnosis.py [SEED]`."""

from __future__ import annotations

import sys

import poleharness  # noqa: F401 (first: importing it pins the floating-point environment before numpy)

# isort: split
import numpy as np

from poleharness.budget import FlopCounter
from poleharness.plugins.learners.bptt import BPTT, RolloutObjective, _forward, rollout
from poleharness.plugins.plants.lorry import Lorry
from poleharness.registry.manager import Registry


def explored(seed: int, **overrides) -> BPTT:
    """A bptt learner (`overrides` its parameters) that has recorded its random-action trials
    from the random start, as in a run, and trained nothing yet."""
    plant, rng = Lorry(), np.random.default_rng(seed)
    learner = BPTT(plant, rng, FlopCounter(), Registry.load(strict=True), **overrides)
    while len(learner.transitions) < learner.params["model_transitions"]:
        x = plant.starts["random"].draw(rng, 1)
        learner.start_trial(x)
        while not (plant.failed(x) or plant.at_goal(x)):
            u = learner.act(x)
            x_next = plant.step(x, u)
            learner.learn(0.0, x_next, plant.failed(x_next))
            x = x_next
    return learner


def identified(seed: int) -> BPTT:
    """`explored`, then its model (and a one-iteration controller) trained."""
    learner = explored(seed, controller_iterations=1)
    learner._train()
    return learner


def main(seed: int) -> None:
    learner = identified(seed)
    plant, c, s, rng = learner.plant, learner.c, learner.s, np.random.default_rng(seed + 1)
    for _ in range(5):
        x = plant.starts["random"].draw(rng, 1)
        model_x, drift = x.copy(), []
        while len(drift) < 300:
            u = learner.limit * rng.uniform(-1.0, 1.0)
            x = plant.step(x, u)
            z = (model_x - c) / s
            dz, _ = _forward(learner.model, learner.wm, np.append(z, u / learner.limit)[None, :])
            model_x = c + s * (z + dz[0])
            if plant.failed(x):
                break
            drift.append(np.abs(model_x - x))
        print(f"open loop, |model - plant| (x, y, theta_s, phi) after {len(drift)} steps: {np.round(drift[-1], 3)}")
    w0 = learner.controller.initial_weights(np.random.default_rng(1))
    x0 = np.array([125.0, 10.0, 0.3, 0.0]) + np.random.default_rng(2).normal(0, [10, 10, 0.2, 0], (4, 4))
    for horizon in (25, 50, 100, 200, 400, 800):
        objective = RolloutObjective(learner.controller, learner.model, learner.wm, (x0 - c) / s, horizon,
                                     learner.q * s**2, (learner.target - c) / s, "final", None, FlopCounter())
        f, g = objective.f_and_grad(w0)
        print(f"horizon {horizon}: final error {f:.3g}, |dE/dw| {np.linalg.norm(g):.3g}")
    r = rollout(learner.controller, w0, learner.model, learner.wm, (x0 - c) / s, 1500, True, learner._ended(c, s))
    print("whole trials at the initial weights: steps", np.sum(r.running, axis=0).astype(int),
          "final states", np.round(c + s * r.zs[-1], 2).tolist())


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 30002)
