"""Training task `xor` (section 3.9.1): inputs (0,0), (0,1), (1,0), (1,1); targets 0.1, 0.9, 0.9, 0.1."""

from __future__ import annotations

import numpy as np

from poleharness import hookimpl
from poleharness.task import TrainingTask


class Xor(TrainingTask):
    """xor: exclusive-or with targets 0.1 and 0.9 (section 3.9.1)."""

    name = "xor"
    description = __doc__

    def data(self):
        x = np.array([[0.0, 0.0], [0.0, 1.0], [1.0, 0.0], [1.0, 1.0]])
        return x, np.array([[0.1], [0.9], [0.9], [0.1]])


@hookimpl
def register_tasks(register) -> None:
    register(Xor)
