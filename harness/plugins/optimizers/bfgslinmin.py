"""Optimizer `bfgslinmin`: BFGS with linmin (section 3.7.3; Press et al. 1992).

The algorithm, its parameters and its flop counts are `poleharness.plugins.optimizers.variable_metric`'s.
"""

from __future__ import annotations

from poleharness import hookimpl
from poleharness.plugins.optimizers.variable_metric import PARAMETERS, VariableMetric
from poleharness.preset import FOLLOWS_THESIS


class BfgsLinmin(VariableMetric):
    """BFGS with linmin: p = -B g, B from I by the standard BFGS inverse update (eq 3.52 corrected)."""

    name = "bfgslinmin"
    presets = FOLLOWS_THESIS
    description = __doc__
    update = "bfgs"
    line_search = "linmin"
    parameters = PARAMETERS["linmin"]


@hookimpl
def register_optimizers(register) -> None:
    register(BfgsLinmin)
