"""Flop counting and budgets (trials, steps per trial, flops, wall seconds).

Flop convention — the one table of analytic counts every learner and optimizer charges
(the README repeats it). Counts come from shapes, never from timing; like the thesis
(section 3.9.4) results are compared against flops so they hold on any machine.

| operation                                   | flops      |
|---------------------------------------------|------------|
| +, -, *, / of two numbers                   | 1          |
| comparison (<, >, ==, sign, max, abs)       | 1          |
| elementary function (exp tanh log sin cos sqrt) | 1      |
| dot product of two length-n vectors          | 2n - 1     |
| matrix-vector product, m x n matrix          | m(2n - 1)  |
| vector update a*x + y, length n              | 2n         |

The simulated plant's own arithmetic is not charged: it stands for the physical world and is
reported as steps only.
"""

from __future__ import annotations

import math
import operator
from dataclasses import asdict, dataclass

from poleharness.errors import HarnessError

#: Flops of one scalar operation, by kind (see the module table).
FLOPS = {"add": 1, "mul": 1, "div": 1, "compare": 1, "elementary": 1}


def dot(n: int) -> int:
    """Flops of a length-n dot product: n products and n - 1 sums."""
    return 2 * n - 1


def matvec(m: int, n: int) -> int:
    """Flops of an m x n matrix times an n-vector: m dot products of length n."""
    return m * dot(n)


def axpy(n: int) -> int:
    """Flops of a*x + y for length-n vectors."""
    return 2 * n


class FlopBudgetExhausted(Exception):
    """Raised by `FlopCounter.charge` instead of spending flops the budget does not have."""


class BudgetViolation(Exception):
    """The harness found a budget broken: a flop total that went down or past its limit (changed
    other than by `charge`), or an optimizer that cannot be bounded (see `poleharness.optimizer`)."""


class FlopCounter:
    """Cumulative flops spent, with an optional limit that is never exceeded.

    `charge` is the only way to advance the total (compiled kernels too: the harness charges
    `steps * flops_per_step` for them): `spent` and `limit` are read-only properties over private
    slots, so `counter.spent += n` raises AttributeError. `charge` refuses (raises
    `FlopBudgetExhausted`, charging nothing) when the work would take the total past the limit,
    so work stops *before* the budget would be exceeded.
    """

    __slots__ = ("_limit", "_spent")

    def __init__(self, limit: float | None = None) -> None:
        self._limit = limit
        self._spent = 0

    @property
    def limit(self) -> float | None:
        return self._limit

    @property
    def spent(self) -> int:
        return self._spent

    def charge(self, flops: int) -> None:
        """Record `flops` more (a non-negative whole number), or raise if that would exceed the limit."""
        if type(flops) is not int:  # the common case is a Python int: skip the conversion
            flops = operator.index(flops)
        if flops < 0:
            raise ValueError(f"a flop charge cannot be negative, got {flops}")
        if self._limit is not None and self._spent + flops > self._limit:
            raise FlopBudgetExhausted(f"{flops} more flops would exceed the budget of {self._limit:g}")
        self._spent += flops

    def affordable(self, flops_each: int) -> int | float:
        """How many units of work costing `flops_each` the remaining budget pays for."""
        if self._limit is None or flops_each <= 0:
            return math.inf
        return int((self._limit - self._spent) // flops_each)


class FlopAudit:
    """The harness's own check of a counter, called after every step, trial or optimizer iteration:
    the total never decreases and never exceeds the limit the counter had when the audit began.

    `check()` returns the checked total, or raises `BudgetViolation` (which ends the run as an error
    of the plugin that was working). Control runs call it after each step or trial, training runs
    after each optimizer iteration (`poleharness.optimizer.Progress`).
    """

    __slots__ = ("counter", "limit", "spent")

    def __init__(self, counter: FlopCounter) -> None:
        self.counter, self.limit, self.spent = counter, counter.limit, counter.spent

    def check(self) -> int:
        spent = self.counter._spent  # this module's own counter: the slot, not the property
        if type(spent) is not int or spent < self.spent:
            raise BudgetViolation(f"the flop total went from {self.spent} to {spent!r}: it was changed other than by "
                                  "charging")
        if self.limit is not None and spent > self.limit:
            raise BudgetViolation(f"the flop total {spent} exceeds the budget of {self.limit:g}: it was changed other "
                                  "than by charging")
        self.spent = spent
        return spent


@dataclass(frozen=True)
class Budget:
    """The limits of one run: trials, steps per trial, and optionally flops, wall seconds and
    `max_samples`, the learner's samples (steps) over the whole run (figure 5.8's "400,000
    sample runs"; on a plant with a trial cycle, the learner's phase only)."""

    max_trials: int
    max_steps: int
    max_flops: float | None = None
    max_wall_s: float | None = None
    max_samples: int | None = None

    def __post_init__(self) -> None:
        for name in ("max_trials", "max_steps", "max_flops", "max_wall_s", "max_samples"):
            value = getattr(self, name)
            if value is None and name in ("max_flops", "max_wall_s", "max_samples"):
                continue
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise HarnessError(f"--{name.replace('_', '-')} must be a number, got {value!r}")
            if not value > 0 or not math.isfinite(value):
                raise HarnessError(f"--{name.replace('_', '-')} must be positive, got {value:g}")
            if name in ("max_trials", "max_steps", "max_samples") and value != int(value):
                raise HarnessError(f"--{name.replace('_', '-')} must be a whole number, got {value:g}")

    def to_dict(self) -> dict:
        """The budget as recorded (part of a run's identity): `max_samples` only when set, so the
        runs without it keep their ids."""
        out = asdict(self)
        if out["max_samples"] is None:
            del out["max_samples"]
        return out
