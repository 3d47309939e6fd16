"""The tuning of bptt's controller training on the lorry (results/control/lorry-bptt.md), on
tuning seeds only (30000-30009, never the reported 0-19): per seed, record the random-action
trials and fit the model once (`model_ignores` as given), then for each variant of the
controller's parameters train the controller from the same initial-weight draw and count how
many of 10 random starts (the plant's, seeded seed + 1) the trained controller docks on the plant
within 3000 steps. Prints one line a variant: the seed, the variant, its training time, the
dockings, and each lesson's (initial error, final error, stop reason).
Run: `.venv/bin/python scripts/bptt_lorry_tuning.py SEEDS VARIANTS [MODEL]`, e.g.
`... 30000,30001 '[{"lessons": 5, "controller_iterations": 40, "controller_output_scale": 0.1}]'
'{"model_ignores": ""}'` (SEEDS comma-separated; VARIANTS a JSON list of parameter maps; MODEL a
JSON map of the model's parameters, default the learner's)."""

from __future__ import annotations

import json
import sys
import time
from types import MappingProxyType

import poleharness  # noqa: F401 (first: importing it pins the floating-point environment before numpy)

# isort: split
import numpy as np
from bptt_lorry_diagnosis import explored

from poleharness.plugins.learners.bptt import BPTT

STARTS, MAX_STEPS = 10, 3000


def dockings(learner: BPTT, seed: int) -> int:
    """How many of STARTS random starts (seeded seed + 1) the trained controller docks."""
    plant, rng, docked = learner.plant, np.random.default_rng(seed + 1), 0
    for _ in range(STARTS):
        x = plant.starts["random"].draw(rng, 1)
        for _ in range(MAX_STEPS):
            x = plant.step(x, learner.act(x))
            if plant.failed(x) or plant.at_goal(x):
                docked += plant.at_goal(x) and not plant.failed(x)
                break
    return docked


def main(seeds: list[int], variants: list[dict], model: dict) -> None:
    for seed in seeds:
        learner = explored(seed, **model)
        recorded = learner._fit_model()
        for variant in variants:
            learner.params = MappingProxyType({**learner.params, **variant})
            learner.rng = np.random.default_rng(seed + 7)  # the same initial weights for every variant
            began = time.time()
            learner._fit_controller(recorded)
            lessons = [(round(a), round(b), stop) for a, b, stop in learner.training["lessons"]]
            print(seed, variant, f"{time.time() - began:.0f} s, docked {dockings(learner, seed)} of {STARTS}", lessons,
                  flush=True)


if __name__ == "__main__":
    main([int(s) for s in sys.argv[1].split(",")], json.loads(sys.argv[2]),
         json.loads(sys.argv[3]) if len(sys.argv) > 3 else {})
