"""Speed of `predictor` and `predictor-eb`: trials per second of a fixed short run, the compiled
search against the numpy search it replaces (the same results:
tests/plugins/learners/test_predictor_compiled_equivalence.py).

Not part of the default run (pyproject ignores tests/benchmarks). Run with

    .venv/bin/python -m pytest tests/benchmarks/test_predictor_speed_bench.py -p no:cacheprovider -o addopts=""

Cases (each a fresh run through `poleharness.engine.run.execute`, so the retraining after every trial,
the trials themselves and the harness's loop are included; max_steps 2000 keeps the plant's share
small):
- `pred-wd0`: `predictor` with weight_decay=0 (the thesis preset), seed 0, 80 trials;
- `pred-eb`: `predictor-eb` with its defaults, seed 0, 40 trials.
Sides: `compiled` (the default: `Predictor.search` and `Predictor.train` each in one compiled call)
and `numpy` (the search and the retraining through the `qp` and `bfgslnsrch` optimizer objects on
the numpy objectives, as before; forced by patching `compiled_search` and `compiled_training`). The
ratio compiled / numpy is in extra_info and the terminal summary (whose rates, labelled steps/s
there, are trials per second here); nothing asserts a wall time. The numba kernels are compiled
(or loaded from the cache) before timing.
"""

from __future__ import annotations

import time

import numpy as np
import pytest

from poleharness.budget import Budget, FlopCounter
from poleharness.engine.run import execute
from poleharness.engine.setup import RunSpec
from poleharness.nn.network import Network
from poleharness.plugins.learners.predictor import Predictor
from poleharness.plugins.learners.predictor_eb import PredictorEb
from poleharness.plugins.learners.predictor_kernels import kernels_ready
from poleharness.plugins.plants.barto import Barto
from poleharness.registry.manager import Registry

CASES = {
    "pred-wd0": ("predictor", {"weight_decay": 0.0}, 80),
    "pred-eb": ("predictor-eb", {}, 40),
}


@pytest.fixture(scope="module")
def registry() -> Registry:
    reg = Registry.load(strict=False, warn=lambda m: None)
    net = Network(5, 5, 1, "logsig")
    deadline = time.monotonic() + 300
    while not kernels_ready(net) and time.monotonic() < deadline:  # the helper compiling into numba's cache
        time.sleep(0.5)
    for cls in (Predictor, PredictorEb):  # load the kernels and run the agreement checks
        learner = cls(Barto(), np.random.default_rng(0), FlopCounter(), reg)
        assert learner.compiled_search and learner.compiled_training, "not compiled on this machine"
    return reg


@pytest.mark.parametrize("side", ["numpy", "compiled"])
@pytest.mark.parametrize("case", list(CASES))
def test_trials_per_second(benchmark, record_rate, registry, monkeypatch, case, side):
    learner, params, trials = CASES[case]
    if side == "numpy":
        for cls in (Predictor, PredictorEb):
            monkeypatch.setattr(cls, "compiled_search", property(lambda self: False))
        monkeypatch.setattr(Predictor, "compiled_training", property(lambda self: False))
    spec = RunSpec(plant="barto", learner=learner, budget=Budget(max_trials=trials, max_steps=2000), seed=0,
                   learner_params=params, stop_on_success=False)
    doc = benchmark.pedantic(lambda: execute(spec, registry, ["poleharness", "bench"]), rounds=3, iterations=1)
    assert len(doc["trials"]) == trials
    record_rate(benchmark, case, side, trials, reference="numpy")
