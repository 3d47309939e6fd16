"""Where each default comes from: every parameter of every built-in entry names its source (thesis,
authors, tuned or harness, with the reference), `show` prints it, a malformed source is refused, and
a third-party parameter without one is noted."""

from __future__ import annotations

import pytest

from poleharness.params import SOURCES, UNSPECIFIED, Param, source_problem
from poleharness.registry.manager import Registry

from helpers.plugin_factory import install_fake_plugin
from helpers.registries import builtin_parameters, source_kind


def test_every_builtin_parameter_has_a_well_formed_source():
    params = dict(builtin_parameters())
    assert len(params) > 100  # every learner, optimizer, plant and task is covered
    unsourced = [where for where, p in params.items() if p.source == UNSPECIFIED]
    assert unsourced == []
    assert {where: source_problem(p.source) for where, p in params.items() if source_problem(p.source)} == {}
    assert {source_kind(p) for p in params.values()} == set(SOURCES)


def test_builtin_plugins_are_not_noted_for_missing_sources():
    registry = Registry.load(strict=True)
    notes = [r.message for r in registry.reports if r.status == "note" and r.plugin.distribution == "poleharness"]
    assert not [n for n in notes if "source" in n]


@pytest.mark.parametrize("source, problem", [
    ("thesis table 2.1", "is not 'KIND: reference' with KIND one of thesis, authors, tuned, harness"),
    ("paper: Barto et al. 1983", "is not 'KIND: reference' with KIND one of thesis, authors, tuned, harness"),
    ("harness: ", "is not 'KIND: reference'"),
    ("", "is not 'KIND: reference'"),
    ("thesis: somewhere in chapter 2", "names no equation, table, section, figure or appendix of the thesis"),
    ("tuned: by hand", "does not name the seeds it was tuned on"),
])
def test_a_malformed_source_is_refused_when_the_param_is_made(source, problem):
    with pytest.raises(ValueError, match=f"^parameter 'x': source {source!r} " + problem.replace("(", r"\(")):
        Param("x", 1.0, "a value", source=source)


@pytest.mark.parametrize("source", ["thesis: table 2.1", "thesis: eqs B.23-B.24", "authors: Fahlman 1988",
                                    "tuned: seeds 10000-10019 by tasks/tuning/x.toml", "harness: a safeguard"])
def test_well_formed_sources(source):
    assert source_problem(source) is None and Param("x", 1.0, "a value", source=source).source == source
    assert Param("x", 1.0, "a value").source == UNSPECIFIED


def test_show_json_gives_each_parameter_its_source(cli):
    info = cli("show", "learner", "ase-ace", "--json").json()
    sources = {p["name"]: p["source"] for p in info["parameters"]}
    assert sources["alpha"] == "thesis: table 2.1"
    assert sources["reset_ace_traces"].startswith("authors: Barto et al.'s published code")
    assert cli("show", "optimizer", "qp", "--json").json()["parameters"][0]["source"] == "thesis: section 3.8.3"
    assert {p["name"]: p["source"] for p in cli("show", "plant", "barto", "--json").json()["parameters"]}["m"] \
        .startswith("authors: Barto et al. 1983")


def test_show_table_has_a_source_column(cli, monkeypatch):
    monkeypatch.setenv("COLUMNS", "400")
    out = cli("show", "learner", "predictor").out
    header = next(line for line in out.splitlines() if "parameter" in line and "default" in line)
    assert [c.strip() for c in header.strip("┃ ").split("┃")][:3] == ["parameter", "default", "source"]
    gamma = next(line for line in out.splitlines() if line.startswith("│ gamma "))
    assert "thesis: eq 6.5" in gamma


def test_the_tuned_defaults_say_on_which_seeds_and_by_which_sweep(cli):
    predictor = {p["name"]: p for p in cli("show", "learner", "predictor", "--json").json()["parameters"]}
    decay = predictor["weight_decay"]
    assert decay["default"] == 0.1
    assert decay["source"].startswith("tuned: ")
    assert "seeds 10000-10009" in decay["source"] and "tasks/tuning/predictor-weight-decay.toml" in decay["source"]
    assert "disjoint from every reported seed" in decay["source"]
    eb = {p["name"]: p for p in cli("show", "learner", "predictor-eb", "--json").json()["parameters"]}
    assert eb["alpha_eb"]["default"] == 0.03 and eb["alpha_eb"]["source"].startswith("tuned: ")
    assert "seeds 10000-10009" in eb["alpha_eb"]["source"]
    assert "tasks/tuning/predictor-eb-alpha.toml" in eb["alpha_eb"]["source"]
    assert "disjoint from every reported seed" in eb["alpha_eb"]["source"]
    assert eb["weight_decay"]["source"] == decay["source"] and eb["weight_decay"]["default"] == 0.1
    tuned = sorted(where for where, p in builtin_parameters() if source_kind(p) == "tuned")
    assert tuned == ["learners predictor weight_decay", "learners predictor-eb alpha_eb",
                     "learners predictor-eb weight_decay"]


UNSOURCED = """
from poleharness import hookimpl
from poleharness.params import Param
from poleharness.plugins.plants.barto import Barto

class Odd(Barto):
    name = "odd"
    description = "Barto with a parameter of unknown origin"
    parameters = Barto.parameters + (Param("k", 1.0, "a constant"), Param("j", 2.0, "another"))

@hookimpl
def register_plants(register):
    register(Odd)
"""


@pytest.fixture
def site(tmp_path, monkeypatch):
    """A folder on sys.path where fake distributions are 'installed'."""
    monkeypatch.syspath_prepend(str(tmp_path))
    return tmp_path


def test_a_third_party_parameter_without_a_source_is_legal_and_noted(site, cli):
    install_fake_plugin(site, "odd-dist", "0.3", {"odd": "odd_unsourced"}, {"odd_unsourced": UNSOURCED})
    warnings: list[str] = []
    registry = Registry.load(strict=True, warn=warnings.append)
    assert warnings == [] and "odd" in registry.names("plants")
    row = next(r for r in cli("plugins", "--json").json() if r["name"] == "odd")
    assert row["notes"] == [{"kind": "plants", "name": "odd", "note": (
        "gives no source for the default of 'k', 'j' (Param's source: thesis, authors, tuned or harness)")}]
    shown = {p["name"]: p["source"] for p in cli("show", "plant", "odd", "--json").json()["parameters"]}
    assert shown["k"] == "unspecified" and shown["g"] == "thesis: table B.3"
