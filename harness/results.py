"""Result documents: JSON Schema validation, the writer (non-finite values, digest, atomic JSON
and CSV) and the one reader every consumer uses (results are untrusted data).

Every run writes one JSON document (schema `harness/schemas/run-v2.json` or `train-v2.json`)
and one CSV of its curve; `--runs K` adds a summary document. `docs/results.md` documents every
field of versions 1 and 2. Files appear whole or not at all: each is written to a temporary file
in the same folder, flushed to disk and renamed into place; a run's CSV is written first and its
JSON last, so the JSON marks a complete pair (a CSV without its JSON is treated as absent).

The writer turns every NaN and infinity in a document into null and records it in `nonfinite`
(JSON pointer -> "nan", "inf" or "-inf"), then stores a `digest` of the document. The reader
bounds the file's size, refuses NaN and Infinity literals and integers beyond ±2**63 - 1,
validates against the schema the document's `schema` and `schema_version` name, checks what the
schema cannot say (`poleharness.integrity`: integers as integers, `nonfinite` marks on numbers
only, metrics agreeing with the document's own trials) and the digest; every rejection names the
file, the field and the cause. The writer applies the same checks before it writes.
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
import math
import os
import re
import tempfile
from collections.abc import Iterable, Mapping, Sequence
from functools import cache
from importlib.resources import files
from pathlib import Path
from typing import Any

import jsonschema
import jsonschema_rs

from poleharness.errors import HarnessError, WriteFailed
from poleharness.integrity import MAX_INTEGER, may_be_nonfinite
from poleharness.integrity import check as check_fields

#: (schema, schema_version) -> the schema file shipped in `harness/schemas/`.
SCHEMA_FILES = {
    ("poleharness/run", 1): "run-v1.json",
    ("poleharness/run", 2): "run-v2.json",
    ("poleharness/summary", 1): "summary-v1.json",
    ("poleharness/summary", 2): "summary-v2.json",
    ("poleharness/train", 1): "train-v1.json",
    ("poleharness/train", 2): "train-v2.json",
    ("poleharness/train-summary", 1): "train-summary-v1.json",
    ("poleharness/train-summary", 2): "train-summary-v2.json",
}
#: The version every producer writes; readers accept every version in SCHEMA_FILES.
CURRENT_VERSION = 2
#: Files larger than this are refused before they are parsed (64 MiB; the largest result a
#: thesis suite writes is a few MiB).
MAX_DOCUMENT_BYTES = 64 * 2**20
RUN_CSV_HEADER = ("trial", "steps", "seconds", "flops")
CURVE_CSV_HEADER = ("iteration", "flops", "objective", "training_error")
_NONFINITE = {"nan": math.nan, "inf": math.inf, "-inf": -math.inf}


class NotAResult(HarnessError):
    """The file is JSON but not a poleharness result document (readers of a folder skip it)."""


@cache
def schema(kind: str, version: int = CURRENT_VERSION) -> dict[str, Any]:
    """The JSON Schema of a document kind and version, as shipped in the package."""
    return json.loads(files("poleharness").joinpath("schemas", SCHEMA_FILES[kind, version]).read_text())


@cache
def _validator(kind: str, version: int) -> jsonschema.Draft202012Validator:
    return jsonschema.Draft202012Validator(schema(kind, version))


@cache
def _fast_validator(kind: str, version: int) -> Any:
    """The same schema compiled by jsonschema-rs, which validates a long run many times faster:
    a document it passes is valid; any other is judged (and its error worded) by `jsonschema`."""
    return jsonschema_rs.validator_for(schema(kind, version))


def validate(document: Mapping[str, Any]) -> None:
    """Raise HarnessError unless `document` is valid against the schema its `schema` and
    `schema_version` fields name (NotAResult when it names no poleharness schema)."""
    kind = document.get("schema") if isinstance(document, Mapping) else None
    if not any(kind == k for k, _v in SCHEMA_FILES):
        raise NotAResult(f"not a poleharness result document (schema field: {kind!r})")
    version = document.get("schema_version")
    if isinstance(version, bool) or (kind, version) not in SCHEMA_FILES:
        known = ", ".join(str(v) for k, v in SCHEMA_FILES if k == kind)
        raise HarnessError(f"invalid {kind} document at schema_version: {version!r} is not a version this "
                           f"poleharness reads ({known})")
    if _fast_validator(kind, version).is_valid(document):
        return
    error = jsonschema.exceptions.best_match(_validator(kind, version).iter_errors(document))
    if error is not None:
        where = "/".join(str(p) for p in error.absolute_path) or "(top level)"
        message = error.message if len(error.message) <= 200 else error.message[:200] + "..."
        raise HarnessError(f"invalid {kind} document at {where}: {message}")


def ensure_out_dir(path: Path, option: str = "--out") -> Path:
    """Create `path` if needed and check it can be written, before any work is done: a folder
    the user named (`option`) that cannot be written is their input's error (exit 2)."""
    try:
        path.mkdir(parents=True, exist_ok=True)
        probe = tempfile.NamedTemporaryFile(dir=path, prefix=".probe-", delete=True)
        probe.close()
    except OSError as exc:
        raise HarnessError(f"cannot write to {option} {str(path)!r}: {exc.strerror or exc}") from None
    return path


