"""Result documents: JSON Schema validation (on write and on read), atomic JSON and CSV files.

Every run writes one JSON document (schema `harness/schemas/run-v1.json`) and one CSV of its
per-trial curve; `--runs K` adds a summary document. Files appear whole or not at all: each is
written to a temporary file in the same folder, flushed to disk and renamed into place.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
import tempfile
from collections.abc import Iterable, Mapping, Sequence
from functools import cache
from importlib.resources import files
from pathlib import Path
from typing import Any

import jsonschema

from poleharness.errors import HarnessError

SCHEMA_FILES = {
    "poleharness/run": "run-v1.json",
    "poleharness/summary": "summary-v1.json",
    "poleharness/train": "train-v1.json",
    "poleharness/train-summary": "train-summary-v1.json",
}
RUN_CSV_HEADER = ("trial", "steps", "seconds", "flops")
CURVE_CSV_HEADER = ("iteration", "flops", "objective", "training_error")


@cache
def schema(kind: str) -> dict[str, Any]:
    """The JSON Schema of a document kind, as shipped in the package."""
    return json.loads(files("poleharness").joinpath("schemas", SCHEMA_FILES[kind]).read_text())


def validate(document: Mapping[str, Any]) -> None:
    """Raise HarnessError unless `document` is valid against the schema its `schema` field names."""
    kind = document.get("schema") if isinstance(document, Mapping) else None
    if kind not in SCHEMA_FILES:
        raise HarnessError(f"not a poleharness result document (schema field: {kind!r})")
    validator = jsonschema.Draft202012Validator(schema(kind))
    error = jsonschema.exceptions.best_match(validator.iter_errors(document))
    if error is not None:
        where = "/".join(str(p) for p in error.absolute_path) or "(top level)"
        raise HarnessError(f"invalid {kind} document at {where}: {error.message}")


def ensure_out_dir(path: Path) -> Path:
    """Create `path` if needed and check it can be written, before any work is done."""
    try:
        path.mkdir(parents=True, exist_ok=True)
        probe = tempfile.NamedTemporaryFile(dir=path, prefix=".probe-", delete=True)
        probe.close()
    except OSError as exc:
        raise HarnessError(f"cannot write to --out {str(path)!r}: {exc.strerror or exc}") from None
    return path


def atomic_write(path: Path, text: str) -> Path:
    """Write `text` to `path` so that readers see the old file or the new one, never a part."""
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes 0600; results are ordinary files
    try:
        with os.fdopen(fd, "w", encoding="utf-8", newline="") as handle:
            handle.write(text)
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def to_json(document: Mapping[str, Any]) -> str:
    """Canonical JSON text of a document (NaN and infinity are not JSON, so they are refused)."""
    return json.dumps(document, indent=2, allow_nan=False) + "\n"


def csv_text(header: Sequence[str], rows: Iterable[Sequence[Any]]) -> str:
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(header)
    writer.writerows(rows)
    return buffer.getvalue()


def run_stem(document: Mapping[str, Any]) -> str:
    """File name stem: what ran on what (plant and learner, or task and optimizer), seed, run id."""
    what = (document["plant"]["name"], document["learner"]["name"]) if "plant" in document else (
        document["task"]["name"], document["optimizer"]["name"])
    return f"{what[0]}-{what[1]}-seed{document['seed']}-{document['run_id'][:8]}"


def write_run(document: Mapping[str, Any], out: Path) -> tuple[Path, Path]:
    """Validate and write a run's JSON document and its CSV curve (per trial, or per
    iteration for a training run) into folder `out`."""
    validate(document)
    stem = run_stem(document)
    if "trials" in document:
        header: Sequence[str] = RUN_CSV_HEADER
        rows: Iterable[Sequence[Any]] = ((t["trial"], t["steps"], repr(t["seconds"]), t["flops"]) for t in document["trials"])
    else:
        header = CURVE_CSV_HEADER
        rows = ((c["iteration"], c["flops"], repr(c["objective"]), repr(c["training_error"])) for c in document["curve"])
    csv_path = atomic_write(out / f"{stem}.csv", csv_text(header, rows))
    json_path = atomic_write(out / f"{stem}.json", to_json(document))
    return json_path, csv_path


def write_document(document: Mapping[str, Any], path: Path) -> Path:
    """Validate and write any result document to `path`."""
    validate(document)
    return atomic_write(path, to_json(document))


def read(path: Path) -> dict[str, Any]:
    """Load and validate a result document."""
    try:
        document = json.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise HarnessError(f"cannot read result {str(path)!r}: {exc}") from None
    validate(document)
    return document


def finite_or_none(value: float) -> float | None:
    """JSON has no infinity: an unbounded value is written as null."""
    return None if math.isinf(value) or math.isnan(value) else value
