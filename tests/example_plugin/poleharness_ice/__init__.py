"""poleharness-ice: an example third-party plugin registering the plant `ice`.

`ice` is the `barto` cart-pole (same masses, lengths, bounds and dynamics) with both friction
coefficients, pivot `mu_p` and rolling `mu_r`, defaulting to zero. It is found by poleharness
through the `poleharness` entry-point group alone; nothing in poleharness names it.
"""

from __future__ import annotations

from dataclasses import replace

from poleharness import hookimpl
from poleharness.plugins.plants.barto import Barto

_FRICTIONLESS = ("mu_p", "mu_r")


class Ice(Barto):
    """The barto cart-pole with pivot and rolling friction (mu_p, mu_r) defaulting to zero."""

    name = "ice"
    description = "Cart-pole on ice: the barto plant without friction"
    parameters = tuple(
        replace(p, default=0.0) if p.name in _FRICTIONLESS else p for p in Barto.parameters
    )


@hookimpl
def register_plants(register) -> None:
    register(Ice)