#: Temporary files of `atomic_write` are `.NAME.XXXXXXXX.tmp` in the target's folder.
TEMP_SUFFIX = ".tmp"


def atomic_write(path: Path, text: str | bytes) -> Path:
    """Write `text` to `path` so that readers see the old file or the new one, never a part; a
    write the machine refuses (a full disk, a file-size limit, a read-only folder) leaves no
    temporary file behind and is `WriteFailed`."""
    try:
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=TEMP_SUFFIX)
    except OSError as exc:
        raise WriteFailed(path, exc) from None
    try:
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes 0600; results are ordinary files
        with os.fdopen(fd, "wb") as handle:
            handle.write(text.encode("utf-8") if isinstance(text, str) else text)
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(tmp, path)
    except OSError as exc:
        Path(tmp).unlink(missing_ok=True)
        raise WriteFailed(path, exc) from None
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def make_dir(path: Path) -> Path:
    """`path` and its parents created if missing; a refusal of the machine is `WriteFailed`."""
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise WriteFailed(path, exc) from None
    return path


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def to_json(document: Mapping[str, Any]) -> str:
    """The JSON text of a document as written (NaN and infinity are not JSON, so they are refused)."""
    return json.dumps(document, indent=2, allow_nan=False) + "\n"


def canonical_json(document: Mapping[str, Any]) -> str:
    """The canonical text a digest hashes: sorted keys, no spaces, no NaN or infinity."""
    return json.dumps(document, sort_keys=True, separators=(",", ":"), allow_nan=False)


def digest(document: Mapping[str, Any]) -> str:
    """"sha256:" + the hex SHA-256 of the canonical JSON of `document` without its `digest`."""
    return _sha256(canonical_json({k: v for k, v in document.items() if k != "digest"}))


def _sha256(canonical: str) -> str:
    return "sha256:" + hashlib.sha256(canonical.encode("utf-8")).hexdigest()


def csv_text(header: Sequence[str], rows: Iterable[Sequence[Any]]) -> str:
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(header)
    writer.writerows(rows)
    return buffer.getvalue()


def _escape(key: str) -> str:
    return key.replace("~", "~0").replace("/", "~1")


def _unescape(token: str) -> str:
    return token.replace("~1", "/").replace("~0", "~")


def pointer_tokens(pointer: str) -> list[str]:
    """The reference tokens of an RFC 6901 JSON pointer ("" is the whole document)."""
    if pointer and not pointer.startswith("/"):
        raise ValueError(f"not a JSON pointer: {pointer!r}")
    return [_unescape(t) for t in pointer.split("/")[1:]]


def _nonfinite_name(value: float) -> str:
    return "nan" if math.isnan(value) else ("inf" if value > 0 else "-inf")


