"""Result documents: schema validity on write and read, atomic writes."""

from __future__ import annotations

import copy
import json

import pytest

from poleharness.budget import Budget
from poleharness.errors import HarnessError
from poleharness.results import atomic_write, read, schema, validate, write_run
from poleharness.run import RunSpec, execute


@pytest.fixture(scope="module")
def document(registry):
    return execute(RunSpec("barto", "linear", Budget(3, 200), seed=1, start="random", learner_params={"k_theta": "30"}),
                   registry, ["poleharness", "run"])


def test_document_is_valid_and_round_trips(document, tmp_path):
    validate(document)
    json_path, csv_path = write_run(document, tmp_path)
    assert read(json_path) == document
    lines = csv_path.read_text().splitlines()
    assert lines[0] == "trial,steps,seconds,flops" and len(lines) == 1 + len(document["trials"])
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([json_path.name, csv_path.name])


@pytest.mark.parametrize(
    "mutate, where",
    [
        (lambda d: d.pop("seed"), "(top level)"),
        (lambda d: d["metrics"].update(flops=-1), "metrics/flops"),
        (lambda d: d["trials"][0].update(ended="exploded"), "trials/0/ended"),
        (lambda d: d.update(schema_version=2), "schema_version"),
        (lambda d: d.update(extra=1), "(top level)"),
    ],
)
def test_invalid_documents_are_refused_on_write_and_on_read(document, tmp_path, mutate, where):
    bad = copy.deepcopy(document)
    mutate(bad)
    with pytest.raises(HarnessError, match=f"invalid poleharness/run document at {where.replace('(', '[(]').replace(')', '[)]')}"):
        write_run(bad, tmp_path)
    assert not list(tmp_path.iterdir())
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(bad))
    with pytest.raises(HarnessError, match="invalid poleharness/run document"):
        read(path)


def test_reading_garbage_is_a_clear_error(tmp_path):
    path = tmp_path / "x.json"
    path.write_text("{not json")
    with pytest.raises(HarnessError, match="cannot read result"):
        read(path)
    path.write_text("{}")
    with pytest.raises(HarnessError, match="not a poleharness result document"):
        read(path)


def test_atomic_write_replaces_whole_and_cleans_up_on_failure(tmp_path, monkeypatch):
    path = tmp_path / "f.txt"
    atomic_write(path, "old")

    def boom(*_a, **_k):
        raise OSError("disk full")

    monkeypatch.setattr("os.replace", boom)
    with pytest.raises(OSError):
        atomic_write(path, "new")
    assert path.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["f.txt"]


def test_schemas_are_shipped_in_the_package():
    assert schema("poleharness/run")["$id"] == "poleharness/run/1"
    assert schema("poleharness/summary")["$id"] == "poleharness/summary/1"


def test_written_files_get_ordinary_permissions(tmp_path):
    import os
    import stat

    path = atomic_write(tmp_path / "g.txt", "x")
    mask = os.umask(0)
    os.umask(mask)
    assert stat.S_IMODE(path.stat().st_mode) == 0o666 & ~mask
