"""Figures of training results: training error against flops on log axes, one panel per task,
network variant and flop budget, one line per optimizer (the median over seeds, seeds shaded), as figures
3.9-3.22; total flops against CPU seconds per run (figure 3.6); medians.md, the table of
median final errors per task, network and optimizer; for control runs the eq 5.2 trace of
trial durations per seed (figures 2.3, 2.4, 5.3, 5.5-5.8, 6.5-6.8, drawn as `CONTROL_FIGURES`
says) and the histogram of durations (figures 2.5, 6.4); and the gallery of them all
(`poleharness.analysis.gallery`: gallery.md and gallery.html, each figure beside the thesis's caption).

Result documents are untrusted data (`poleharness.results.read`): a file that is not a result
document is skipped and a rejected one named, each with a one-line note on stderr. No path is
built from a name inside a document as it stands: figure names pass it through `name_part`
(letters, digits and ``. = + _ -`` only, so no name leaves `--out`), and say what differs between
the figures of one learner (its differing parameters or preset), never a hash. Titles name the
thesis figure a plot redraws (`CONTROL_FIGURES`, `training_figure_number`) and its setting. Figures and tables are written
atomically; temporary files a killed report left in `--out` are removed first. A non-finite
value (null in the document, listed in its `nonfinite`) shows as NONFINITE_MARK in tables and as
a gap in curves.

The tables also build from bench's summary CSVs alone (`poleharness.analysis.summary_documents`,
resolving labels through the suite files), so the shipped
results/training/medians.md and results/control/*-table.md regenerate from the shipped
summaries without the run documents (tests/test_reproduction.py).
"""

from __future__ import annotations

import io
import math
import sys
import textwrap
import warnings
from collections import Counter, defaultdict
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import matplotlib.ticker  # noqa: E402
import numpy as np  # noqa: E402

from poleharness.errors import HarnessError  # noqa: E402
from poleharness.results import TEMP_SUFFIX, atomic_write, read, read_summary, restore_nonfinite  # noqa: E402
from poleharness.analysis import gallery  # noqa: E402
from poleharness.analysis.gallery import Drawn  # noqa: E402
from poleharness.analysis.summary_documents import float_or_nan  # noqa: E402
from poleharness.analysis.labels import name_part  # noqa: E402
from poleharness.analysis.styles import COLOURS, LINESTYLES, figure_styles  # noqa: E402
from poleharness.stats import (  # noqa: E402
    CONVERGED_FLOOR, at_floor, bootstrap_median_ci, converged, deterministic, fingerprint, median, trace,
    trials_or_inf,
)


#: How a non-finite value (NaN or infinity, written as null and listed in `nonfinite`) shows in
#: medians.md and control-table.md.
NONFINITE_MARK = "\u2014"


def _note(message: str) -> None:
    print(f"poleharness report: {message}", file=sys.stderr)


def load_results(results_dir: Path, note: Callable[[str], None] = _note) -> tuple[list[dict], list[dict]]:
    """Every training and control result document below `results_dir` (bench's runs/ included),
    with non-finite values restored; other JSON files are skipped and rejected ones named, each
    with one `note`. Which files are run documents comes from the folder's index
    (`poleharness.analysis.index`); the figures need the per-trial rows and curves the index does not keep,
    so each run document is read whole: while the index is brought up to date for the files it
    had not seen, and here for the others — each once."""
    from poleharness.analysis.index import Index

    if not results_dir.is_dir():
        raise HarnessError(f"no such results folder: {results_dir}")
    training, control = [], []
    fresh: dict[str, dict] = {}
    with Index(results_dir) as index:
        index.update(read_run=fresh.__setitem__)
        skipped = [(path, f"skipped {results_dir / path}: not a poleharness result document") for path in index.others()]
        rejected = [(path, f"rejected: {message}") for path, message in index.rejected()]
        for _path, message in sorted(skipped + rejected):
            note(message)
        runs = [path for path, *_ in index.runs()]
    for path in runs:
        document = fresh.pop(path, None)
        if document is None:
            try:
                document = restore_nonfinite(read(results_dir / path))
            except HarnessError as exc:  # changed since the index read it
                note(f"rejected: {exc}")
                continue
        (training if document["schema"] == "poleharness/train" else control).append(document)
    if not training and not control:
        raise HarnessError(f"no training or control results in {results_dir}")
    return training, control


def variant(document: dict) -> str:
    """A network variant's label: hidden nodes, activation, connectivity."""
    n = document["network"]
    return f"{n['n_in']}-{n['n_hidden']}-{n['n_out']} {n['activation']} {n['connectivity']}"


def _params_text(document: dict) -> str:
    return ",".join(f"{k}={v}" for k, v in sorted(document["optimizer"]["params"].items()))