def without_nonfinite(value: Any, pointer: str = "", found: dict[str, str] | None = None) -> tuple[Any, dict[str, str]]:
    """A copy of a JSON-like value with every NaN and infinity replaced by None, and the
    pointers (RFC 6901) where they were, each mapped to "nan", "inf" or "-inf"."""
    found = {} if found is None else found
    if isinstance(value, float) and not math.isfinite(value):
        found[pointer] = _nonfinite_name(value)
        return None, found
    if isinstance(value, Mapping):
        return {k: without_nonfinite(v, f"{pointer}/{_escape(str(k))}", found)[0] for k, v in value.items()}, found
    if isinstance(value, (list, tuple)):
        return [without_nonfinite(v, f"{pointer}/{i}", found)[0] for i, v in enumerate(value)], found
    return value, found


def _resolve(document: Any, pointer: str) -> tuple[Any, str | int]:
    """The container holding the value at `pointer`, and its key or index (KeyError if absent)."""
    tokens = pointer_tokens(pointer)
    if not tokens:
        raise KeyError(pointer)
    node = document
    for token in tokens[:-1]:
        node = node[_index(node, token)]
    return node, _index(node, tokens[-1])


def _index(node: Any, token: str) -> str | int:
    if isinstance(node, list):
        digits = token.isascii() and token.isdigit() and not (token != "0" and token.startswith("0"))
        if not digits or int(token) >= len(node):
            raise KeyError(token)
        return int(token)
    if isinstance(node, dict) and token in node:
        return token
    raise KeyError(token)


def restore_nonfinite(document: Mapping[str, Any]) -> dict[str, Any]:
    """The document with its `nonfinite` values restored as floats, for computing with it
    (`poleharness.analysis.report` shows them as its NONFINITE_MARK). Containers on the way to a restored
    value are copied, the rest is shared with `document`, which is left unchanged."""
    out = dict(document)
    copied = {id(out)}
    for pointer, name in document.get("nonfinite", {}).items():
        node: Any = out
        tokens = pointer_tokens(pointer)
        for token in tokens[:-1]:
            key = _index(node, token)
            if id(node[key]) not in copied:
                node[key] = list(node[key]) if isinstance(node[key], list) else dict(node[key])
                copied.add(id(node[key]))
            node = node[key]
        node[_index(node, tokens[-1])] = _NONFINITE[name]
    return out


def seal(document: Mapping[str, Any]) -> dict[str, Any]:
    """The document as it is written: non-finite values as null and listed in `nonfinite`, its
    `digest` set (run and training documents of version 2 and later), and checked against its
    schema."""
    body = {k: v for k, v in document.items() if k not in ("digest", "nonfinite")}
    canonical: str | None
    try:  # the C encoder finds a NaN or infinity fast; without one, the values are shared, not copied
        canonical, clean, found = canonical_json(body), body, {}
    except (TypeError, ValueError):
        canonical, (clean, found) = None, without_nonfinite(body)
    marks = {**document.get("nonfinite", {}), **found}
    if marks:
        clean["nonfinite"] = dict(sorted(marks.items()))
        canonical = None
    validate(clean)
    _check_marks(clean)
    check_fields(clean, schema(clean["schema"], clean["schema_version"]))
    if "digest" in schema(clean["schema"], clean["schema_version"])["properties"]:
        clean["digest"] = digest(clean) if canonical is None else _sha256(canonical)
    return clean


def as_read(document: Mapping[str, Any]) -> dict[str, Any]:
    """The document as `read` returns it once written (sealed, without its digest): what
    `--json` prints."""
    sealed = seal(document)
    sealed.pop("digest", None)
    return sealed


#: File names made from names: at most this many characters of a slug.
SLUG_MAX = 60


def slug(name: str, keep_case: bool = False) -> str:
    """A file-name-safe form of a name: lowercase [a-z0-9._-] (`keep_case`: A-Z too), no leading
    dot or dash, at most SLUG_MAX characters, plus a short hash of the name unless the slug is
    the name itself (so two names never share a slug). No slug can leave its folder."""
    text = name if keep_case else name.lower()
    safe = re.sub("[^A-Za-z0-9._-]+" if keep_case else "[^a-z0-9._-]+", "-", text).lstrip(".-")[:SLUG_MAX]
    if safe == name:
        return safe
    return shortened(safe, name)


