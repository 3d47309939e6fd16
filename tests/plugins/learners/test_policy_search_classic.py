"""The classic policy-search learners of chapter 6: random-search, powell, simplex, simplex-sa.

Their ask/tell state machines are driven directly on synthetic objectives (a trial's duration a
function of the proposed parameters), and end to end on barto with small budgets.
"""

from __future__ import annotations

import math
import sys

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from poleharness.budget import Budget, FlopCounter
from poleharness.engine.run import execute
from poleharness.engine.setup import RunSpec
from poleharness.plugins.learners.powell import Powell
from poleharness.plugins.learners.random_search import RandomSearch
from poleharness.plugins.learners.simplex import Simplex, initial_simplex
from poleharness.plugins.learners.simplex_sa import SimplexSA
from poleharness.plugins.plants.barto import Barto
from poleharness.registry.entries import Entry
from poleharness.registry.manager import Registry

LEARNERS = {cls.name: cls for cls in (RandomSearch, Powell, Simplex, SimplexSA)}


@pytest.fixture(scope="module")
def registry() -> Registry:
    """The installed plugins, with these learners added where their entry points are not yet."""
    registry = Registry.load(strict=False, warn=lambda message: None)
    plugin = registry.entry("learners", "linear").plugin
    for name, cls in LEARNERS.items():
        registry.entries["learners"].setdefault(name, Entry("learners", name, cls, plugin))
    return registry


def make(name: str, seed: int = 0, **params):
    return LEARNERS[name](Barto(), np.random.default_rng(seed), FlopCounter(), None, **params)


# --- synthetic objectives: a trial's duration in steps as a function of the parameters -----------
def bowl(centre: np.ndarray, top: int = 1000):
    """steps = round(top / (1 + |p - p*|^2)): one optimum, at p* (0 steps far away)."""
    def steps(p: np.ndarray) -> int:
        with np.errstate(over="ignore"):
            return int(round(top / (1.0 + float(np.sum((p - centre) ** 2)))))
    return steps


def ramp(p: np.ndarray) -> int:
    """Longer the larger |k.p| (k = 1..n), without end: pulls a search to huge regulators (Powell
    reaches the edge of the floating-point range)."""
    with np.errstate(over="ignore", invalid="ignore"):
        s = abs(float(np.dot(np.arange(1, p.size + 1), p)))
    return 1 + int(1e6 * math.log2(2.0 + min(s, sys.float_info.max)))


def flat(p: np.ndarray) -> int:
    return 50


def drive(learner, steps_of, trials: int, each=None) -> list[np.ndarray]:
    """Propose and tell up to `trials` times (fewer if the learner converges); the proposals."""
    proposals = []
    for _ in range(trials):
        if learner.converged:
            break
        p = learner.propose()
        proposals.append(p)
        learner.tell(p, steps_of(p))
        if each is not None:
            each(learner)
    return proposals


def objectives(n: int):
    """Bowls centred near or far from the start, the ramp to huge regulators, a flat objective."""
    centres = st.builds(lambda scale, seed: scale * np.random.default_rng(seed).standard_normal(n),
                        st.sampled_from([0.0, 1.0, 30.0, 1e6]), st.integers(0, 2**16))
    return st.one_of(centres.map(bowl), st.just(ramp), st.just(flat))


#: Per learner, settings that start it with huge regulators.
HUGE = {"random-search": {"sigma": 1e300}, "powell": {"sigma0": 1e300}, "simplex": {}, "simplex-sa": {"t0": 1e300}}

regulators = st.one_of(st.just({}), st.builds(lambda h: {"regulator": "mlp", "hidden": h}, st.integers(1, 3)))


# --- the initial simplex --------------------------------------------------------------------
def test_initial_simplex_is_the_unit_vectors_and_origin_scaled_by_2_and_shifted_by_minus_1():
    s = initial_simplex(5)
    assert s.shape == (6, 5)
    for i in range(5):
        assert np.array_equal(s[i], 2.0 * np.eye(5)[i] - 1.0)
    assert np.array_equal(s[5], -np.ones(5))
    assert np.linalg.matrix_rank(s[1:] - s[0]) == 5


@pytest.mark.parametrize("name", ["simplex", "simplex-sa"])
@pytest.mark.parametrize("reg", [{}, {"regulator": "mlp", "hidden": 2}])
def test_the_first_n_plus_1_proposals_are_exactly_the_initial_simplex(name, reg):
    learner = make(name, **reg)
    n = learner.n_params
    proposals = drive(learner, bowl(np.full(n, 3.0)), n + 1)
    assert np.array_equal(np.array(proposals), initial_simplex(n))


# --- convergence ------------------------------------------------------------------------------
@pytest.mark.parametrize("name", ["powell", "simplex"])
def test_a_flat_objective_converges(name):
    learner = make(name)
    drive(learner, flat, 500)
    assert learner.converged
    with pytest.raises(RuntimeError):
        learner.propose()


def test_the_plain_simplex_converges_on_a_flat_objective_after_its_initial_simplex():
    learner = make("simplex")
    assert len(drive(learner, flat, 500)) == learner.n_params + 1


@pytest.mark.parametrize("name", ["powell", "simplex", "simplex-sa"])
def test_each_search_finds_the_bottom_of_a_bowl(name):
    centre = np.array([1.0, -2.0, 0.5, 3.0, -1.0])
    learner = make(name, seed=3)
    drive(learner, bowl(centre), 3000)
    assert learner.best_steps >= 990
    assert np.abs(learner.best_params - centre).max() < 0.2


