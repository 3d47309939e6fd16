"""Decoders: every state in exactly one box (or none outside a bounded decoder), edges, errors."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from poleharness.decoder import Decoder
from poleharness.errors import HarnessError
from poleharness.plugins.decoders.boxes import BARTO162, RIG162, RIG750, RIG864, RIG1296

ALL = (BARTO162, RIG162, RIG1296, RIG864, RIG750)
states = st.tuples(st.floats(-1.0, 1.0), st.floats(-5, 5), st.floats(-3, 3), st.floats(-3, 3))


def test_box_counts_follow_appendix_d():
    assert [d.n_boxes for d in ALL] == [162, 162, 1296, 864, 750]


@given(states)
def test_every_state_is_in_exactly_one_box_or_none_outside_the_bounds(s):
    theta_in = abs(s[0]) < math.radians(12) and abs(s[2]) < 2.4
    for decoder in ALL:
        x = decoder.occupancy(s)
        bounded = decoder is BARTO162
        if bounded and not theta_in:
            assert x.sum() == 0 and decoder.box(s) == -1
        else:
            assert x.sum() == 1 and 0 <= decoder.box(s) < decoder.n_boxes and x[decoder.box(s)] == 1


@given(st.sampled_from(ALL), st.data())
def test_a_value_on_an_edge_belongs_to_the_box_above(decoder, data):
    var = data.draw(st.integers(0, 3))
    edges = decoder.edges[var]
    k = data.draw(st.integers(0, len(edges) - 1))
    s = [0.001, 0.001, 0.001, 0.001]
    s[var] = edges[k]
    above = list(s)
    above[var] = edges[k] + 1e-9
    below = list(s)
    below[var] = edges[k] - 1e-9
    assert decoder.box(s) == decoder.box(above) != decoder.box(below)


def test_boxes_enumerate_all_regions():
    """Each region centre of every decoder maps to a distinct box."""
    for decoder in (RIG750, BARTO162):
        centres = []
        for edges, lo, hi in zip(decoder.edges, decoder.low, decoder.high, strict=True):
            bounds = [max(lo, edges[0] - 1.0)] + list(edges) + [min(hi, edges[-1] + 1.0)]
            centres.append([(a + b) / 2 for a, b in zip(bounds, bounds[1:], strict=False)])
        boxes = {decoder.box((a, b, c, d))
                 for a in centres[0] for b in centres[1] for c in centres[2] for d in centres[3]}
        assert boxes == set(range(decoder.n_boxes))


def test_nan_is_in_no_box():
    assert RIG1296.box([math.nan, 0, 0, 0]) == -1


def test_table_units_are_degrees_and_metres():
    d = Decoder.from_table("t", "test", {"theta_deg": [0], "theta_dot_deg": [90], "x_m": [1], "x_dot_m": [2]})
    assert d.edges == ((0.0,), (math.pi / 2,), (1.0,), (2.0,))
    assert d.box([0.1, 1.0, 0.0, 0.0]) == 1 and d.box([0.1, 1.6, 0.0, 0.0]) == 3


@pytest.mark.parametrize(
    "table, message",
    [
        ({"theta_deg": [1, 0], "theta_dot_deg": [0], "x_m": [0], "x_dot_m": [0]},
         "theta_deg edges must be finite and strictly increasing"),
        ({"theta_deg": [0, 0], "theta_dot_deg": [0], "x_m": [0], "x_dot_m": [0]}, "strictly increasing"),
        ({"theta_deg": [0], "theta_dot_deg": [0], "x_m": [0]}, "missing: x_dot_m"),
        ({"theta_deg": [0], "theta_dot_deg": [0], "x_m": [0], "x_dot_m": [0], "y": [1]}, "unknown: y"),
        ({"theta_deg": ["a"], "theta_dot_deg": [0], "x_m": [0], "x_dot_m": [0]}, "theta_deg must be a list of numbers"),
    ],
)
def test_bad_partitions_are_rejected(table, message):
    with pytest.raises(HarnessError, match=message):
        Decoder.from_table("bad", "bad", table)


def test_decoders_are_listed(cli):
    rows = cli("list", "decoders", "--json").json()
    assert [r["name"] for r in rows] == ["1296", "750", "864", "barto162", "rig162"]
    assert all(r["distribution"] == "poleharness" for r in rows)


def test_a_task_file_can_define_a_decoder(cli, tmp_path):
    suite = tmp_path / "mine.toml"
    suite.write_text("""
kind = "control"
plant = "barto"
learner = "linear"
seeds = 1
max_trials = 1
max_steps = 10
[decoders.mine]
theta_deg = [-6, 0, 6]
theta_dot_deg = [-50, 50]
x_m = [0]
x_dot_m = [0]
""")
    from poleharness.bench.suite import load
    from poleharness.engine.setup import setup
    from poleharness.registry.manager import Registry

    (job,) = load(suite)
    registry = Registry.load(strict=True)
    s = setup(job.spec, registry)
    assert s.learner.registry.get("decoders", "mine").n_boxes == 4 * 3 * 2 * 2
    assert "mine" not in registry.names("decoders")  # the run's own, not the registry's it was given
    bad = tmp_path / "bad.toml"
    bad.write_text(suite.read_text().replace("[-6, 0, 6]", "[6, 0, -6]"))
    r = cli("bench", str(bad), "--out", str(tmp_path / "o"))
    assert r.code == 2 and "decoder 'mine': theta_deg edges must be finite and strictly increasing" in r.err
    assert r.err.count("\n") == 1
    assert np.isfinite(s.learner.registry.get("decoders", "mine").edges[0]).all()


def test_two_task_files_may_define_one_decoder_name_differently(cli, tmp_path):
    """A task file's decoder belongs to its runs only: in one bench, a later suite neither sees an
    earlier suite's decoder nor conflicts with its own definition of the name."""
    suites = tmp_path / "suites"
    suites.mkdir()
    for stem, edges, first in (("a", "[-6, 0, 6]", 0), ("b", "[-1, 1]", 1)):
        (suites / f"{stem}.toml").write_text(f"""
kind = "control"
plant = "barto"
learner = "ase-ace"
seeds = 1
first_seed = {first}
max_trials = 1
max_steps = 10
[params]
decoder = "mine"
[decoders.mine]
theta_deg = {edges}
theta_dot_deg = [-50, 50]
x_m = [0]
x_dot_m = [0]
""")
    (suites / "c.toml").write_text('kind = "control"\nplant = "barto"\nlearner = "ase-ace"\nseeds = 1\n'
                                   'max_trials = 1\nmax_steps = 10\n[params]\ndecoder = "mine"\n')
    r = cli("bench", str(suites / "a.toml"), "--out", str(tmp_path / "one"))
    assert r.code == 0, r.err
    r = cli("bench", str(suites), "--out", str(tmp_path / "all"))
    assert r.code == 2 and "unknown decoder 'mine'" in r.err  # c.toml defines none: a's does not leak into it
    (suites / "c.toml").unlink()
    r = cli("bench", str(suites), "--out", str(tmp_path / "all"))
    assert r.code == 0, r.err  # before the fix: "decoder 'mine' is already registered" at planning
    assert "2 jobs, 2 distinct runs" in r.out