def shortened(safe: str, name: str) -> str:
    """`safe`, a file-name-safe form of `name`, cut to SLUG_MAX characters ending in a short hash
    of `name` (any string, lone surrogates too), so that two names cut alike stay apart."""
    key = hashlib.sha256(name.encode("utf-8", "surrogatepass")).hexdigest()[:8]
    return f"{safe[:SLUG_MAX - 9]}-{key}".lstrip("-")


def run_stem(document: Mapping[str, Any]) -> str:
    """File name stem: what ran on what (plant and learner, or task and optimizer), seed, run id;
    the names as slugs that keep their case (so `gdmomB` stays itself)."""
    what = (document["plant"]["name"], document["learner"]["name"]) if "plant" in document else (
        document["task"]["name"], document["optimizer"]["name"])
    return f"{slug(what[0], True)}-{slug(what[1], True)}-seed{document['seed']}-{document['run_id'][:8]}"


def _curve_csv(document: Mapping[str, Any]) -> str:
    """A run's CSV: per trial, or per iteration for a training run; non-finite values are written
    as the text nan, inf or -inf (Python's float repr, which csv readers and numpy parse)."""
    d = restore_nonfinite(document)
    if "trials" in d:
        rows: Iterable[Sequence[Any]] = ((t["trial"], t["steps"], repr(t["seconds"]), t["flops"]) for t in d["trials"])
        return csv_text(RUN_CSV_HEADER, rows)
    rows = ((c["iteration"], c["flops"], repr(c["objective"]), repr(c["training_error"])) for c in d["curve"])
    return csv_text(CURVE_CSV_HEADER, rows)


def write_run(document: Mapping[str, Any], out: Path) -> tuple[Path, Path]:
    """Seal and write a run's JSON document and its CSV curve into folder `out`: both texts are
    made first, then the CSV is written, then the JSON; a failure leaves neither file new (a CSV
    this call wrote is removed when its JSON cannot be written)."""
    sealed = seal(document)
    stem = run_stem(sealed)
    json_text, csv_body = to_json(sealed), _curve_csv(sealed)
    csv_path = out / f"{stem}.csv"
    existed = csv_path.exists()
    atomic_write(csv_path, csv_body)
    try:
        json_path = atomic_write(out / f"{stem}.json", json_text)
    except WriteFailed:
        if not existed:
            csv_path.unlink(missing_ok=True)
        raise
    return json_path, csv_path


def write_document(document: Mapping[str, Any], path: Path) -> Path:
    """Seal and write any result document to `path`."""
    return atomic_write(path, to_json(seal(document)))


def _refuse_constant(literal: str) -> Any:
    raise ValueError(f"{literal} is not JSON (non-finite numbers are written as null)")


def _finite_float(literal: str) -> float:
    value = float(literal)
    if not math.isfinite(value):
        raise ValueError(f"number {literal[:40]} overflows to infinity")
    return value


