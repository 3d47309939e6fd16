"""Speed of the `bayesopt` learner: one fixed short run (seed 11, 130 trials of the policy-search
comparison's spec: barto, perturbed-barto start, 90,000-step trials; the GP reaches max_points,
100 points, at trial 101, so the last 30 trials are at the cost's plateau, where the long runs
spend their time) three ways, side by side in the same process.

- `before`: the algorithm before the cheaper arithmetic: `refit_every = 1`, and L-BFGS-B through
  `scipy.optimize.minimize` (patched in for the module's `lbfgsb`; the same iterates bit for bit,
  which tests/plugins/learners/test_bayesopt_speedup_equivalence.py checks);
- `refit-1`: `refit_every = 1` with the module's own L-BFGS-B loop (the same trials as `before`:
  only the wrappers' overhead is gone);
- `default`: the default parameters (`refit_every = 4`; other trials).

Not part of the default run (pyproject ignores tests/benchmarks). Run with

    .venv/bin/python -m pytest tests/benchmarks/test_bayesopt_speed_bench.py -p no:cacheprovider -o addopts=""

The rates are trials per second (the conftest's "steps" of this case are trials), with each
side's ratio to `before` in extra_info and the terminal summary. Nothing asserts a wall time.
"""

from __future__ import annotations

import pytest
from scipy.optimize import minimize

from poleharness.budget import Budget
from poleharness.engine.run import execute
from poleharness.engine.setup import RunSpec
from poleharness.plugins.learners import bayesopt
from poleharness.registry.manager import Registry

SEED, TRIALS = 11, 130
SIDES = {"before": {"refit_every": 1}, "refit-1": {"refit_every": 1}, "default": {}}


@pytest.fixture(scope="module")
def registry() -> Registry:
    return Registry.load(strict=False, warn=lambda m: None)


def scipy_lbfgsb(fun, x0, low, high, max_evals):
    """L-BFGS-B as the module called it before: `scipy.optimize.minimize` with its wrappers."""
    result = minimize(fun, x0, jac=True, method="L-BFGS-B", bounds=list(zip(low, high, strict=True)),
                      options={"maxfun": max_evals})
    return result.x, result.fun


def one_run(registry, params):
    spec = RunSpec(plant="barto", learner="bayesopt", budget=Budget(max_trials=TRIALS, max_steps=90_000), seed=SEED,
                   start="perturbed-barto", learner_params=params)
    return execute(spec, registry, ["poleharness", "bench"])


@pytest.mark.parametrize("side", list(SIDES))
def test_bayesopt_trials_per_second(benchmark, registry, record_rate, monkeypatch, side):
    if side == "before":
        monkeypatch.setattr(bayesopt, "lbfgsb", scipy_lbfgsb)
    doc = benchmark.pedantic(one_run, args=(registry, SIDES[side]), rounds=2, iterations=1, warmup_rounds=0)
    assert len(doc["trials"]) <= TRIALS
    benchmark.extra_info["trials"] = len(doc["trials"])
    benchmark.extra_info["total_steps"] = sum(t["steps"] for t in doc["trials"])
    benchmark.extra_info["flops"] = doc["metrics"]["flops"]
    record_rate(benchmark, "bayesopt", side, len(doc["trials"]), reference="before")
