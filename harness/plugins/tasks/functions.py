"""Training tasks `sin` and `abs` (section 3.9.1): x = -3, -2.8, ..., 3 (31 points); targets
sin(x) and |x|. One input, one output, linear output, sum-squared error."""

from __future__ import annotations

import numpy as np

from poleharness import hookimpl
from poleharness.task import TrainingTask


def grid() -> np.ndarray:
    """The thesis's inputs x = [-3, -2.8, ..., 2.8, 3] as a column."""
    return np.linspace(-3.0, 3.0, 31)[:, None]


class Sine(TrainingTask):
    """sin: targets sin(x) on x = -3, -2.8, ..., 3 (section 3.9.1)."""

    name = "sin"
    description = __doc__

    def data(self):
        x = grid()
        return x, np.sin(x)


class Absolute(TrainingTask):
    """abs: targets |x| on x = -3, -2.8, ..., 3 (section 3.9.1)."""

    name = "abs"
    description = __doc__

    def data(self):
        x = grid()
        return x, np.abs(x)


@hookimpl
def register_tasks(register) -> None:
    register(Sine)
    register(Absolute)
