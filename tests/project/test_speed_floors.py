"""Speed floors in the default run: for each compiled kernel family, one cheap case of
tests/benchmarks/kernel_ratios.py (the kernel's rate over its reference loop's, measured in this
process) must keep at least half its stored baseline ratio (tests/benchmarks/baseline.json), the
best of 5 rounds, measured once more before it fails. Generous on purpose: a kernel that loses
several times its speed fails here at once; scripts/check-speed judges every case closely."""

from __future__ import annotations

import pytest

from benchmarks import kernel_ratios

#: family -> its floor's case (a cheap one to compile and run).
FLOORS = {"plants": "plant-barto", "boxes": "ase-ace", "networks": "forward-model", "regulators": "regulator-linear",
          "nn": "nn-sse-gradient", "predictor": "predictor-search"}
FRACTION = 0.5
ROUNDS = 5


@pytest.fixture(scope="module")
def baseline() -> dict:
    return kernel_ratios.read_baseline()["cases"]


def test_every_family_has_a_floor():
    assert {case.family for case in kernel_ratios.CASES.values()} == set(FLOORS)
    assert all(kernel_ratios.CASES[name].family == family for family, name in FLOORS.items())


@pytest.mark.parametrize("name", list(FLOORS.values()), ids=list(FLOORS))
def test_speed_floor(name, baseline):
    floor = FRACTION * baseline[name]["ratio"]
    ratio = kernel_ratios.measure(name, ROUNDS).ratio
    if ratio < floor:  # once more: a stall of a shared machine
        ratio = max(ratio, kernel_ratios.measure(name, ROUNDS).ratio)
    assert ratio >= floor, (f"{name}: the kernel runs at {ratio:.3f} of its reference's rate, below the floor "
                            f"{floor:.3f} (half the baseline's {baseline[name]['ratio']:.3f}): it got slower")
