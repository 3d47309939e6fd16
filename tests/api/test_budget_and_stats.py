"""Flop counting, budgets, and the statistics over seeds."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from poleharness.budget import Budget, BudgetViolation, FlopAudit, FlopBudgetExhausted, FlopCounter, axpy, dot, matvec
from poleharness.errors import HarnessError
from poleharness.optimizer import Curve
from poleharness.stats import bootstrap_median_ci, median, trials_or_inf


def test_convention_counts():
    assert dot(1) == 1 and dot(4) == 7
    assert matvec(3, 4) == 21
    assert axpy(5) == 10


@given(st.integers(0, 1000), st.lists(st.integers(0, 50), max_size=60))
def test_counter_never_exceeds_its_limit(limit, charges):
    counter = FlopCounter(limit)
    for c in charges:
        before = counter.spent
        try:
            counter.charge(c)
        except FlopBudgetExhausted:
            assert counter.spent == before and before + c > limit
        assert counter.spent <= limit
    assert counter.affordable(7) == (limit - counter.spent) // 7


def test_unlimited_counter():
    counter = FlopCounter()
    counter.charge(10**12)
    assert counter.spent == 10**12 and counter.affordable(5) == math.inf


def test_the_counter_advances_only_by_charging():
    counter = FlopCounter(100)
    counter.charge(40)
    with pytest.raises(AttributeError):
        counter.spent += 10**7
    with pytest.raises(AttributeError):
        counter.limit = 10**9
    with pytest.raises(AttributeError):
        counter.extra = 1  # slots: no new attributes either
    with pytest.raises(ValueError, match="a flop charge cannot be negative, got -5"):
        counter.charge(-5)
    with pytest.raises(TypeError):
        counter.charge(1.5)
    counter.charge(np.int64(2))
    assert (counter.spent, counter.limit) == (42, 100) and type(counter.spent) is int


def test_audit_catches_a_total_changed_behind_the_counters_back():
    counter = FlopCounter(100)
    audit = FlopAudit(counter)
    counter.charge(30)
    assert audit.check() == 30
    counter._spent = 20  # a plugin reaching into the private slot
    with pytest.raises(BudgetViolation, match="the flop total went from 30 to 20"):
        audit.check()
    counter._spent, counter._limit = 150, 10**9
    with pytest.raises(BudgetViolation, match="the flop total 150 exceeds the budget of 100"):
        audit.check()
    counter._spent = 50.5
    with pytest.raises(BudgetViolation, match="went from 30 to 50.5"):
        audit.check()
    assert audit.spent == 30  # the last total that passed


class _Errors:
    """A stand-in objective whose training error names the iteration (w = [iteration])."""

    def __init__(self) -> None:
        self.evaluated: list[int] = []

    def training_error(self, w):
        self.evaluated.append(int(w[0]))
        return float(w[0])


@given(st.integers(2, 40), st.integers(1, 3000))
def test_curve_keeps_at_most_its_limit_evenly_thinned_with_first_and_last(limit, n):
    objective = _Errors()
    curve = Curve(objective, limit)
    for i in range(n):
        curve.add(i, 10 * i, -float(i), np.array([float(i)]))
    points = curve.to_list()
    iterations = [p["iteration"] for p in points]
    assert len(points) <= limit and iterations[0] == 0 and iterations[-1] == n - 1
    assert all(p["training_error"] == p["iteration"] == p["flops"] / 10 == -p["objective"] for p in points)
    if n <= limit:
        assert iterations == list(range(n))  # a short run keeps its whole curve
    else:
        assert len(points) > limit // 2 - 1  # thinned, not emptied
        assert all(i % curve.stride == 0 for i in iterations[:-1]) and iterations == sorted(set(iterations))
    assert len(objective.evaluated) <= limit * (1 + math.log2(n)) + 1  # errors only for points kept, not all n


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"max_trials": 0, "max_steps": 1}, "--max-trials must be positive"),
        ({"max_trials": 1, "max_steps": 1.5}, "--max-steps must be a whole number"),
        ({"max_trials": 1, "max_steps": 1, "max_flops": -3}, "--max-flops must be positive"),
        ({"max_trials": 1, "max_steps": 1, "max_wall_s": math.inf}, "--max-wall-s must be positive"),
    ],
)
def test_budget_validation(kwargs, message):
    with pytest.raises(HarnessError, match=message):
        Budget(**kwargs)


def test_median_counts_failures_as_infinite():
    assert median(trials_or_inf([3, 5, None])) == 5
    assert median(trials_or_inf([3, None, None])) == math.inf
    assert median(trials_or_inf([3, 4, None, None])) == math.inf  # half is not more than half


@given(st.lists(st.one_of(st.none(), st.integers(1, 500)), min_size=1, max_size=12), st.integers(0, 100))
def test_bootstrap_interval_lies_within_the_data_and_is_ordered(values, seed):
    data = trials_or_inf(values)
    low, high = bootstrap_median_ci(data, resamples=500, seed=seed)
    assert not (math.isnan(low) or math.isnan(high))
    assert low <= high
    assert data.min() <= low and high <= data.max()
    assert bootstrap_median_ci(data, resamples=500, seed=seed) == (low, high)


def test_bootstrap_of_identical_values_is_a_point():
    assert bootstrap_median_ci(np.array([4.0] * 6)) == (4.0, 4.0)
