"""A bench's summaries, written and read back: per suite in `OUT/summaries/` (`<suite>.csv` for
training, `<suite>.control.csv` for control, `<suite>.failures.csv`), and their union over every
suite benched into `OUT` (`summary.csv`, `control-summary.csv`, `failures.csv`). A training row has
the suite, task, network variant, optimizer label, seed and the metrics; a control row the suite,
plant, learner label, seed and the metrics; a failure row the job and its error. `read_summary`
reads any of them, or a shipped copy, as untrusted input (bounded, and validated as its kind).
"""

from __future__ import annotations

import csv
import io
import re
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from poleharness.bench.claims import locked
from poleharness.bench.plan import Failure, Planned
from poleharness.engine.train import TrainSpec
from poleharness.errors import HarnessError
from poleharness.integrity import SUCCESS_ENDS
from poleharness.results import atomic_write, csv_text, make_dir, read_bounded

CONTROL_HEADER = ("suite", "plant", "learner", "learner_name", "seed", "trials", "trials_to_success",
                  "best_duration_s", "total_steps", "flops", "wall_s", "stop_reason", "run_id", "file", "successes")
#: The control header before `successes` (a run's successful trials, for runs that go on after one,
#: figure 6.4) joined it: such a suite's rows are combined with that cell empty.
_CONTROL_HEADER_1 = CONTROL_HEADER[:-1]


SUMMARY_HEADER = ("suite", "task", "variant", "optimizer", "optimizer_name", "seed", "final_error", "objective",
                  "flops", "max_flops", "iterations", "f", "grad", "f_and_grad", "hvp", "wall_s", "cpu_s",
                  "stop_reason", "run_id", "file")


FAILURE_HEADER = ("suite", "variant", "subject", "label", "name", "seed", "error", "message", "provider", "run_id",
                  "record")


def _slug(suite: str) -> str:
    """A suite's summary file name: its name with anything but letters, digits, - and _ replaced."""
    return re.sub(r"[^A-Za-z0-9_-]+", "-", suite).strip("-") or "suite"


def summary_record(document: Mapping[str, Any]) -> dict[str, Any]:
    """What a summary row needs of a run's document (its metrics, budget, stop reason and counts,
    not its trials), kept in place of the document until the summaries are written: a bench of
    tens of thousands of runs holds these, not every run's trials."""
    record = {k: document[k] for k in ("metrics", "budget", "stop_reason", "iterations", "evaluations")
              if k in document}
    if "trials" in document:
        record["successes"] = sum(t["ended"] in SUCCESS_ENDS for t in document["trials"])
    return record


def _row(out: Path, p: Planned, d: dict[str, Any]) -> tuple[Any, ...]:
    m, spec, job = d["metrics"], p.job.spec, p.job
    file = str(p.path.relative_to(out))
    if isinstance(spec, TrainSpec):
        e = d["evaluations"]
        return (job.suite, spec.task, job.variant, job.entry_label, spec.optimizer, spec.seed,
                repr(m["final_error"]), repr(m["objective"]), m["flops"], d["budget"]["max_flops"], d["iterations"],
                e["f"], e["grad"], e["f_and_grad"], e["hvp"], f"{m['wall_s']:.6f}", f"{m['cpu_s']:.6f}",
                d["stop_reason"], p.run_id, file)
    return (job.suite, spec.plant, job.entry_label, spec.learner, spec.seed, m["trials"],
            "" if m["trials_to_success"] is None else m["trials_to_success"], repr(m["best_duration_s"]),
            m["total_steps"], m["flops"], f"{m['wall_s']:.6f}", d["stop_reason"], p.run_id, file,
            d["successes"])


def _failure_row(out: Path, f: Failure) -> tuple[Any, ...]:
    p, e = f.planned, f.error
    name = p.job.spec.optimizer if isinstance(p.job.spec, TrainSpec) else p.job.spec.learner
    provider = " ".join(str(e[k]) for k in ("entry", "distribution", "version") if e.get(k))
    message = (str(e.get("message", "")).strip().splitlines() or [""])[0]
    return (p.job.suite, p.job.variant, p.subject, p.job.entry_label, name, p.job.spec.seed, e.get("type", "error"),
            message, provider, p.run_id, str(p.failure_path.relative_to(out)))


COMBINED = (("summary.csv", SUMMARY_HEADER), ("control-summary.csv", CONTROL_HEADER), ("failures.csv", FAILURE_HEADER))


