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


class FlopCounter:
    """Cumulative flops spent, with an optional limit that is never exceeded.

    `charge` refuses (raises `FlopBudgetExhausted`, charging nothing) when the work would take the
    total past the limit, so work stops *before* the budget would be exceeded.
    """

    def __init__(self, limit: float | None = None) -> None:
        self.limit = limit
        self.spent = 0

    def charge(self, flops: int) -> None:
        """Record `flops` more, or raise if that would exceed the limit."""
        if self.limit is not None and self.spent + flops > self.limit:
            raise FlopBudgetExhausted(f"{flops} more flops would exceed the budget of {self.limit:g}")
        self.spent += flops

    def affordable(self, flops_each: int) -> int | float:
        """How many units of work costing `flops_each` the remaining budget pays for."""
        if self.limit is None or flops_each <= 0:
            return math.inf
        return int((self.limit - self.spent) // flops_each)


@dataclass(frozen=True)
class Budget:
    """The limits of one run: trials, steps per trial, and optionally flops and wall seconds."""

    max_trials: int
    max_steps: int
    max_flops: float | None = None
    max_wall_s: float | None = None

    def __post_init__(self) -> None:
        for name in ("max_trials", "max_steps", "max_flops", "max_wall_s"):
            value = getattr(self, name)
            if value is None and name in ("max_flops", "max_wall_s"):
                continue
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise HarnessError(f"--{name.replace('_', '-')} must be a number, got {value!r}")
            if not value > 0 or not math.isfinite(value):
                raise HarnessError(f"--{name.replace('_', '-')} must be positive, got {value:g}")
            if name in ("max_trials", "max_steps") and value != int(value):
                raise HarnessError(f"--{name.replace('_', '-')} must be a whole number, got {value:g}")

    def to_dict(self) -> dict:
        return asdict(self)
