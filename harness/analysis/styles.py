"""One style per entry everywhere: every learner and optimizer has a colour, a line style and a
marker that are the same in every figure `report` and `leaderboard` draw.

A style is one of `SLOTS` = 10 colours (matplotlib's tab10) x 4 line styles; no two slots share
both colour and line style. Built-in entries have fixed slots (`BUILTIN`, in the order of the
thesis's tables), so the pairs a reader wants to tell apart (bfgslnsrch and scipy-bfgs, say) never
look alike. Any other name — a plugin's entry — takes the slot its name hashes to (SHA-256, so the
same on every machine and in every run), or, if that slot is a built-in's of its kind, the next
free one: stable, derived from the name alone, never from plotting order.

Within one figure (`figure_styles`) entries keep their styles; when two entries of a figure share
colour and line style — two variants of one learner (block 10 and block 20), or two plugins whose
names hash alike — the later one by label takes the next line style (then the next colour) not
yet used in that figure, so no two lines of a figure look alike.
"""

from __future__ import annotations

import hashlib
from collections.abc import Sequence
from dataclasses import astuple, dataclass

#: matplotlib's tab10, as hex.
COLOURS = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd",
           "#8c564b", "#e377c2", "#7f7f7f", "#bcbd22", "#17becf")
LINESTYLES = ("-", "--", "-.", ":")
MARKERS = ("o", "s", "^", "D", "v", "P", "X", "*", "<", ">")
SLOTS = len(COLOURS) * len(LINESTYLES)

#: Fixed slots of the built-in entries, per kind (slot k: colour k mod 10, line style k div 10).
BUILTIN: dict[str, tuple[str, ...]] = {
    "optimizers": ("gd", "gdmom", "gdmomB", "deltabardelta", "rprop", "qp", "hscgrbp", "scg", "scgrbp",
                   "bfgslnsrch", "bfgslinmin", "dfplnsrch", "dfplinmin", "scipy-bfgs", "scipy-cg", "scipy-lbfgsb"),
    "learners": ("ase-ace", "q-boxes", "watkins-q", "random-boxes", "linear", "random-search", "powell", "simplex",
                 "simplex-sa", "predictor", "predictor-eb", "cma-es", "bayesopt", "nevergrad", "anderson-ac",
                 "anderson-q", "forward-model", "brody", "supervised", "bradtke-pi", "bradtke-opt", "bptt",
                 "model-based"),
}


@dataclass(frozen=True)
class Style:
    colour: str
    linestyle: str
    marker: str

    def kwargs(self, markers: bool = False) -> dict[str, str]:
        """matplotlib keyword arguments (`markers`: with the marker, for figures with many lines)."""
        out = {"color": self.colour, "linestyle": self.linestyle}
        if markers:
            out["marker"] = self.marker
        return out


def slot_style(slot: int) -> Style:
    return Style(COLOURS[slot % len(COLOURS)], LINESTYLES[(slot // len(COLOURS)) % len(LINESTYLES)],
                 MARKERS[slot % len(MARKERS)])


def slot(name: str, kind: str = "optimizers") -> int:
    """The slot of entry `name` of `kind` ("learners" or "optimizers")."""
    builtin = BUILTIN.get(kind, ())
    if name in builtin:
        return builtin.index(name)
    start = int.from_bytes(hashlib.sha256(name.encode()).digest()[:8], "big") % SLOTS
    taken = set(range(len(builtin)))
    for step in range(SLOTS):
        candidate = (start + step) % SLOTS
        if candidate not in taken:
            return candidate
    return start  # more names than slots: shared, and figure_styles separates them


def style(name: str, kind: str = "optimizers") -> Style:
    """The style of entry `name`, the same in every figure."""
    return slot_style(slot(name, kind))


def figure_styles(entries: Sequence[tuple[str, str]], kind: str = "optimizers") -> dict[str, Style]:
    """Styles for one figure's lines, `entries` being (label, entry name) pairs: each its entry's
    style, a later label (sorted) that would repeat an earlier one's colour and line style moved
    to the next unused line style, then colour (see the module docstring). A figure of more than
    `SLOTS` lines repeats colour and line style with another marker (draw its markers)."""
    used: set[tuple[str, str, str]] = set()
    out: dict[str, Style] = {}
    ordered = sorted(entries, key=lambda e: (e[0] != e[1], e[0]))  # an entry under its own name first
    for label, name in ordered:
        base = slot(name, kind)
        for step in range(SLOTS * len(MARKERS)):
            turn, offset = divmod(step, SLOTS)
            look = slot_style((base + offset * len(COLOURS) + (offset // len(LINESTYLES))) % SLOTS)
            candidate = Style(look.colour, look.linestyle, MARKERS[(MARKERS.index(look.marker) + turn) % len(MARKERS)])
            taken = {(c, ls) for c, ls, _m in used} if len(used) < SLOTS else set()
            if (candidate.colour, candidate.linestyle) not in taken and astuple(candidate) not in used:
                break
        used.add(astuple(candidate))
        out[label] = candidate
    return out