def write_summaries(out: Path, planned: list[Planned], results: dict[str, dict[str, Any]],
                    failures: dict[str, Failure]) -> list[Path]:
    """Each suite's summaries in `out/summaries/` (replacing that suite's earlier ones; `results`
    holds each run's `summary_record`), then the combined summary.csv, control-summary.csv and
    failures.csv over every suite there; returns
    the combined files written (failures.csv is removed when no suite has a failure)."""
    folder = out / "summaries"
    suites: dict[str, dict[str, tuple[tuple[str, ...], list]]] = {}
    for p in planned:
        files = suites.setdefault(_slug(p.job.suite), {})
        if p.run_id in failures:
            name, header, row = ".failures.csv", FAILURE_HEADER, _failure_row(out, failures[p.run_id])
        elif p.run_id in results:
            training = isinstance(p.job.spec, TrainSpec)
            name, header = (".csv", SUMMARY_HEADER) if training else (".control.csv", CONTROL_HEADER)
            row = _row(out, p, results[p.run_id])
        else:
            continue
        files.setdefault(name, (header, []))[1].append(row)
    with locked(out):  # so that a concurrent bench's combined files include these suites
        make_dir(folder)
        for slug, files in suites.items():
            for name in (".csv", ".control.csv", ".failures.csv"):
                if name in files:
                    atomic_write(folder / f"{slug}{name}", csv_text(*files[name]))
                else:
                    (folder / f"{slug}{name}").unlink(missing_ok=True)
        combined: dict[tuple[str, ...], list[list[str]]] = {header: [] for _, header in COMBINED}
        for path in sorted(folder.glob("*.csv")):
            with path.open(newline="", encoding="utf-8") as handle:
                reader = csv.reader(handle)
                header = tuple(next(reader, ()))
                if header == _CONTROL_HEADER_1:
                    combined[CONTROL_HEADER].extend(row + [""] for row in reader)
                elif header in combined:
                    combined[header].extend(reader)
        written = []
        for name, header in COMBINED:
            if combined[header]:
                written.append(atomic_write(out / name, csv_text(header, combined[header])))
            elif header is FAILURE_HEADER:
                (out / name).unlink(missing_ok=True)
    return written


#: The largest summary CSV read (the shipped ones are under 1 MB; a bench of 100,000 runs is ~20 MB).
MAX_SUMMARY_BYTES = 64 * 2**20


def summary_text(path: Path) -> str:
    """A summary CSV's text, read as untrusted input (`poleharness.results.read_bounded`: a regular
    file of at most MAX_SUMMARY_BYTES) and decoded as UTF-8. A symbolic link is followed to a
    regular file, as for result documents (a results folder may link a shipped summary): what is
    checked is what it points to, so a link to a device, a FIFO or an over-large file is refused."""
    data = read_bounded(path, MAX_SUMMARY_BYTES, "summary")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise HarnessError(f"cannot read summary {str(path)!r}: {exc}") from None


#: The largest count a summary cell may hold (a seed, trials, steps, flops: what a run document allows).
MAX_COUNT = 2**63 - 1


def _count(cell: str) -> None:
    if not (cell.isascii() and cell.isdigit() and len(cell) <= 19 and int(cell) <= MAX_COUNT):
        raise ValueError("is not a count (a whole number from 0 to 2**63 - 1)")


def _optional_count(cell: str) -> None:
    if cell:
        _count(cell)


def _number(cell: str) -> None:
    try:
        float(cell)
    except ValueError:
        raise ValueError("is not a number") from None


def _number_or_empty(cell: str) -> None:
    if cell:
        _number(cell)


def _present(cell: str) -> None:
    if not cell:
        raise ValueError("is empty")


#: The columns each kind of summary's readers use, and the check of each cell: a control
#: summary's (CONTROL_HEADER) and a training summary's (SUMMARY_HEADER).
COLUMNS = {
    "control": {"learner": _present, "seed": _count, "trials": _count,
                "trials_to_success": _optional_count, "best_duration_s": _number, "total_steps": _count,
                "flops": _count, "wall_s": _number_or_empty},
    "training": {"suite": _present, "task": _present, "variant": _present, "optimizer": _present, "seed": _count,
                 "final_error": _number_or_empty, "flops": _count, "max_flops": _number, "run_id": _present},
}


def read_summary(path: Path, text: str | None = None, kind: str | None = None) -> list[dict[str, str]]:
    """The rows of a summary CSV (bench's summary.csv or control-summary.csv, or a shipped copy);
    `text`, when given, is its `summary_text`, already read. With `kind` ("control" or
    "training") it is validated as that kind's readers use it (`COLUMNS`): every column present,
    every row as long as the header, every cell of those columns what it must be; a summary that
    is not is one HarnessError naming the file, the line, the column and the cause."""
    text = summary_text(path) if text is None else text
    name = str(path)
    try:
        reader = csv.DictReader(io.StringIO(text, newline=""))
        rows = list(reader)
    except csv.Error as exc:
        raise HarnessError(f"cannot read summary {name!r}: {exc}") from None
    if kind is None:
        return rows
    checks = COLUMNS[kind]
    header = reader.fieldnames or []
    missing = [column for column in checks if column not in header]
    if missing:
        raise HarnessError(f"cannot read summary {name!r}: no column {missing[0]!r} (a {kind} summary has "
                           f"{', '.join(checks)})")
    for number, row in enumerate(rows, 2):
        if None in row or None in row.values():  # csv.DictReader's marks of a long and a short row
            raise HarnessError(f"cannot read summary {name!r}: row {number} has {'more' if None in row else 'fewer'} "
                               f"cells than its header")
        for column, check in checks.items():
            try:
                check(row[column])
            except ValueError as exc:
                raise HarnessError(f"cannot read summary {name!r}: row {number}, column {column!r}: "
                                   f"{row[column][:40]!r} {exc}") from None
    return rows
