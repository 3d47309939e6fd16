"""Training task `10encoder` (section 3.9.1): the ten rows of the 10 x 10 identity as inputs and
as targets; with the default 5 hidden nodes, the 10-5-10 encoder."""

from __future__ import annotations

import numpy as np

from poleharness import hookimpl
from poleharness.task import TrainingTask


class Encoder(TrainingTask):
    """10encoder: reproduce each of the ten unit patterns through the hidden layer (section 3.9.1)."""

    name = "10encoder"
    description = __doc__

    def data(self):
        eye = np.eye(10)
        return eye, eye.copy()


@hookimpl
def register_tasks(register) -> None:
    register(Encoder)
