"""The decoders of the thesis: Barto et al.'s 162 boxes inside the simulated plant's bounds
(section 2.3.3), and the rig decoders of appendix D (tables D.1-D.4), which cover the whole
state space. Edges in appendix D's units (degrees, degrees per second, metres, metres per second).
"""

from __future__ import annotations

import math

from poleharness import hookimpl
from poleharness.decoder import Decoder

_THETA = [-6, -1, 0, 1, 6]
_FINE = {"theta_deg": [-6, -2, 0, 2, 6], "theta_dot_deg": [-68, -23, 0, 23, 68]}

BARTO162 = Decoder.from_table(
    "barto162",
    "Barto et al. 1983: theta at 0, +-1, +-6 deg, theta_dot at +-50 deg/s, x at +-0.8 m, x_dot at +-0.5 m/s; "
    "boxes only inside |theta| < 12 deg, |x| < 2.4 m",
    {"theta_deg": _THETA, "theta_dot_deg": [-50, 50], "x_m": [-0.8, 0.8], "x_dot_m": [-0.5, 0.5]},
    low=(-math.radians(12), -math.inf, -2.4, -math.inf),
    high=(math.radians(12), math.inf, 2.4, math.inf),
)
RIG162 = Decoder.from_table(
    "rig162", "Table D.1: Barto's 162 boxes with the carriage partitions scaled to the rig (+-0.1 m)",
    {"theta_deg": _THETA, "theta_dot_deg": [-50, 50], "x_m": [-0.1, 0.1], "x_dot_m": [-0.5, 0.5]},
)
RIG1296 = Decoder.from_table(
    "1296", "Table D.2: 1296 boxes (6 x 6 x 6 x 6)",
    {**_FINE, "x_m": [-0.22, -0.07, 0, 0.07, 0.22], "x_dot_m": [-0.27, -0.09, 0, 0.09, 0.27]},
)
RIG864 = Decoder.from_table(
    "864", "Table D.3: 864 boxes (6 x 6 x 4 x 6)",
    {**_FINE, "x_m": [-0.15, 0, 0.15], "x_dot_m": [-0.27, -0.09, 0, 0.09, 0.27]},
)
RIG750 = Decoder.from_table(
    "750", "Table D.4: 750 boxes (6 x 5 x 5 x 5)",
    {"theta_deg": [-6, -2, 0, 2, 6], "theta_dot_deg": [-45, -11, 11, 45], "x_m": [-0.15, -0.04, 0.04, 0.15],
     "x_dot_m": [-0.18, -0.05, 0.05, 0.18]},
)


@hookimpl
def register_decoders(register) -> None:
    for decoder in (BARTO162, RIG162, RIG1296, RIG864, RIG750):
        register(decoder)
