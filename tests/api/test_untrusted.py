"""Results read as untrusted data: every rejection names the file, NaN and Infinity are refused,
sizes are bounded, digests are checked, `report` skips what is not a result and never writes outside
--out, whatever the names inside a document say."""

from __future__ import annotations

import copy
import json
import math
from pathlib import Path

import pytest

from poleharness.analysis.report import report
from poleharness.analysis.report.tables import NONFINITE_MARK
from poleharness.budget import Budget
from poleharness.engine.run import execute
from poleharness.engine.setup import RunSpec
from poleharness.engine.train import TrainSpec, train
from poleharness.errors import HarnessError
from poleharness.results import read, restore_nonfinite, slug, write_run


@pytest.fixture(scope="module")
def trained(registry):
    return [train(TrainSpec("xor", name, seed=seed, hidden=2, max_flops=5000), registry, ["poleharness", "train"])
            for name in ("scg", "gd") for seed in (0, 1)]


@pytest.fixture(scope="module")
def controlled(registry):
    return [execute(RunSpec("barto", "linear", Budget(3, 100), seed=seed, start="random"), registry,
                    ["poleharness", "run"])
            for seed in (0, 1)]


def _write_all(documents, folder: Path) -> list[Path]:
    folder.mkdir(parents=True, exist_ok=True)
    return [write_run(d, folder)[0] for d in documents]


def _report(results: Path, out: Path) -> list[Path]:
    out.mkdir(exist_ok=True)  # as the CLI's ensure_out_dir does
    return report(results, out)


def _notes():
    seen: list[str] = []
    return seen, seen.append


def test_a_schema_breaking_document_is_named(trained, tmp_path):
    path = _write_all(trained[:1], tmp_path)[0]
    document = json.loads(path.read_text())
    del document["digest"]
    document["iterations"] = -1
    path.write_text(json.dumps(document))
    with pytest.raises(HarnessError, match=f"^{path}: invalid poleharness/train document at iterations"):
        read(path)


def test_report_skips_other_json_and_names_rejected_files(trained, tmp_path, capsys):
    results = tmp_path / "results"
    paths = _write_all(trained, results)
    (results / "package.json").write_text('{"name": "not ours"}')
    (results / "list.json").write_text("[1, 2]")
    (results / "broken.json").write_text("{")
    bad = json.loads(paths[0].read_text())
    bad["iterations"] = -1
    paths[0].write_text(json.dumps(bad))
    written = _report(results, tmp_path / "fig")
    err = capsys.readouterr().err.splitlines()
    assert f"poleharness report: skipped {results / 'package.json'}: not a poleharness result document" in err
    assert f"poleharness report: skipped {results / 'list.json'}: not a poleharness result document" in err
    rejected = f"poleharness report: rejected: cannot read result '{results / 'broken.json'}'"
    assert any(line.startswith(rejected) for line in err)
    assert any(line.startswith(f"poleharness report: rejected: {paths[0]}: invalid") for line in err)
    assert len(err) == 4 and written


def test_report_cli_skips_and_exits_0(cli, trained, tmp_path):
    results = tmp_path / "results"
    _write_all(trained, results)
    (results / "other.json").write_text("{}")
    r = cli("report", str(results), "--out", str(tmp_path / "fig"))
    assert r.code == 0 and r.err.count("\n") == 1 and "other.json: not a poleharness result document" in r.err


def test_report_with_nothing_readable_is_a_clear_error(cli, tmp_path):
    (tmp_path / "r").mkdir()
    (tmp_path / "r" / "a.json").write_text("{}")
    r = cli("report", str(tmp_path / "r"), "--out", str(tmp_path / "fig"))
    assert r.code == 2 and "no training or control results in" in r.err


@pytest.mark.parametrize("literal", ["NaN", "Infinity", "-Infinity", "1e999", "-1e400"])
def test_nan_and_infinity_literals_are_refused(trained, tmp_path, literal):
    path = _write_all(trained[:1], tmp_path)[0]
    text = path.read_text()
    document = json.loads(text)
    old = json.dumps(document["metrics"]["final_error"])
    path.write_text(text.replace(f'"final_error": {old}', f'"final_error": {literal}', 1))
    with pytest.raises(HarnessError, match=f"^cannot read result '{path}': .*(not JSON|overflows)"):
        read(path)