def _no_duplicates(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    out = dict(pairs)
    if len(out) != len(pairs):
        seen: set[str] = set()
        duplicate = next(k for k, _v in pairs if k in seen or seen.add(k))
        raise ValueError(f"duplicate key {duplicate!r}")
    return out


class _OutOfRange(ValueError):
    """An integer literal beyond ±MAX_INTEGER (found again by `_locate_huge` to name its field)."""


def _bounded_int(literal: str) -> int:
    if len(literal) > 18 and (len(literal.lstrip("-")) > 19 or abs(int(literal)) > MAX_INTEGER):
        raise _OutOfRange(literal)
    return int(literal)


_HUGE = object()


def _locate_huge(value: Any, pointer: str = "") -> str | None:
    """The JSON pointer of the first `_HUGE` in a parsed value."""
    if value is _HUGE:
        return pointer
    items = value.items() if isinstance(value, dict) else enumerate(value) if isinstance(value, list) else ()
    for key, item in items:
        found = _locate_huge(item, f"{pointer}/{_escape(str(key))}")
        if found is not None:
            return found
    return None


def parse(text: str | bytes) -> Any:
    """Strict JSON: no NaN or Infinity literals, no number that overflows, no integer beyond
    ±MAX_INTEGER (`poleharness.integrity`), no duplicate keys."""
    try:
        return json.loads(text, parse_constant=_refuse_constant, parse_float=_finite_float, parse_int=_bounded_int,
                          object_pairs_hook=_no_duplicates)
    except _OutOfRange as exc:
        literal = str(exc)
        value = json.loads(text, parse_constant=_refuse_constant, parse_float=_finite_float,
                           parse_int=lambda t: _HUGE if t == literal else int(t))
        where = (_locate_huge(value) or "/")[1:]
        shown = literal if len(literal) <= 24 else f"{literal[:20]}... ({len(literal.lstrip('-'))} digits)"
        raise ValueError(f"invalid document at {where}: the integer {shown} is beyond the limit of "
                         f"±{MAX_INTEGER} (2**63 - 1)") from None


def read_bounded(path: Path, limit: int, what: str) -> bytes:
    """At most `limit` bytes of a file read as untrusted input: a regular file (a link is followed
    to one), else refused before it is opened (a FIFO would block, a device never end); a larger
    file refused. Every refusal is one HarnessError naming the `what` and the file."""
    name = str(path)
    if not os.path.isfile(path):
        raise HarnessError(f"cannot read {what} {name!r}: not a regular file")
    try:
        with open(path, "rb") as handle:
            data = handle.read(limit + 1)
    except OSError as exc:
        raise HarnessError(f"cannot read {what} {name!r}: {exc.strerror or exc}") from None
    if len(data) > limit:
        raise HarnessError(f"cannot read {what} {name!r}: larger than the limit of {limit:,} bytes")
    return data


def read(path: Path, *, require_digest: bool = False, max_bytes: int | None = None) -> dict[str, Any]:
    """Load a result document as untrusted data: at most `max_bytes` (MAX_DOCUMENT_BYTES by
    default), strict JSON, valid against its schema, every `nonfinite` pointer a null, and its
    digest matching when it has one (`require_digest`: it must have one). Returns the document
    without its (checked) `digest`; non-finite values stay null (see `restore_nonfinite`). Every
    rejection is a HarnessError (NotAResult for JSON that is not a result document) naming the
    file."""
    name = str(path)
    data = read_bounded(path, MAX_DOCUMENT_BYTES if max_bytes is None else max_bytes, "result")
    try:
        document = parse(data)
        validate(document)
        _check_marks(document)
        check_fields(document, schema(document["schema"], document["schema_version"]))
        stored = document.pop("digest", None)
        matches = stored is None or stored == digest(document)
    except (ValueError, RecursionError) as exc:
        reason = "nested too deeply" if isinstance(exc, RecursionError) else exc
        raise HarnessError(f"cannot read result {name!r}: {reason}") from None
    except HarnessError as exc:
        raise type(exc)(f"{name}: {exc}") from None
    if stored is None and require_digest:
        raise HarnessError(f"{name}: no digest (written by hand or by an old version), not reused")
    if not matches:
        raise HarnessError(f"{name}: digest does not match the contents (edited or corrupted)")
    return document


def _check_marks(document: Mapping[str, Any]) -> None:
    """Each `nonfinite` pointer names a null in a field that may be non-finite (never a count)."""
    root = schema(document["schema"], document["schema_version"])
    for pointer in document.get("nonfinite", {}):
        try:
            container, key = _resolve(document, pointer)
        except (KeyError, TypeError, ValueError):
            raise HarnessError(f"invalid {document['schema']} document at nonfinite: {pointer!r} "
                               "names no value") from None
        if container[key] is not None:
            raise HarnessError(f"invalid {document['schema']} document at nonfinite: the value at {pointer!r} is not "
                               "null")
        if not may_be_nonfinite(root, pointer_tokens(pointer)):
            raise HarnessError(f"invalid {document['schema']} document at nonfinite: {pointer!r} marks a field that "
                               "is never non-finite (an integer or a count)")


def finite_or_none(value: float) -> float | None:
    """JSON has no infinity: an unbounded value is written as null."""
    return None if math.isinf(value) or math.isnan(value) else value

