"""Decoder `ice81`: a coarse 3 x 3 x 3 x 3 boxes decoder (section 2.3.3), boxes only inside the
ice plant's bounds (|theta| < 12 degrees, |x| < 2.4 m). Edges in appendix D's units."""

from __future__ import annotations

import math

from poleharness.decoder import Decoder

ICE81 = Decoder.from_table(
    "ice81",
    "81 boxes: theta at +-3 deg, theta_dot at +-30 deg/s, x at +-0.8 m, x_dot at +-0.5 m/s; inside |theta| < 12 deg, |x| < 2.4 m",
    {"theta_deg": [-3, 3], "theta_dot_deg": [-30, 30], "x_m": [-0.8, 0.8], "x_dot_m": [-0.5, 0.5]},
    low=(-math.radians(12), -math.inf, -2.4, -math.inf),
    high=(math.radians(12), math.inf, 2.4, math.inf),
)
