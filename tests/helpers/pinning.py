"""Whether this process computes as the shipped results were computed, and the mark of the tests
that need it (poleharness.numerics pins the floating-point environment where it can)."""

from __future__ import annotations

import pytest

from poleharness.checks.reference import SHIPPED
from poleharness.checks.reference import load as load_reference
from poleharness.numerics import environment


def shipped_numerics() -> bool:
    """Whether this process computes in the floating-point environment the shipped results were
    computed in: `poleharness.numerics` pinned it, with the numerical packages of the reference
    runs (results/reference-runs.json). Only then can a long run be expected to give the shipped
    trials to the last bit; elsewhere tests check what still holds (the same run twice is the same)."""
    here, reference = environment(), load_reference(SHIPPED)["numerics"]
    return here["pinned"] and all(here[k] == reference[k] for k in ("machine", "numpy", "scipy", "numba"))


#: Marks a test that compares a long run with values pinned to the last bit: it runs wherever the
#: pin holds (poleharness.numerics), and skips only where it cannot (another architecture, a CPU
#: without x86-64-v3, POLEHARNESS_NATIVE_NUMERICS=1).
pinned_numerics = pytest.mark.skipif(not shipped_numerics(), reason="numerics not pinned here (poleharness numerics)")
