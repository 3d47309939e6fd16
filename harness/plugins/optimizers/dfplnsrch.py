"""Optimizer `dfplnsrch`: DFP with lnsrch (section 3.7.3; Press et al. 1992).

The algorithm, its parameters and its flop counts are `poleharness.plugins.optimizers.variable_metric`'s.
"""

from __future__ import annotations

from poleharness import hookimpl
from poleharness.plugins.optimizers.variable_metric import PARAMETERS, VariableMetric
from poleharness.preset import FOLLOWS_THESIS


class DfpLnsrch(VariableMetric):
    """DFP with lnsrch: p = -B g, B from I by the DFP inverse update (eqs 3.50-3.51)."""

    name = "dfplnsrch"
    presets = FOLLOWS_THESIS
    description = __doc__
    update = "dfp"
    line_search = "lnsrch"
    parameters = PARAMETERS["lnsrch"]


@hookimpl
def register_optimizers(register) -> None:
    register(DfpLnsrch)
