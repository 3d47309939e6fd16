"""Pre-filling a boxes policy from a linear state feedback (section 5.2.2): each box's action is
the bang-bang action sign(k . c) the thresholded feedback (section 5.2.1, "Bang-bang control";
table E.1's gains, T = k . state, eq E.8) takes at a candidate point c of the box.

Candidate points, variable by variable (section 5.2.2: "For boxes of finite size, their centres
were chosen, and for semi-infinite boxes ... points were selected a suitable distance away from
their inner edge"):

- a finite interval (between two edges, or an edge and a finite decoder bound): its centre;
- a semi-infinite interval: its inner edge moved outwards by `beyond` times the width of the
  finite interval next to it (the thesis gives no distance; `beyond = 0.5` puts the point where
  the centre of a box as wide as its neighbour would be);
- a variable the decoder does not partition (no edges): 0, the upright state's value.

A variable with a single edge and no finite bound has two semi-infinite intervals and no finite
neighbour to measure by: such a decoder cannot be pre-filled (a one-line error).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence

import numpy as np

from poleharness.decoder import TABLE_UNITS, Decoder
from poleharness.errors import HarnessError


def interval_points(edges: Sequence[float], low: float, high: float, beyond: float, where: str) -> list[float]:
    """The candidate point of each interval of one variable, lowest interval first (module note)."""
    cuts = [low, *edges, high]
    if not edges:
        return [0.0]
    points = []
    for i in range(len(cuts) - 1):
        a, b = cuts[i], cuts[i + 1]
        if math.isfinite(a) and math.isfinite(b):
            points.append(0.5 * (a + b))
            continue
        inner = b if math.isinf(a) else a
        neighbour = (cuts[i + 1], cuts[i + 2]) if math.isinf(a) else (cuts[i - 1], cuts[i])
        if not all(math.isfinite(v) for v in neighbour):
            raise HarnessError(f"{where}: cannot pre-fill a variable with a single edge and no finite bound "
                               f"(no finite box to measure the semi-infinite ones by)")
        distance = beyond * (neighbour[1] - neighbour[0])
        points.append(inner - distance if math.isinf(a) else inner + distance)
    return points


def candidate_points(decoder: Decoder, beyond: float) -> np.ndarray:
    """The candidate point of every box, an (n_boxes, 4) array in SI units, row = box index."""
    per_variable = [interval_points(edges, lo, hi, beyond, f"decoder {decoder.name!r} ({unit})")
                    for edges, lo, hi, (unit, _) in zip(decoder.edges, decoder.low, decoder.high, TABLE_UNITS,
                                                        strict=True)]
    strides = decoder.arrays[2]
    points = np.empty((decoder.n_boxes, 4))
    for index in itertools.product(*(range(len(p)) for p in per_variable)):
        points[int(np.dot(index, strides))] = [p[i] for p, i in zip(per_variable, index, strict=True)]
    return points


def prefilled_weights(decoder: Decoder, gains: Sequence[float], beyond: float, magnitude: float) -> np.ndarray:
    """ASE weights `magnitude * sign(k . c)` per box, the sign taken as the ASE's threshold takes
    it (eq 2.12: +1 when k . c >= 0), so the pre-filled ASE without noise acts as the
    thresholded feedback does at each box's candidate point."""
    feedback = candidate_points(decoder, beyond) @ np.asarray(gains, dtype=np.float64)
    return np.where(feedback >= 0.0, magnitude, -magnitude)