def test_duplicate_keys_are_refused(trained, tmp_path):
    path = _write_all(trained[:1], tmp_path)[0]
    path.write_text(path.read_text().replace('{\n  "schema"', '{\n  "seed": 9,\n  "schema"', 1))
    with pytest.raises(HarnessError, match=f"^cannot read result '{path}': duplicate key 'seed'"):
        read(path)


def test_nonfinite_marks_must_point_at_nulls(trained, tmp_path):
    path = _write_all(trained[:1], tmp_path)[0]
    document = json.loads(path.read_text())
    del document["digest"]
    for marks, message in (({"/metrics/final_error": "nan"}, "is not null"),
                           ({"/metrics/nope": "inf"}, "names no value")):
        path.write_text(json.dumps({**document, "nonfinite": marks}))
        with pytest.raises(HarnessError,
                           match=f"^{path}: invalid poleharness/train document at nonfinite: .*{message}"):
            read(path)


def test_deep_nesting_is_read_or_refused_cleanly(trained, tmp_path):
    path = _write_all(trained[:1], tmp_path)[0]
    document = json.loads(path.read_text())
    del document["digest"]
    text = json.dumps({**document, "extras": {}})
    path.write_text(text.replace('"extras": {}', '"extras": {"a": ' + "[" * 100_000 + "]" * 100_000 + "}"))
    with pytest.raises(HarnessError, match=f"^cannot read result '{path}': nested too deeply"):
        read(path)


def test_restoring_copies_only_what_it_changes(trained, tmp_path):
    path = _write_all([{**trained[0], "weights": [math.nan, 1.0, math.inf]}], tmp_path)[0]
    document = read(path)
    restored = restore_nonfinite(document)
    assert document["weights"] == [None, 1.0, None] and restored["weights"][1:] == [1.0, math.inf]
    assert restored["curve"] is document["curve"]


def test_the_size_limit_is_checked_before_parsing(trained, tmp_path, monkeypatch):
    path = _write_all(trained[:1], tmp_path)[0]
    size = path.stat().st_size
    read(path, max_bytes=size)
    with pytest.raises(HarnessError,
                       match=f"^cannot read result '{path}': larger than the limit of {size - 1:,} bytes"):
        read(path, max_bytes=size - 1)
    monkeypatch.setattr("poleharness.results.MAX_DOCUMENT_BYTES", 1000)  # the default every reader uses
    with pytest.raises(HarnessError, match="larger than the limit of 1,000 bytes"):
        read(path)


def test_a_hand_edited_number_breaks_the_digest(trained, tmp_path):
    path = _write_all(trained[:1], tmp_path)[0]
    text = path.read_text()
    edited = text.replace('"iterations": ', '"iterations": 1', 1)
    assert edited != text
    path.write_text(edited)
    with pytest.raises(HarnessError, match=f"^{path}: digest does not match the contents"):
        read(path)


def test_bench_redoes_an_edited_result_and_one_without_digest(cli, tmp_path):
    suite = tmp_path / "suite.toml"
    suite.write_text('kind = "training"\ntasks = ["xor"]\noptimizers = ["scg"]\nseeds = 3\nmax_flops = 5e3\n'
                     '[[network]]\nlabel = "small"\nhidden = 2\n')
    out = tmp_path / "bench"
    first = cli("bench", str(suite), "--out", str(out), "--jobs", "1", "--json").json()
    assert (first["ran"], first["reused"]) == (3, 0)
    edited, stripped, _kept = sorted((out / "runs").glob("*.json"))
    document = json.loads(edited.read_text())
    document["metrics"]["final_error"] = 0.0
    edited.write_text(json.dumps(document))
    document = json.loads(stripped.read_text())
    del document["digest"]
    stripped.write_text(json.dumps(document))
    again = cli("bench", str(suite), "--out", str(out), "--jobs", "1", "--json").json()
    assert (again["ran"], again["reused"]) == (2, 1)
    read(edited, require_digest=True)


