"""The `direct-inverse` training task (section 4.1.2) and report's figure 4.1."""

from __future__ import annotations

import numpy as np
import pytest

from poleharness.analysis.report.training import direct_inverse_figures, training_figures
from poleharness.engine.train import TrainSpec, train
from poleharness.plugins.tasks.direct_inverse import DirectInverse, characteristic
from poleharness.registry.manager import Registry


@pytest.fixture(scope="module")
def doc():
    registry = Registry.load(strict=False, warn=lambda m: None)
    return train(TrainSpec("direct-inverse", "scg", seed=0, max_flops=1e6), registry, ["poleharness", "test"])


def test_samples_a_folded_characteristic_whose_inverse_is_one_to_many():
    task = DirectInverse()
    u = np.round(np.linspace(-2.5, 2.5, 26), 12)
    assert np.allclose(task.t[:, 0], u) and np.allclose(task.x[:, 0], u**3 - 3 * u)
    assert characteristic(np.array([-1.0, 1.0])).tolist() == [2.0, -2.0]  # the fold's extremes
    # y = 0 is produced by u = 0 and u = +-sqrt(3): three inputs, one demanded output
    assert np.allclose(characteristic(np.array([-np.sqrt(3), 0.0, np.sqrt(3)])), 0.0)
    net = task.network()
    assert (net.n_in, net.n_hidden, net.n_out, net.output) == (1, 5, 1, "linear")


def test_the_network_interpolates_between_branches_so_its_actions_miss(doc):
    extras = doc["extras"]
    assert doc["stop_reason"] == "flops" and doc["network"]["n_hidden"] == 5
    assert len(extras["characteristic"]["u"]) == 201 and len(extras["samples"]["u"]) == 26
    y, u = np.array(extras["interpolation"]["y"]), np.array(extras["interpolation"]["u"])
    assert y[0] == pytest.approx(-8.125) and y[-1] == pytest.approx(8.125)
    # applying the network's action does not give the demanded output: a true inverse would give 0
    error = characteristic(u) - y
    assert extras["control_error_median"] == pytest.approx(np.median(np.abs(error)))
    assert extras["control_error_median"] > 0.2
    assert extras["control_error_rms"] == pytest.approx(np.sqrt(np.mean(error**2)))


def test_report_redraws_figure_4_1(doc, tmp_path):
    written = training_figures([doc], tmp_path)
    (figure,) = [p for p in written if p.name.startswith("fig4.1-")]
    assert figure.name == "fig4.1-direct-inverse-scg-1-5-1_tanh_layered.png"
    assert figure.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_figure_4_1_skips_runs_without_or_with_malformed_extras(doc, tmp_path):
    bad = {**doc, "extras": {**doc["extras"], "samples": {"u": ["x"], "y": [1.0]}}}
    short = {**doc, "extras": {**doc["extras"], "samples": {"u": [1.0, 2.0], "y": [1.0]}}}
    assert direct_inverse_figures([bad, short, {**doc, "extras": {}}], tmp_path) == []
