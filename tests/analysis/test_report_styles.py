"""Figures a reader can tell apart: the sixteen-optimizer error figure gives every entry its own
colour and line style, and an entry keeps its style in a figure with other entries."""

from __future__ import annotations

import matplotlib.colors as mcolors
import pytest

from poleharness.analysis.report import canvas, training
from poleharness.analysis.styles import BUILTIN, style
from poleharness.engine.train import TrainSpec, train

OPTIMIZERS = BUILTIN["optimizers"]


@pytest.fixture(scope="module")
def documents(registry):
    return [train(TrainSpec("sin", name, seed=0, max_flops=2e4), registry, ["test"]) for name in OPTIMIZERS]


def _drawn(documents, tmp_path, monkeypatch) -> dict[str, tuple[str, str]]:
    """label -> (colour, line style) of every line of the error figure that training_figures draws."""
    seen: dict[str, tuple[str, str]] = {}
    save = canvas.save

    def capture(fig, out, name, *args, **kwargs):
        if name.startswith("error-"):
            for line in fig.axes[0].get_lines():
                seen[line.get_label().rsplit(" (", 1)[0]] = (mcolors.to_hex(line.get_color()), line.get_linestyle())
        return save(fig, out, name, *args, **kwargs)

    monkeypatch.setattr(training, "save", capture)
    tmp_path.mkdir(parents=True, exist_ok=True)
    training.training_figures(documents, tmp_path)
    return seen


def test_no_two_of_sixteen_optimizers_share_colour_and_line_style(documents, tmp_path, monkeypatch):
    drawn = _drawn(documents, tmp_path, monkeypatch)
    assert set(drawn) == set(OPTIMIZERS)
    assert len(set(drawn.values())) == len(OPTIMIZERS)
    for pair in (("bfgslnsrch", "scipy-bfgs"), ("bfgslinmin", "scgrbp"), ("dfplinmin", "scipy-lbfgsb")):
        assert drawn[pair[0]] != drawn[pair[1]], pair


def test_an_entry_keeps_its_style_in_a_figure_of_other_entries(documents, tmp_path, monkeypatch):
    everyone = _drawn(documents, tmp_path / "all", monkeypatch)
    some = _drawn([d for d in documents if d["optimizer"]["name"] in ("scg", "rprop", "scipy-bfgs")],
                  tmp_path / "some", monkeypatch)
    assert set(some) == {"scg", "rprop", "scipy-bfgs"}
    for name, look in some.items():
        assert look == everyone[name] == (style(name).colour, style(name).linestyle)