def test_annealing_at_zero_temperature_equals_the_plain_simplex():
    steps = bowl(np.array([4.0, 1.0, -3.0, 0.0, 2.0]))
    assert np.array_equal(drive(make("simplex-sa", seed=1, t0=0.0), steps, 300), drive(make("simplex"), steps, 300))


@given(st.integers(0, 2**32 - 1), st.integers(1, 20))
@settings(max_examples=20)
def test_the_temperature_falls_one_block_at_a_time(seed, block):
    learner = make("simplex-sa", seed, block=block)
    start = learner.n_params + 1
    seen = []
    drive(learner, bowl(np.full(5, 2.0)), 300, each=lambda search: seen.append((search.trials, search.blocks)))
    for trials, blocks in seen:
        assert blocks <= max(0, trials - start) / block
        assert blocks >= (trials - start) / (block + learner.n_params + 2) - 1
    assert [b for _, b in seen] == sorted(b for _, b in seen)


# --- properties -------------------------------------------------------------------------------
@given(st.integers(0, 2**32 - 1), st.sampled_from([10, 20, 1, 3]), st.sampled_from([1.0, 0.01, 100.0]),
       regulators, st.data())
@settings(max_examples=40)
def test_simplex_sa_always_holds_a_non_degenerate_simplex(seed, block, t0, reg, data):
    learner = make("simplex-sa", seed, block=block, t0=t0, **reg)
    n = learner.n_params

    def full_rank(search):
        v = search.vertices
        assert np.all(np.isfinite(v))
        assert np.linalg.matrix_rank(v[1:] - v[0]) == n

    full_rank(learner)
    drive(learner, data.draw(objectives(n)), 400, each=full_rank)


@given(st.sampled_from(sorted(LEARNERS)), st.integers(0, 2**32 - 1), regulators, st.booleans(), st.data())
@settings(max_examples=80)
def test_no_learner_proposes_non_finite_parameters(name, seed, reg, huge, data):
    learner = make(name, seed, **reg, **(HUGE[name] if huge else {}))
    for p in drive(learner, data.draw(objectives(learner.n_params)), 300):
        assert p.shape == (learner.n_params,)
        assert np.all(np.isfinite(p))


def test_powell_pulled_to_the_edge_of_the_floating_point_range_proposes_only_finite_points():
    proposals = np.array(drive(make("powell", seed=1), ramp, 3000))
    assert np.abs(proposals).max() > 1e307
    assert np.all(np.isfinite(proposals))


def test_a_non_finite_trial_point_counts_as_inf_without_a_trial():
    evaluation = make("powell")._evaluate(np.array([1.0, np.inf, 0.0, 0.0, 0.0]))
    with pytest.raises(StopIteration) as stop:
        next(evaluation)
    assert stop.value.value == math.inf


def test_tell_answers_the_latest_proposal():
    learner = make("simplex")
    p = learner.propose()
    with pytest.raises(ValueError):
        learner.tell(p + 1.0, 10)


def test_random_search_draws_from_n_0_sigma_squared_and_never_converges():
    learner = make("random-search", seed=5)
    draws = np.array(drive(learner, flat, 4000))
    assert not learner.converged
    assert abs(draws.mean()) < 0.3
    assert draws.std() == pytest.approx(10.0, rel=0.03)
    assert make("random-search", seed=5, sigma=1.0).propose() == pytest.approx(draws[0] / 10.0)
    assert learner.flops.spent == 2 * 5 * 4000


# --- end to end on barto --------------------------------------------------------------------------
def run(registry, name: str, seed: int = 0, **budget):
    spec = RunSpec(plant="barto", learner=name, seed=seed,
                   budget=Budget(**{"max_trials": 80, "max_steps": 3000, **budget}))
    return execute(spec, registry, ["poleharness", "test"])


def untimed(doc: dict) -> dict:
    return {**doc, "started_at": None, "metrics": {**doc["metrics"], "wall_s": None}}


@pytest.mark.parametrize("name", sorted(LEARNERS))
def test_every_learner_is_deterministic_for_a_fixed_seed(registry, name):
    first, second = run(registry, name, seed=11), run(registry, name, seed=11)
    assert untimed(first) == untimed(second)
    assert first["start"]["name"] == "perturbed-barto"
    assert all(np.all(np.isfinite(t["policy"])) for t in first["trials"])
    if name != "simplex":  # the plain simplex uses no random numbers at all
        other = run(registry, name, seed=12)
        assert [t["policy"] for t in other["trials"]] != [t["policy"] for t in first["trials"]]


@given(st.sampled_from(sorted(LEARNERS)), st.integers(0, 1000), st.integers(1, 60), st.integers(500, 200_000))
@settings(max_examples=30)
def test_budgets_are_respected(registry, name, seed, max_trials, max_flops):
    doc = run(registry, name, seed, max_trials=max_trials, max_flops=max_flops)
    m = doc["metrics"]
    assert m["trials"] <= max_trials
    assert m["flops"] <= max_flops
    assert all(t["steps"] <= 3000 for t in doc["trials"])
    if doc["stop_reason"] == "max_trials":
        assert m["trials"] == max_trials
    assert doc["stop_reason"] in ("success", "max_trials", "flops", "converged")


def test_the_plain_simplex_converges_on_barto_and_the_run_ends_a_failure(registry):
    doc = run(registry, "simplex", max_trials=5000, max_steps=90_000)  # figure 6.5: it fails
    assert doc["stop_reason"] == "converged"
    assert doc["metrics"]["trials_to_success"] is None
    assert doc["metrics"]["trials"] < 5000
