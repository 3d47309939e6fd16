"""The leaderboard's pages as files: each board's performance profile drawn (matplotlib, here
only) beside leaderboard.md, leaderboard.json and leaderboard.html (`poleharness.analysis.leaderboard`
ranks and formats them).

A profile reads however many entries its board has: its lines take `figure_styles` (pairwise
distinct colour, dash and marker; the variants of one learner share its hue and differ in dash and
marker), markers always drawn and staggered along the lines, so that lines lying on each other
still show every marker; the legend stands right of the data area, never on a curve, the figure
as wide as its labels need; a board of more than `PANEL_LINES` entries is drawn as small
multiples, panels of consecutive ranks (as few as hold them, as even as they can be) sharing both
axes. The margins are fixed in inches, as `report`'s figures' are
(`poleharness.analysis.report.canvas`), so no layout pass lays the text out once more."""

from __future__ import annotations

import io
import json
import math
import textwrap
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

from poleharness.analysis.labels import clipped
from poleharness.analysis.leaderboard import Board, BoardEntry, html_page, markdown, to_dict
from poleharness.errors import HarnessError
from poleharness.results import atomic_write, make_dir

if TYPE_CHECKING:
    from matplotlib.figure import Figure

#: The most characters of a board's title its figure shows (the shipped titles take under 120).
TITLE_CHARACTERS = 150
#: The most lines one panel draws (two a hue of the ten, on average); a board of more entries is
#: drawn as small multiples.
PANEL_LINES = 20
#: Inches: a panel's data area (width, height); the figure's margins left (tick and axis labels),
#: bottom (the same), top (one line of title; each further line adds `TITLE_LINE`) and right; a
#: panel's title (small multiples only) and the gap between panels (the upper one's tick labels
#: and the lower one's title); the legend's gap from the data area.
AXES_SIZE = (5.0, 3.0)
LEFT, BOTTOM, TOP, RIGHT = 0.75, 0.5, 0.35, 0.1
TITLE_LINE = 0.15
PANEL_TITLE = 0.2
PANEL_GAP = 0.35 + PANEL_TITLE
LEGEND_GAP = 0.1
#: Points: the legend's labels and the title's.
LEGEND_FONT, TITLE_FONT = 6, 9
#: Markers along a line (about), and their size in points.
MARKS, MARKER_SIZE = 8, 4


def panels(entries: Sequence[BoardEntry], limit: int = PANEL_LINES) -> list[list[BoardEntry]]:
    """`entries`, in rank order, cut into the fewest runs of consecutive entries of at most
    `limit` each, their lengths differing by at most one (the longer first)."""
    count = max(1, math.ceil(len(entries) / limit))
    size, longer = divmod(len(entries), count)
    out, start = [], 0
    for number in range(count):
        end = start + size + (number < longer)
        out.append(list(entries[start:end]))
        start = end
    return out


def draw(board: Board) -> Figure:
    """The board's performance profile as a matplotlib Figure (close it when done)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from poleharness.analysis.report.canvas import TITLE_CHARACTERS_PER_INCH, TITLE_LINES, log_axes
    from poleharness.analysis.styles import figure_styles

    styles = figure_styles([(e.label, e.name) for e in board.entries],
                           "learners" if board.kind == "control" else "optimizers")
    chunks = panels(board.entries)
    several = len(chunks) > 1
    fig = plt.figure()
    every = max(1, len(board.profile_x) // MARKS)
    axes = []
    for chunk in chunks:
        ax = fig.add_axes((0, 0, 1, 1), sharex=axes[0] if axes else None, sharey=axes[0] if axes else None)
        for number, e in enumerate(chunk):
            ax.step(board.profile_x, e.profile, where="post", label=clipped(e.label), markersize=MARKER_SIZE,
                    markevery=(number % every, every), **styles[e.label].kwargs(markers=True))
        ax.set_ylabel("fraction of runs solved")
        ax.legend(fontsize=LEGEND_FONT, loc="upper left", bbox_to_anchor=(1 + LEGEND_GAP / AXES_SIZE[0], 1),
                  borderaxespad=0)
        if several:
            first, last = chunk[0].rank, chunk[-1].rank
            ax.set_title(f"rank {first}" if first == last else f"ranks {first}-{last}", fontsize=8)
        axes.append(ax)
    log_axes(axes[0], "x")
    axes[0].set_ylim(-0.02, 1.02)
    axes[-1].set_xlabel(f"{board.profile_label} (log scale)")
    renderer = fig.canvas.get_renderer()
    legend = max(ax.get_legend().get_window_extent(renderer).width for ax in axes) / fig.dpi
    width = LEFT + AXES_SIZE[0] + LEGEND_GAP + legend + RIGHT
    title = textwrap.wrap(clipped(board.title, TITLE_CHARACTERS), int(width * TITLE_CHARACTERS_PER_INCH),
                          max_lines=TITLE_LINES, placeholder=" ...") or [""]
    top = TOP + TITLE_LINE * (len(title) - 1) + (PANEL_TITLE if several else 0.0)
    height = top + len(axes) * AXES_SIZE[1] + (len(axes) - 1) * PANEL_GAP + BOTTOM
    fig.set_size_inches(width, height)
    for number, ax in enumerate(axes):
        below = BOTTOM + (len(axes) - 1 - number) * (AXES_SIZE[1] + PANEL_GAP)
        ax.set_position((LEFT / width, below / height, AXES_SIZE[0] / width, AXES_SIZE[1] / height))
    fig.suptitle("\n".join(title), fontsize=TITLE_FONT, y=1 - 0.05 / height, va="top")
    return fig


def figure(board: Board) -> bytes:
    """The board's performance profile as PNG bytes."""
    fig = draw(board)
    import matplotlib.pyplot as plt

    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=100)
    plt.close(fig)
    return buffer.getvalue()


def write(boards: list[Board], sources: Sequence[str], out: Path, gallery: str | None = None) -> list[Path]:
    """Write figures/, then leaderboard.md, leaderboard.json and leaderboard.html into `out` (the
    pages linking to `gallery` if given): each file atomically and the pages last, so a write the
    machine refuses midway never leaves a page naming a figure that is not there; then the
    figures of an earlier write's boards that this one lacks are removed."""
    if not boards:
        raise HarnessError("no runs to rank: the folders hold no run documents or summaries")
    make_dir(out / "figures")
    written = [atomic_write(out / "figures" / b.name, figure(b)) for b in boards]
    written += [atomic_write(out / "leaderboard.md", markdown(boards, sources, gallery)),
                atomic_write(out / "leaderboard.json", json.dumps(to_dict(boards, sources), indent=1) + "\n"),
                atomic_write(out / "leaderboard.html", html_page(boards, sources, gallery))]
    for stale in set((out / "figures").glob("profile-*.png")) - set(written):  # an earlier write's boards
        stale.unlink(missing_ok=True)
    return written