def test_empty_curves_and_nonfinite_values_in_report(trained, controlled, tmp_path):
    documents = copy.deepcopy(trained)
    documents[0]["curve"] = []
    documents[1]["metrics"]["final_error"] = math.nan
    documents[1]["curve"][-1]["training_error"] = math.inf
    documents[2]["metrics"]["final_error"] = math.nan  # gd: both seeds non-finite
    documents[3]["metrics"]["final_error"] = math.inf
    runs = copy.deepcopy(controlled)
    for t in runs[0]["trials"]:
        t["seconds"] = math.inf
    results = tmp_path / "results"
    _write_all(documents + runs, results)
    names = sorted(p.name for p in _report(results, tmp_path / "fig"))
    assert names == ["control-table.md", "durations-barto-linear.png", "error-xor-2-2-1_tanh_layered-5e+03.png",
                     "flops-cpu.png", "gallery.html", "gallery.md", "medians.md", "trace-barto-linear.png"]
    medians = (tmp_path / "fig" / "medians.md").read_text()
    assert "nan" not in medians.lower() and "inf" not in medians.lower()
    gd = next(line for line in medians.splitlines() if "| gd |" in line)
    assert gd.endswith(f"| {NONFINITE_MARK} | {NONFINITE_MARK} |")
    assert "nan" not in (tmp_path / "fig" / "control-table.md").read_text().lower()


def test_names_in_documents_cannot_make_report_write_outside_out(trained, controlled, tmp_path):
    hostile = ["../../escape", "/../x", str(tmp_path / "abs"), "..", ".hidden", "a/../../../b", "CON|<>*"]
    documents = []
    for i, name in enumerate(hostile):
        d = copy.deepcopy(trained[i % len(trained)])
        d["task"]["name"] = name
        documents.append(d)
        r = copy.deepcopy(controlled[i % 2])
        r["plant"]["name"], r["learner"]["name"] = name, hostile[-1 - i]
        documents.append(r)
    results = tmp_path / "deep" / "results"
    out = tmp_path / "deep" / "fig"
    _write_all(documents, results)
    before = {p for p in tmp_path.rglob("*") if not p.is_relative_to(out)}
    written = _report(results, out)
    assert {p for p in tmp_path.rglob("*") if not p.is_relative_to(out)} == before
    assert all(p.parent == out and not p.name.startswith(".") for p in written)
    assert sorted(p.name for p in out.iterdir()) == sorted(p.name for p in written)


@pytest.mark.parametrize("name, expected", [("sin", "sin"), ("10encoder", "10encoder"), ("Sin", "sin-"),
                                            ("../x", "x-"), ("/etc/passwd", "etc-passwd-"), ("..", "")])
def test_slugs(name, expected):
    s = slug(name)
    assert s.startswith(expected) and len(s) <= 60 and not s.startswith(".")
    assert set(s) <= set("abcdefghijklmnopqrstuvwxyz0123456789._-")
    assert (s == name) == (expected == name)
    assert len(slug("x" * 500)) <= 60 and slug("x" * 500) != slug("x" * 501)


def test_report_writes_figures_atomically_and_removes_stale_temp_files(trained, tmp_path, monkeypatch):
    results = tmp_path / "results"
    _write_all(trained, results)
    out = tmp_path / "fig"
    out.mkdir()
    stale = out / ".flops-cpu.png.abc123.tmp"
    stale.write_text("left by a kill")
    mine = out / "keep.tmp"
    mine.write_text("not ours")
    replaced = []
    import os

    real = os.replace

    def spy(src, dst):
        replaced.append((Path(src).parent, Path(dst).name))
        return real(src, dst)

    monkeypatch.setattr("os.replace", spy)
    written = report(results, out)
    assert not stale.exists() and mine.exists()
    assert sorted(name for _parent, name in replaced) == sorted(p.name for p in written)
    assert all(parent == out for parent, _name in replaced)
