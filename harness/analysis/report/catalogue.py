"""The thesis figures a report redraws: which runs each shows and how it draws them, the
chapter of every learner no figure shows, and the training panels' figure numbers."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any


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
    6.5-6.8 are drawn smoothed, the harness's reading of figure 6.6 (the thesis does not say; `smooth`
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
    ThesisFigure("5.7", params={"decoder": "1296"}, **RIG),
    ThesisFigure("5.8", params={"decoder": "864", LEARNING_OFF: 0}, **RIG),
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


def chapter_of(learner: str, found: Mapping[str, ThesisFigure]) -> int | None:
    """The chapter of a configuration's figures: its thesis figures' (`thesis_figures`), else its
    learner's (`LEARNER_CHAPTERS`)."""
    for thesis in found.values():
        return int(thesis.number.split(".")[0])
    return LEARNER_CHAPTERS.get(learner)
