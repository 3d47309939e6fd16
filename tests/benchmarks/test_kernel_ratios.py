"""Every compiled kernel family's speed as a ratio to its reference loop.

Not part of the default run (pyproject ignores tests/benchmarks). Run with

    .venv/bin/python -m pytest tests/benchmarks/test_kernel_ratios.py -p no:cacheprovider -o addopts=""

Each case (tests/benchmarks/kernel_ratios.py) first checks that the kernel and its reference
(tests/benchmarks/references.py) compute the same thing, then times them interleaved and prints
the ratio kernel rate / reference rate beside the stored baseline's (tests/benchmarks/baseline.json),
with both rates; the ratio, the rates and the baseline are also recorded as the test's properties
(`--junitxml`). It asserts only the agreement: scripts/check-speed judges the ratios.
"""

from __future__ import annotations

import pytest

from benchmarks import kernel_ratios


@pytest.fixture(scope="module")
def baseline() -> dict:
    try:
        return kernel_ratios.read_baseline()["cases"]
    except (OSError, ValueError):
        return {}


@pytest.mark.parametrize("name", list(kernel_ratios.CASES))
def test_kernel_ratio(name, baseline, capsys, record_property):
    m = kernel_ratios.measure(name)
    assert m.ratio > 0.0
    stored = baseline.get(name, {}).get("ratio")
    for key, value in (("ratio", m.ratio), ("kernel_rate", m.kernel_rate), ("reference_rate", m.reference_rate),
                       ("baseline_ratio", stored)):
        record_property(key, value)
    with capsys.disabled():
        print(f"\n{name:<18} ratio {m.ratio:6.3f} (baseline {'-' if stored is None else f'{stored:.3f}'}); "
              f"kernel {m.kernel_rate:,.0f}, reference {m.reference_rate:,.0f} {m.unit}/s")