def median_curve(documents: list[dict], grid: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Median, min and max over seeds of the training error reached by each flop count."""
    values = [np.full(grid.shape, np.nan)]  # a run with an empty curve adds nothing
    for d in documents:
        if not d["curve"]:
            continue
        flops = np.array([c["flops"] for c in d["curve"]], dtype=float)
        error = np.array([c["training_error"] for c in d["curve"]], dtype=float)
        error[~np.isfinite(error)] = np.nan  # a gap, not a point at infinity
        idx = np.searchsorted(flops, grid, side="right") - 1
        values.append(np.where(idx >= 0, error[np.clip(idx, 0, None)], np.nan))
    stack = np.array(values)
    with warnings.catch_warnings():  # flop counts before a run's first evaluation are all NaN
        warnings.simplefilter("ignore", RuntimeWarning)
        return np.nanmedian(stack, axis=0), np.nanmin(stack, axis=0), np.nanmax(stack, axis=0)


def write_medians(panels: dict, out: Path, floor: float = CONVERGED_FLOOR) -> Path:
    """medians.md: per task and network variant, each optimizer's median final error over seeds,
    best first, with its ratio to the best — the comparison table of the bench. A non-finite
    final error counts as worse than every finite one; a median or ratio that is not finite
    shows as NONFINITE_MARK.

    Round-off: a median below `floor` (`poleharness.stats.CONVERGED_FLOOR`, 1e-12, where its
    docstring says why) is converged and shows as "< 1e-12"; such medians tie (ordered by label)
    and their "x best" is 1. When the best is converged, a median above the floor is compared with
    the floor, not with a round-off level, and its ratio shows as a lower bound ("≥ ...")."""
    lines = ["| task | network | flops | optimizer | seeds | median final error | x best |",
             "|---|---|---|---|---|---|---|"]
    for (task, net, budget), by_optimizer in sorted(panels.items()):
        medians = {label: float(np.median([_finite_or_inf(d["metrics"]["final_error"]) for d in runs]))
                   for label, runs in by_optimizer.items()}
        best = min(at_floor(v, floor) for v in medians.values())
        for label, value in sorted(medians.items(), key=lambda kv: (at_floor(kv[1], floor), kv[0])):
            if converged(value, floor):
                shown, ratio = f"< {floor:.0e}", "1"
            else:
                ratio = _number(value / best if best > 0 else float("inf"))
                if best <= floor and math.isfinite(value):  # the best is converged: a lower bound
                    ratio = f"\u2265 {ratio}"
                shown = _number(value)
            lines.append(f"| {_cell(task)} | {net} | {budget:.0e} | {_cell(label)} | {len(by_optimizer[label])} | "
                         f"{shown} | {ratio} |")
    return atomic_write(out / "medians.md", "\n".join(lines) + "\n")


def _finite_or_inf(value: float) -> float:
    return value if math.isfinite(value) else math.inf


def _number(value: float) -> str:
    return f"{value:.3g}" if math.isfinite(value) else NONFINITE_MARK


def _cell(text: str) -> str:
    """A name from a document as one markdown table cell."""
    return " ".join(str(text).split()).replace("|", "\\|")


def report(results_dir: Path, out: Path, note: Callable[[str], None] = _note) -> list[Path]:
    """Every figure the results in `results_dir` call for, and the gallery of them
    (`poleharness.analysis.gallery`: gallery.md, gallery.html); returns the files written. A folder
    holding the chapter-4 summaries (`CHAPTER4_SUMMARIES`, e.g. results/control) also gets
    chapter4-table.md, built from them alone (`chapter4_table`; with no run documents it is the
    whole report, without a gallery)."""
    for stale in [p for kind in ("png", "md", "html") for p in out.glob(f".*.{kind}.*{TEMP_SUFFIX}")]:
        stale.unlink(missing_ok=True)  # left by a report that was killed
    table = []
    if results_dir.is_dir() and any((results_dir / name).is_file() for name, _ in CHAPTER4_SUMMARIES):
        table = [chapter4_table(results_dir, out)]
        try:
            training, control = load_results(results_dir, note)
        except HarnessError:  # summaries only: the table is the report
            return table
    else:
        training, control = load_results(results_dir, note)
    drawn: list[Drawn] = []
    written = table + (training_figures(training, out, drawn) if training else [])
    written += control_figures(control, out, drawn=drawn) if control else []
    tables = [p.name for p in written if p.suffix == ".md"]
    return written + gallery.write(drawn, tables, out)


def unique_name(name: str, taken: set[str]) -> str:
    """`name`, or with -2, -3 ... before its extension when a figure of this report already has it."""
    stem, dot, extension = name.rpartition(".")
    candidate, number = name, 1
    while candidate in taken:
        number += 1
        candidate = f"{stem}-{number}{dot}{extension}"
    taken.add(candidate)
    return candidate


@dataclass(frozen=True)
class ThesisFigure:
    """A figure of the thesis that control runs redraw, which runs it shows and how it draws them.

    `learner`, `plant` (None: any plant no other figure of the learner names, so ase-ace on the
    cart-pole is figure 2.3 and on the rig a chapter-5 figure) and `params` (learner parameters that
    must have these values, e.g. the decoder) select the runs; of several matching figures the one
    with the most conditions wins. `kind` says which of a configuration's two figures redraws it:
    the "trace" of trial durations against trials, one line per seed, or the "histogram" of all
    its durations (2.5, 6.4). `together` names learner parameters whose settings the thesis draws
    in one figure (6.6: five runs of blocks of 10 and five of 20), each setting its own line style.
    `runs`: how many runs of each setting the thesis draws (the lowest seeds are drawn: a task
    file's seeds start at 0, and the comparisons that add seeds of the same setting use higher,
    held-out ones); None draws every run.
    `smooth`: the lines are eq 5.2's trace (tau = 0.2, section 5.4.3: "for all the plots"), or the
    raw durations. `family`: the figures of one family share their axes' limits, so runs of
    different figures compare at a glance; `x_label` names the horizontal axis as the thesis's
    text does (chapter 5 plots the trace "against the number of collapses").

    Choices where the thesis's text is silent (its plots are not in the text): chapter 6's figures
    6.5-6.8 are drawn smoothed as issue 15 reads figure 6.6 (the thesis does not say; `smooth`
    False draws the raw durations); every trace is on log-log axes (section 5.4.1's "roughly
    linear appearance of the performance plots on log scales"); a family's limits are the data's,
    widened to whole decades."""

    number: str
    learner: str
    plant: str | None = None
    params: Mapping[str, Any] = field(default_factory=dict)
    kind: str = "trace"
    together: tuple[str, ...] = ()
    runs: int | None = None
    smooth: bool = True
    family: str = ""
    x_label: str = "trial (number)"

    def matches(self, plant: str, learner: str, params: Mapping[str, Any], named_plants: set[str]) -> bool:
        if learner != self.learner or (self.plant is None and plant in named_plants):
            return False
        return (self.plant in (None, plant)) and all(params.get(k) == v for k, v in self.params.items())


#: ase-ace's parameter that switches learning off after that many collapses (figure 5.3; 0: never).
LEARNING_OFF = "stop_learning_after"
#: Chapter 5's figures (section 5.4.4): ASE/ACE on the rig with the decoders of appendix D.
RIG = {"plant": "rig", "learner": "ase-ace", "family": "chapter 5", "x_label": "collapses (trials)", "runs": 3}
#: The thesis figures control figures redraw (see ThesisFigure).
CONTROL_FIGURES = (
    ThesisFigure("2.3", "ase-ace", family="chapter 2", runs=10),
    ThesisFigure("2.4", "q-boxes", family="chapter 2", runs=10),
    ThesisFigure("2.5", "random-boxes", kind="histogram"),
    ThesisFigure("5.3", params={"decoder": "864", LEARNING_OFF: 200}, **RIG),
    ThesisFigure("5.5", params={"decoder": "rig162"}, **RIG), ThesisFigure("5.6", params={"decoder": "750"}, **RIG),
    ThesisFigure("5.7", params={"decoder": "1296"}, **RIG), ThesisFigure("5.8", params={"decoder": "864", LEARNING_OFF: 0}, **RIG),
    ThesisFigure("6.4", "random-search", kind="histogram"), ThesisFigure("6.5", "simplex", family="chapter 6"),
    ThesisFigure("6.6", "simplex-sa", together=("block",), runs=5, family="chapter 6"),
    ThesisFigure("6.7", "powell", family="chapter 6"), ThesisFigure("6.8", "predictor", family="chapter 6"),
)
#: The chapter of a learner no thesis figure shows (the gallery lists its figures there).
LEARNER_CHAPTERS = {
    "watkins-q": 2, "anderson-ac": 4, "anderson-q": 4, "forward-model": 4, "brody": 4, "supervised": 4,
    "bradtke-pi": 4, "bradtke-opt": 4, "bptt": 4, "model-based": 4, "linear": 6, "predictor-eb": 6, "cma-es": 6,
    "bayesopt": 6, "nevergrad": 6,
}
#: The thesis's figure a training panel redraws, by network variant and task group (figures
#: 3.9-3.18 pair sine and abs above xor, the encoder and the pendulum data; 3.22 is classify).
TRAINING_FIGURES = {
    ("2", "function"): "3.11", ("2", "other"): "3.12", ("8", "function"): "3.13", ("8", "other"): "3.14",
    ("logsig", "function"): "3.15", ("logsig", "other"): "3.16", ("full", "function"): "3.17",
    ("full", "other"): "3.18",
}


def thesis_figures(plant: str, learner: str, params: Mapping[str, Any],
                   figures: Sequence[ThesisFigure] = CONTROL_FIGURES) -> dict[str, ThesisFigure]:
    """The thesis figure of each kind ("trace", "histogram") a configuration's figures redraw."""
    named = {f.plant for f in figures if f.learner == learner and f.plant}
    found: dict[str, ThesisFigure] = {}
    for f in figures:
        if f.matches(plant, learner, params, named):
            best = found.get(f.kind)
            if best is None or (f.plant is not None) + len(f.params) > (best.plant is not None) + len(best.params):
                found[f.kind] = f
    return found


def training_figure_number(task: str, network: dict) -> str | None:
    """The thesis figure (3.9-3.18, 3.22) whose panel a task and network redraw, if any."""
    if task == "classify":
        return "3.22"
    group = "function" if task in ("sin", "abs") else "other" if task in ("xor", "10encoder", "simpole") else None
    if group is None:
        return None
    variant = ("logsig" if network["activation"] == "logsig" else "full" if network["connectivity"] == "full"
               else str(network["n_hidden"]) if network["n_hidden"] in (2, 8) else "default")
    if variant == "default":
        return "3.9" if group == "function" else "3.10"
    return TRAINING_FIGURES.get((variant, group))


def _preset(document: dict) -> str | None:
    preset = document.get("preset")
    return str(preset) if preset else None


def control_groups(documents: list[dict]) -> dict[tuple[str, str, str], list[dict]]:
    """Control runs by plant, learner and settings (its parameters and preset; a summary row's
    label where its parameters are unknown), as control_table and the figures take them."""
    groups: dict[tuple[str, str, str], list[dict]] = defaultdict(list)
    for d in documents:
        params = d["learner"].get("params")
        text = (f"label={d.get('label')}" if params is None
                else ",".join(f"{k}={v}" for k, v in sorted(params.items())))
        if _preset(d):
            text += f";preset={_preset(d)}"
        groups[(d["plant"]["name"], d["learner"]["name"], text)].append(d)
    return dict(groups)


@dataclass
class _TraceFigure:
    """One trace figure to draw: its configurations' runs, by the setting of the `together`
    parameters that tells them apart ("" when alone), and what redraws it."""

    plant: str
    learner: str
    runs: dict[str, list[dict]]
    differs: str
    thesis: ThesisFigure | None
    chapter: int | None


def _trace_figures(groups: dict[tuple[str, str, str], list[dict]], counts: Counter,
                   settings: dict[tuple[str, str], list[dict]]) -> list[_TraceFigure]:
    """The trace figures of `groups`: one per configuration, but configurations of a thesis
    figure that differ only in its `together` parameters share one (figure 6.6's blocks)."""
    figures: dict[tuple, _TraceFigure] = {}
    for (plant, learner, _params), runs in sorted(groups.items()):
        params = runs[0]["learner"].get("params") or {}
        found = thesis_figures(plant, learner, params)
        thesis = found.get("trace")
        together = thesis.together if thesis else ()
        differs = _settings_text(runs[0], settings[(plant, learner)], exclude=together) if counts[(plant, learner)] > 1 else "-"
        key = (plant, learner, differs, thesis.number if thesis else None) if together else (plant, learner, _params)
        entry = figures.setdefault(key, _TraceFigure(plant, learner, {}, differs, thesis, _chapter(learner, found)))
        entry.runs[", ".join(f"{k}={params.get(k)}" for k in together)] = runs
    return list(figures.values())


def _decades(low: float, high: float) -> tuple[float, float]:
    """`low` and `high` widened to whole powers of ten."""
    return 10.0 ** math.floor(math.log10(low)), 10.0 ** math.ceil(math.log10(high) + 1e-12)


def _smooth(figure: _TraceFigure) -> bool:
    """Whether a trace figure draws eq 5.2's trace: as its thesis figure says; else for every
    learner but policy search, whose per-trial durations show its search as figures 6.5-6.8 do."""
    if figure.thesis:
        return figure.thesis.smooth
    return not any("policy" in t for runs in figure.runs.values() for d in runs for t in d["trials"][:1])


def _trace_lines(figure: _TraceFigure, tau: float, floor: float = 1e-2) -> list[tuple[str, str, np.ndarray]]:
    """(setting, seed label, values) per line, of the runs its thesis figure draws
    (`ThesisFigure.runs`): eq 5.2's trace of the trial durations or the raw durations
    (`_smooth`), at least `floor` s so that a log axis can show it; a non-finite duration is a gap."""
    smooth = _smooth(figure)
    lines = []
    drawn = figure.thesis.runs if figure.thesis else None
    for setting, runs in sorted(figure.runs.items()):
        for d in sorted(runs, key=lambda d: d["seed"])[:drawn]:
            seconds = np.array([t["seconds"] for t in d["trials"]], dtype=float)
            seconds[~np.isfinite(seconds)] = np.nan
            lines.append((setting, f"seed {d['seed']}", np.maximum(trace(seconds, tau) if smooth else seconds, floor)))
    return lines


def control_figures(documents: list[dict], out: Path, tau: float = 0.2, drawn: list[Drawn] | None = None) -> list[Path]:
    """Per plant and learner configuration: the trial durations against trial number on log
    axes, one line per seed — eq 5.2's trace (figures 2.3, 2.4, 5.3, 5.5-5.8, 6.5-6.8; thesis
    figures draw as `CONTROL_FIGURES` says, configurations of one figure together and a family's
    figures on the same scales) — and the histogram of all trial durations (figures 2.5, 6.4).
    `drawn` collects each figure for the gallery."""
    drawn = [] if drawn is None else drawn
    groups = control_groups(documents)
    configurations = Counter(key[:2] for key in groups)
    written = [control_table(groups, out)]
    settings: dict[tuple[str, str], list[dict]] = defaultdict(list)  # per plant and learner: what differs
    for (plant, learner, _params), runs in groups.items():
        settings[(plant, learner)].append(runs[0]["learner"].get("params") or {})
    taken: set[str] = set()
    traces = _trace_figures(groups, configurations, settings)
    lines = [_trace_lines(f, tau) for f in traces]
    limits = _family_limits(traces, lines)
    for f, drawn_lines in zip(traces, lines):
        first = next(iter(f.runs.values()))[0]
        tag = f"{name_part(f.plant)}-{name_part(f.learner)}"
        if f.differs != "-":  # several settings of one learner: the file name says which
            tag += "-" + name_part(f.differs.replace(", ", "-"))
        setting, number = _setting_line(f.plant, f.learner, f.differs, first), f.thesis.number if f.thesis else None
        fig, ax = plt.subplots(figsize=(7, 4.5))
        styles = {s: LINESTYLES[i % len(LINESTYLES)] for i, s in enumerate(sorted(f.runs))}
        for i, (together, seed, values) in enumerate(drawn_lines):
            label = f"{together}, {seed}" if together else seed
            ax.plot(np.arange(1, len(values) + 1), values, lw=1, label=label, color=COLOURS[i % len(COLOURS)],
                    linestyle=styles[together])
        _log_axes(ax)
        if f.thesis and f.thesis.family in limits:
            xlim, ylim = limits[f.thesis.family]
            ax.set_xlim(*xlim)
            ax.set_ylim(*ylim)
        ax.set_xlabel(f.thesis.x_label if f.thesis else "trial (number)")
        ax.set_ylabel(f"trace of trial duration, s (eq 5.2, tau = {tau})" if _smooth(f) else "trial duration, s")
        ax.set_title(f"{f'figure {number}: ' if number else ''}{setting}", fontsize=9)
        if len(drawn_lines) <= 12:
            ax.legend(fontsize=7, ncol=2)
        ax.grid(True, which="both", alpha=0.3)
        written.append(_save(fig, out, unique_name(f"trace-{tag}.png", taken), drawn, number,
                             f.chapter, ("control-table.md",)))
    for (plant, learner, _params), runs in sorted(groups.items()):
        written.append(_histogram(plant, learner, runs, settings[(plant, learner)], configurations[(plant, learner)] > 1,
                                  out, taken, drawn))
    return written


def _family_limits(traces: list[_TraceFigure], lines: list[list[tuple[str, str, np.ndarray]]]
                   ) -> dict[str, tuple[tuple[float, float], tuple[float, float]]]:
    """Per figure family, the axes' limits its figures share: trials from 1 to the longest run's,
    the values' range, both widened to whole decades."""
    spans: dict[str, list[float]] = {}
    for f, drawn_lines in zip(traces, lines):
        if not (f.thesis and f.thesis.family and drawn_lines):
            continue
        values = np.concatenate([v for *_, v in drawn_lines])
        values = values[np.isfinite(values)]
        if values.size:
            trials, low, high = spans.get(f.thesis.family, (1, math.inf, 0.0))
            spans[f.thesis.family] = [max(trials, max(len(v) for *_, v in drawn_lines)), min(low, values.min()),
                                      max(high, values.max())]
    return {family: ((1.0, _decades(1, trials)[1]), _decades(low, high)) for family, (trials, low, high) in spans.items()}


def _chapter(learner: str, found: Mapping[str, ThesisFigure]) -> int | None:
    """The chapter of a configuration's figures: its thesis figures' (`thesis_figures`), else its
    learner's (`LEARNER_CHAPTERS`)."""
    for thesis in found.values():
        return int(thesis.number.split(".")[0])
    return LEARNER_CHAPTERS.get(learner)


def _setting_line(plant: str, learner: str, differs: str, first: dict) -> str:
    """What a control figure shows, for its title: learner, its differing settings, plant, start
    and success criterion."""
    where = f"{plant}"
    if "start" in first and "budget" in first:
        where += f" from {first['start']['name']}, success = {first['budget']['max_steps']} steps"
    return f"{learner}{f' ({differs})' if differs != '-' else ''} on {where}"


def _histogram(plant: str, learner: str, runs: list[dict], others: list[dict], several: bool, out: Path,
               taken: set[str], drawn: list[Drawn]) -> Path:
    """The histogram of a configuration's trial durations on log axes (figures 2.5, 6.4)."""
    differs = _settings_text(runs[0], others) if several else "-"
    tag = f"{name_part(plant)}-{name_part(learner)}"
    if differs != "-":
        tag += "-" + name_part(differs.replace(", ", "-"))
    params = runs[0]["learner"].get("params") or {}
    thesis = thesis_figures(plant, learner, params)
    fig, ax = plt.subplots(figsize=(7, 4.5))
    every = np.array([t["seconds"] for d in runs for t in d["trials"]], dtype=float)
    seconds = every[np.isfinite(every)]
    if seconds.size:
        bins = np.geomspace(max(seconds.min(), 0.02), max(seconds.max(), 0.04) * 1.01, 40)
        ax.hist(np.maximum(seconds, 0.02), bins=bins)
        _log_axes(ax, "y")  # so that the rare long trials show
    _log_axes(ax, "x")
    ax.set_xlabel("trial duration, s")
    ax.set_ylabel("trials")
    longest = f", longest {seconds.max():.3g} s" if seconds.size else ""
    odd = f", {every.size - seconds.size} non-finite" if every.size > seconds.size else ""
    number = thesis["histogram"].number if "histogram" in thesis else None
    ax.set_title(f"{f'figure {number}: ' if number else ''}{_setting_line(plant, learner, differs, runs[0])}: "
                 f"{every.size} trials{longest}{odd}", fontsize=9)
    ax.grid(True, alpha=0.3)
    return _save(fig, out, unique_name(f"durations-{tag}.png", taken), drawn, number,
                 _chapter(learner, thesis), ("control-table.md",))


def control_table(groups: dict[tuple[str, str, str], list[dict]], out: Path) -> Path:
    """control-table.md: per plant and learner configuration, successes out of the seeds and the
    median trials to success with its 95% bootstrap interval (a seed that never succeeds counts as
    infinitely many trials, so the median exists only when more than half succeed).

    A configuration whose runs are one run repeated (`poleharness.stats.deterministic`: every
    seed gave the same trials, trials to success, steps, flops and best duration, e.g. `simplex`
    from its fixed start) is reported as one run: seeds "1 (deterministic: N seeds identical)",
    successes "0/1" or "1/1", its trials to success, and no interval (copies have no spread).
    Settings name the parameters that differ between the configurations of a learner, and a
    preset (`preset=thesis`)."""
    lines = ["| plant | learner | settings | seeds | successes | median trials to success | 95% CI |",
             "|---|---|---|---|---|---|---|"]
    show = lambda v: "inf" if math.isinf(v) else f"{v:g}"  # inf: never succeeded (not a NaN)
    settings: dict[tuple[str, str], list[dict]] = defaultdict(list)  # per plant and learner: what differs
    for (plant, learner, _params), runs in groups.items():
        settings[(plant, learner)].append(runs[0]["learner"].get("params") or {})
    for (plant, learner, _params), runs in sorted(groups.items()):
        params = _cell(_settings_text(runs[0], settings[(plant, learner)]))
        values = trials_or_inf([d["metrics"]["trials_to_success"] for d in runs])
        if deterministic([(d["seed"], fingerprint(d["metrics"])) for d in runs]):
            success = int(np.isfinite(values[0]))
            lines.append(f"| {_cell(plant)} | {_cell(learner)} | {params} | 1 (deterministic: {len(runs)} seeds "
                         f"identical) | {success}/1 | {show(values[0])} | - |")
            continue
        low, high = bootstrap_median_ci(values, seed=0)
        successes = int(np.isfinite(values).sum())
        lines.append(f"| {_cell(plant)} | {_cell(learner)} | {params} | {len(runs)} | {successes} | {show(median(values))} | "
                     f"{show(low)} to {show(high)} |")
    return atomic_write(out / "control-table.md", "\n".join(lines) + "\n")


def _settings_text(document: dict, others: list[dict], exclude: Sequence[str] = ()) -> str:
    """A configuration's settings cell: the parameters (but `exclude`) whose values differ among
    the learner's configurations, then its preset; a summary row without parameters shows its label."""
    mine = document["learner"].get("params")
    if mine is None:
        label, name = str(document.get("label", "")), document["learner"]["name"]
        parts = [label] if label and label != name else []
    else:
        varying = sorted(k for k in mine if k not in exclude and len({repr(p.get(k)) for p in others}) > 1)
        parts = [", ".join(f"{k}={mine[k]}" for k in varying)] if varying else []
    if _preset(document):
        parts.append(f"preset={_preset(document)}")
    return ", ".join(parts) or "-"


#: A one-axes figure's margins, inches: left, bottom, right, top (room for the tick labels, the
#: axis labels and a one-line title of fontsize 9).
MARGINS = (0.8, 0.55, 0.15, 0.3)
#: How many characters of a fontsize-9 title fit in an inch of figure width; longer titles wrap.
TITLE_CHARACTERS_PER_INCH = 13
_SUPERSCRIPT = str.maketrans("-0123456789", "\u207b\u2070\u00b9\u00b2\u00b3\u2074\u2075\u2076\u2077\u2078\u2079")


class PowerFormatter(matplotlib.ticker.LogFormatter):
    """Log-axis tick labels as plain text, "10\u207b\u00b3" and "2\u00d710\u207b\u00b3", as matplotlib's
    default (LogFormatterSciNotation) writes them but without its mathtext parser, which took a
    sixth of a report's time; which ticks are labelled is LogFormatter's rule, as before."""

    def _num_to_string(self, x: float, vmin: float, vmax: float) -> str:
        exponent = math.floor(math.log10(x) + 1e-9)
        mantissa = round(x / 10.0**exponent, 6)
        power = "10" + str(exponent).translate(_SUPERSCRIPT)
        return power if mantissa == 1 else f"{mantissa:g}\u00d7{power}"


def _log_axes(ax, which: str = "xy") -> None:
    """Log scales on the axes of `which`, labelled by PowerFormatter."""
    for name in which:
        axis = ax.xaxis if name == "x" else ax.yaxis
        (ax.set_xscale if name == "x" else ax.set_yscale)("log")
        axis.set_major_formatter(PowerFormatter(labelOnlyBase=False))
        axis.set_minor_formatter(PowerFormatter(labelOnlyBase=False))


def _save(fig, out: Path, name: str, drawn: list[Drawn], number: str | None = None, chapter: int | None = None,
          tables: tuple[str, ...] = (), caption: str | None = None) -> Path:
    """Write a figure to `out/name` atomically (`name` is built from `name_part`s only) and add it
    to `drawn` for the gallery with its `caption` (by default its title without the thesis figure
    number)."""
    if caption is None:
        title = fig.axes[0].get_title()
        caption = title.removeprefix(f"figure {number}: ") if number else title
    if len(fig.axes) == 1:  # fixed margins: tight_layout would lay every tick label out once more
        width, height = fig.get_size_inches()
        ax = fig.axes[0]
        title = textwrap.wrap(ax.get_title(), int(width * TITLE_CHARACTERS_PER_INCH)) or [""]
        ax.set_title("\n".join(title), fontsize=9)
        top = MARGINS[3] + 0.15 * (len(title) - 1)
        fig.subplots_adjust(left=MARGINS[0] / width, bottom=MARGINS[1] / height, right=1 - MARGINS[2] / width,
                            top=1 - top / height)
    else:
        fig.tight_layout()
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=110)
    plt.close(fig)
    path = atomic_write(out / name, buffer.getvalue())
    drawn.append(Drawn(path, caption, number, chapter, tables))
    return path


def training_panels(documents: list[dict]) -> dict[tuple[str, str, float], dict[str, list[dict]]]:
    """Training runs by task, network variant and flop budget, then by optimizer label (its name,
    with its parameters when the panel has several settings of it)."""
    grouped: dict[tuple[str, str, float], list[dict]] = defaultdict(list)
    for d in documents:
        grouped[(d["task"]["name"], variant(d), d["budget"]["max_flops"])].append(d)
    panels: dict[tuple[str, str, float], dict[str, list[dict]]] = {}
    for key, runs in grouped.items():
        settings: dict[str, set[str]] = defaultdict(set)
        for d in runs:
            settings[d["optimizer"]["name"]].add(_params_text(d))
        panels[key] = defaultdict(list)
        for d in runs:
            label = d["optimizer"]["name"]
            if len(settings[label]) > 1:  # the same optimizer with several settings: say which
                label += " " + _params_text(d)
            panels[key][label].append(d)
    return panels


def training_figures(documents: list[dict], out: Path, drawn: list[Drawn] | None = None) -> list[Path]:
    """Error against flops per task, network variant and budget; medians.md; flops against CPU.
    `drawn` collects each figure for the gallery."""
    drawn = [] if drawn is None else drawn
    panels = training_panels(documents)
    written = []
    for (task, net, top), by_optimizer in sorted(panels.items()):
        fig, ax = plt.subplots(figsize=(7, 4.5))
        first = min((c["flops"] for runs in by_optimizer.values() for d in runs for c in d["curve"][:1]), default=1)
        grid = np.geomspace(max(first, 1), top, 200)
        styles = figure_styles([(label, runs[0]["optimizer"]["name"]) for label, runs in by_optimizer.items()])
        many = len(by_optimizer) > len(COLOURS)  # markers too where lines are many
        for label, runs in sorted(by_optimizer.items()):
            med, low, high = median_curve(runs, grid)
            (line,) = ax.plot(grid, med, label=f"{label} ({len(runs)})", markevery=20, markersize=4,
                              **styles[label].kwargs(markers=many))
            if len(runs) > 1:
                ax.fill_between(grid, low, high, color=line.get_color(), alpha=0.15, linewidth=0)
        _log_axes(ax)
        ax.set_xlabel("floating-point operations (flops)")
        ax.set_ylabel("training error" + (" (-log probability)" if runs[0]["task"]["loss"] == "logprob" else ""))
        number = training_figure_number(task, runs[0]["network"])
        ax.set_title(f"{f'figure {number}: ' if number else ''}{task}, {net} network, {top:.0e} flops", fontsize=9)
        ax.legend(fontsize=7, ncol=2)
        ax.grid(True, which="both", alpha=0.3)
        written.append(_save(fig, out, f"error-{name_part(task)}-{net.replace(' ', '_')}-{top:.0e}.png", drawn, number,
                             3, ("medians.md",)))
    written.append(write_medians(panels, out))
    written += direct_inverse_figures(documents, out, drawn)
    fig, ax = plt.subplots(figsize=(6, 4.5))
    flops = np.array([d["metrics"]["flops"] for d in documents], dtype=float)
    cpu = np.array([d["metrics"]["cpu_s"] for d in documents])
    ax.scatter(flops, cpu, s=8, alpha=0.6)
    ax.set_xlabel("flops")
    ax.set_ylabel("CPU seconds")
    ax.set_title("flops against CPU seconds (figure 3.6)")
    ax.grid(True, alpha=0.3)
    written.append(_save(fig, out, "flops-cpu.png", drawn, "3.6", caption="flops against CPU seconds, every training run"))
    return written


#: The extras a training result needs for figure 4.1 (`poleharness.plugins.tasks.direct_inverse`).
DIRECT_INVERSE_EXTRAS = ("characteristic", "samples", "interpolation")


def direct_inverse_figures(documents: list[dict], out: Path, drawn: list[Drawn] | None = None) -> list[Path]:
    """Figure 4.1 for every task, network variant and optimizer whose runs record a plant
    characteristic, its samples and a network's interpolation of the inverse (the
    `direct-inverse` task's extras), from the run of the lowest seed: above, the plant's
    input/output characteristic with the samples as circles; below, the true inverse (solid; the
    characteristic with its axes exchanged, one-to-many) and the network's interpolation (dotted),
    the lower pane's vertical axis cut at half the inverse's span beyond it. `drawn` collects each
    figure for the gallery."""
    drawn = [] if drawn is None else drawn
    chosen: dict[tuple[str, str, str], dict] = {}
    for d in documents:
        extras = d.get("extras") or {}
        if not all(isinstance(extras.get(k), dict) for k in DIRECT_INVERSE_EXTRAS):
            continue
        key = (d["task"]["name"], variant(d), d["optimizer"]["name"])
        if key not in chosen or d["seed"] < chosen[key]["seed"]:
            chosen[key] = d
    written = []
    for (task, net, optimizer), d in sorted(chosen.items()):
        try:  # untrusted data: equal-length lists of numbers, or no figure
            curve, samples, fit = ({axis: np.asarray(d["extras"][k][axis], dtype=float) for axis in ("u", "y")}
                                   for k in DIRECT_INVERSE_EXTRAS)
        except (KeyError, TypeError, ValueError):
            continue
        if any(part["u"].ndim != 1 or part["u"].shape != part["y"].shape for part in (curve, samples, fit)):
            continue
        fig, (upper, lower) = plt.subplots(2, 1, figsize=(6, 7))
        upper.plot(curve["u"], curve["y"], "k-", lw=1)
        upper.plot(samples["u"], samples["y"], "o", mfc="none", color="k")
        upper.set_xlabel("plant input u")
        upper.set_ylabel("plant output y")
        upper.set_title("plant characteristic and samples")
        lower.plot(curve["y"], curve["u"], "k-", lw=1, label="inverse of the plant")
        lower.plot(fit["y"], fit["u"], "k:", lw=1.5, label=f"{net} network ({optimizer}, seed {d['seed']})")
        span = float(np.ptp(curve["u"])) or 1.0  # the network may leave the inverse's range far: cut at half a span
        lower.set_ylim(float(curve["u"].min()) - span / 2, float(curve["u"].max()) + span / 2)
        lower.set_xlabel("demanded output y")
        lower.set_ylabel("control action u")
        lower.set_title("inverse and the network's interpolation")
        lower.legend(fontsize=7)
        for ax in (upper, lower):
            ax.grid(True, alpha=0.3)
        written.append(_save(fig, out, f"fig4.1-{name_part(task)}-{name_part(optimizer)}-{net.replace(' ', '_')}.png",
                             drawn, "4.1", tables=("medians.md",),
                             caption=f"the direct inverse problem: {task}, {net} network trained by {optimizer}, "
                                     f"seed {d['seed']}"))
    return written


#: The summaries the chapter-4 comparison reads (file name below the results folder, what it holds).
CHAPTER4_SUMMARIES = (
    ("forward-model-summary.csv", "forward-model (section 4.1.5)"),
    ("brody-summary.csv", "brody (section 4.1.6)"),
    ("supervised-summary.csv", "supervised (section 4.1.1)"),
    ("anderson-ac-summary.csv", "anderson-ac (section 4.1.7)"),
    ("anderson-q-summary.csv", "anderson-q (section 4.1.7)"),
    ("chapter2-summary.csv", "the boxes learners of chapter 2"),
    ("policy-search-summary.csv", "the policy-search learners of chapter 6"),
)
#: The literature's figure for each learner, as section 4.1 reports it (trials = collapses).
LITERATURE = {
    "forward-model": "5,000-30,000 collapses (Jordan and Jacobs 1990)",
    "brody": "under 800 trials in 8 of 11, most under 300; 3 failed (Brody 1992)",
    "anderson-ac": "about 6000 collapses (Anderson 1989)",
    "anderson-q": "3000 with hidden-unit restarting, 6000 without (Anderson 1993)",
    "supervised": "no figure: the clone should balance as its teacher does (section 4.1.1)",
}


def chapter4_table(results_dir: Path, out: Path) -> Path:
    """chapter4-table.md: the chapter-4 neural controllers beside the chapter-2 and chapter-6
    learners, from the summaries of `CHAPTER4_SUMMARIES` found in `results_dir` (a missing one is
    listed as not run). One row per suite and learner label: successes out of the seeds, the
    median trials to success with its 95% bootstrap interval (`bootstrap_median_ci`, a failing
    seed counting as infinitely many trials, as control-table.md), and per run the median of the
    longest trial in seconds, the total simulated steps, flops and wall seconds; then the
    literature's figure (`LITERATURE`).
    A row repeated over seeds (`deterministic`) is one run, as in control-table.md."""
    show = lambda v: "inf" if math.isinf(v) else f"{v:g}"
    lines = ["| learner | suite | seeds | successes | median trials to success | 95% CI | longest trial, s | "
             "steps per run | flops per run | wall s per run | literature |", "|---|---|---|---|---|---|---|---|---|---|---|"]
    missing = []
    for name, what in CHAPTER4_SUMMARIES:
        path = results_dir / name
        if not path.is_file():
            missing.append(f"{what}: {name} not run")
            continue
        groups: dict[tuple[str, str], list[dict]] = defaultdict(list)
        for row in read_summary(path):
            groups[(row.get("suite", ""), row["learner"])].append(row)
        for (suite, label), rows in groups.items():
            values = trials_or_inf([int(r["trials_to_success"]) if r["trials_to_success"] else None for r in rows])
            per_run = [float(np.median([float_or_nan(r[k]) for r in rows]))
                       for k in ("best_duration_s", "total_steps", "flops", "wall_s")]
            learner = rows[0].get("learner_name") or label
            literature = _cell(next((text for key, text in LITERATURE.items()  # "anderson-ac (authors' setting)" too
                                     if learner == key or learner.startswith(key + " ")), "-"))
            metrics = lambda r: {"trials": int(r["trials"]), "trials_to_success": r["trials_to_success"] or None,
                                 "best_duration_s": r["best_duration_s"], "total_steps": r["total_steps"],
                                 "flops": r["flops"]}
            if len(rows) > 1 and deterministic([(int(r["seed"]), fingerprint(metrics(r))) for r in rows]):
                seeds, successes, interval = f"1 ({len(rows)} identical)", f"{int(np.isfinite(values[0]))}/1", "-"
                middle = values[0]
            else:
                low, high = bootstrap_median_ci(values, seed=0)
                seeds, successes, interval = str(len(rows)), f"{int(np.isfinite(values).sum())}/{len(rows)}", \
                    f"{show(low)} to {show(high)}"
                middle = median(values)
            lines.append(f"| {_cell(label)} | {_cell(suite)} | {seeds} | {successes} | {show(middle)} | {interval} | "
                         f"{per_run[0]:.4g} | {per_run[1]:.3g} | {per_run[2]:.3g} | {per_run[3]:.3g} | {literature} |")
    notes = ["", "Trials to success: the trial that first lasted the suite's max_steps (100,000 steps = 2000 s; "
             "90,000 = 1800 s for policy search); a seed that never succeeded counts as infinitely many. The longest trial, steps, "
             "flops and wall seconds are medians over the suite's runs; brody's flops include its world model's pre-training, "
             "charged to every run (`pretrain_flops`; docs/chapter4-jordan.md gives it apart from the learning's)."]
    notes += [f"- {m}" for m in missing]
    return atomic_write(out / "chapter4-table.md", "\n".join(lines + notes) + "\n")
