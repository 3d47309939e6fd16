"""One style per entry: built-ins distinct, a plugin's name hashed to a free slot, and within any
figure no two lines share colour and line style."""

from __future__ import annotations

from hypothesis import given, settings
from hypothesis import strategies as st

from poleharness.analysis.styles import BUILTIN, SLOTS, figure_styles, slot, style


def _look(s) -> tuple[str, str]:
    return s.colour, s.linestyle


def test_built_in_entries_all_look_different():
    for kind, names in BUILTIN.items():
        looks = [_look(style(n, kind)) for n in names]
        assert len(set(looks)) == len(names) <= SLOTS, kind


def test_a_plugin_name_takes_a_free_slot_the_same_every_time():
    first = slot("ice-optimizer", "optimizers")
    assert first == slot("ice-optimizer", "optimizers") and first >= len(BUILTIN["optimizers"])
    assert all(slot(f"plugin-{n}", "learners") >= len(BUILTIN["learners"]) for n in range(50))


@settings(max_examples=60, deadline=None)
@given(st.lists(st.sampled_from(BUILTIN["optimizers"] + ("ice", "fire", "x1", "x2")), min_size=1, max_size=40),
       st.integers(0, 3))
def test_no_two_lines_of_a_figure_look_alike(names, variants):
    entries = [(f"{n} v{k}" if k else n, n) for n in sorted(set(names)) for k in range(variants + 1)]
    styles = figure_styles(entries)
    looks = {_look(s) for s in styles.values()}
    assert len(looks) == min(len(entries), SLOTS)  # colour and line style while they last
    assert len({(s.colour, s.linestyle, s.marker) for s in styles.values()}) == len(entries)  # then markers


def test_an_entry_keeps_its_style_across_figures_with_other_entries():
    one = figure_styles([(n, n) for n in ("gd", "scg", "bfgslnsrch", "scipy-bfgs")])
    two = figure_styles([(n, n) for n in ("scg", "rprop", "scipy-bfgs", "qp", "ice")])
    assert one["scg"] == two["scg"] == style("scg") and one["scipy-bfgs"] == two["scipy-bfgs"]
    variants = figure_styles([("simplex-sa block 10", "simplex-sa"), ("simplex-sa block 20", "simplex-sa")], "learners")
    assert variants["simplex-sa block 10"] == style("simplex-sa", "learners")
    assert variants["simplex-sa block 20"].colour == style("simplex-sa", "learners").colour
    assert variants["simplex-sa block 20"].linestyle != variants["simplex-sa block 10"].linestyle
