"""Flop counting, budgets, and the statistics over seeds."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from poleharness.budget import Budget, FlopBudgetExhausted, FlopCounter, axpy, dot, matvec
from poleharness.errors import HarnessError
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
