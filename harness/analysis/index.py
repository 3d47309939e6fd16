"""An embedded index of a folder's result documents (stdlib sqlite3), so that `compare` and
`leaderboard` query 100,000 runs in seconds.

The JSON files stay the only source of truth: the index is a cache of what reading them gave,
one row per file keyed by its path below the folder and checked against the file's size,
modification time and inode at every query, so a file added, rewritten (bench writes by rename)
or removed is read again or dropped — incrementally, the unchanged files untouched. A row holds
the file's outcome (a run document, another kind of document, or the rejection message) and, for
a run, its *record*: the document without what no query needs (per-trial rows, weights, extras,
the command and plugin lists) and with its training curve reduced to `CURVE_GRID` (the best
error reached by each fraction of the flop budget), non-finite values kept.

Where it lives: the user cache folder (`poleharness.cache`), one file per results folder named
after a hash of the folder's absolute path, never inside the folder it indexes — a folder from
elsewhere is untrusted, and an index shipped in it could vouch for files it never checked. An
index written by another version of the harness (or of this format) is rebuilt.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import sqlite3
from collections.abc import Callable, Iterator
from contextlib import closing
from pathlib import Path
from typing import Any

import numpy as np

import poleharness
from poleharness.cache import user_cache_dir
from poleharness.errors import HarnessError
from poleharness.results import NotAResult, read, restore_nonfinite

#: Bump when what a row holds changes: every index of another format is rebuilt.
INDEX_FORMAT = 3
#: Fractions of a training run's flop budget at which its record keeps the best training error
#: reached so far (log-spaced, 1e-3 to 1): what the leaderboard's flop profiles need of a curve.
CURVE_GRID = tuple(float(f) for f in np.logspace(-3, 0, 25))
#: Top-level fields of a run document a record leaves out.
DROPPED = ("trials", "curve", "weights", "extras", "command", "plugins", "numerics", "evaluations", "digest")
#: The fields of a record that vary from run to run; the rest — plant, learner, start, budget or
#: task, network, optimizer, budget, provenance, versions — is the run's *setting*, stored once in
#: the settings table however many runs share it.
PER_RUN = ("seed", "run_id", "started_at", "stop_reason", "metrics", "curve_grid", "error", "nonfinite", "iterations")
#: How a row says what its file was: a run document, a result document of another kind (a
#: summary), JSON that is no result document, or a file that was refused.
RUN, DERIVED, OTHER, REJECTED = "run", "derived", "other", "rejected"
RUN_SCHEMAS = ("poleharness/run", "poleharness/train")


def default_path(folder: Path) -> Path:
    """The index file of `folder` in the user cache folder."""
    key = hashlib.sha256(str(folder.resolve()).encode()).hexdigest()[:20]
    return user_cache_dir(os.environ) / "index" / f"{key}.sqlite"


def curve_grid(document: dict[str, Any]) -> list[float] | None:
    """The best training error reached by each `CURVE_GRID` fraction of the flop budget (inf
    before the first point), or None for a document without a curve."""
    curve = document.get("curve")
    if not curve:
        return None
    flops = np.array([c["flops"] for c in curve], dtype=float)
    error = np.array([c["training_error"] for c in curve], dtype=float)
    error[~np.isfinite(error)] = math.inf
    best = np.minimum.accumulate(error)
    idx = np.searchsorted(flops, np.array(CURVE_GRID) * float(document["budget"]["max_flops"]), side="right") - 1
    return [float(best[i]) if i >= 0 else math.inf for i in idx]


def record(document: dict[str, Any]) -> dict[str, Any]:
    """The part of a run document (non-finite values restored) that queries use."""
    kept = {k: v for k, v in document.items() if k not in DROPPED}
    if document["schema"] == "poleharness/train":
        kept["curve_grid"] = curve_grid(document)
    return kept


def _outcome_key(document: dict[str, Any]) -> str:
    """A hash of the document apart from when, where and how fast it ran: two files of one run
    with different keys disagree on its outcome."""
    circumstances = ("started_at", "command", "poleharness_version", "plugins", "provenance", "numerics",
                     "resume_key", "digest")
    kept = {k: v for k, v in document.items() if k not in circumstances}
    kept["metrics"] = {k: v for k, v in kept.get("metrics", {}).items() if k not in ("wall_s", "cpu_s")}
    kept["trials"] = [{k: v for k, v in t.items() if k != "seconds"} for t in kept.get("trials", [])]
    text = json.dumps(kept, sort_keys=True, separators=(",", ":"), allow_nan=True)
    return hashlib.sha256(text.encode()).hexdigest()[:32]


def _files(folder: Path) -> Iterator[tuple[str, os.stat_result]]:
    """(path relative to `folder`, stat) of every regular ``*.json`` file below it; symbolic links
    are not followed (a result set is read as plain files only)."""
    stack = [folder]
    prefix = len(os.path.join(str(folder), ""))
    while stack:
        here = stack.pop()
        try:
            entries = list(os.scandir(here))
        except OSError:
            continue
        for entry in entries:
            if entry.is_dir(follow_symlinks=False):
                stack.append(Path(entry.path))
            elif entry.name.endswith(".json") and entry.is_file(follow_symlinks=False):
                yield entry.path[prefix:], entry.stat(follow_symlinks=False)


class Index:
    """The index of one results folder (see the module docstring)."""

    def __init__(self, folder: Path, path: Path | None = None) -> None:
        if not folder.is_dir():
            raise HarnessError(f"no such results folder: {folder}")
        self.folder = folder
        self.path = default_path(folder) if path is None else path
        try:
            if path is None and not self.path.exists():
                prune(self.path.parent)
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self.db = sqlite3.connect(self.path, timeout=60)
            self._prepare()
        except (OSError, sqlite3.Error) as exc:
            raise HarnessError(f"cannot open the results index {self.path}: {exc}") from None

    def _prepare(self) -> None:
        db = self.db
        db.execute("CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT)")
        stamp = {"format": str(INDEX_FORMAT), "poleharness": poleharness.__version__,
                 "folder": str(self.folder.resolve())}
        stored = dict(db.execute("SELECT key, value FROM meta").fetchall())
        if stored != stamp:
            db.execute("DROP TABLE IF EXISTS files")
            db.execute("DELETE FROM meta")
            db.executemany("INSERT INTO meta VALUES (?, ?)", sorted(stamp.items()))
        if stored != stamp:
            db.execute("DROP TABLE IF EXISTS settings")
        db.execute("CREATE TABLE IF NOT EXISTS files (path TEXT PRIMARY KEY, size INTEGER, mtime_ns INTEGER, "
                   "inode INTEGER, status TEXT, message TEXT, run_id TEXT, outcome TEXT, setting INTEGER, run TEXT)")
        db.execute("CREATE TABLE IF NOT EXISTS settings (id INTEGER PRIMARY KEY, text TEXT UNIQUE)")
        db.commit()

    def close(self) -> None:
        self.db.close()

    def __enter__(self) -> Index:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def update(self, read_run: Callable[[str, dict[str, Any]], None] | None = None) -> dict[str, int]:
        """Bring the index up to date with the folder: read new and changed files, drop removed
        ones. `read_run(path, document)` receives each run document read on the way (non-finite
        values restored), so a caller that needs whole documents (`report`) reads none twice.
        Returns the counts of files read, dropped and kept."""
        known = {path: (size, mtime, inode) for path, size, mtime, inode in
                 self.db.execute("SELECT path, size, mtime_ns, inode FROM files")}
        present, stale = set(), []
        for path, stat in _files(self.folder):
            present.add(path)
            if known.get(path) != (stat.st_size, stat.st_mtime_ns, stat.st_ino):
                stale.append((path, stat))
        gone = [p for p in known if p not in present]
        with self.db:
            self.db.executemany("DELETE FROM files WHERE path = ?", [(p,) for p in gone])
            for path, stat in stale:
                status, message, run_id, outcome, setting, run = self._row(path, read_run)
                setting_id = None
                if setting is not None:
                    self.db.execute("INSERT OR IGNORE INTO settings (text) VALUES (?)", (setting,))
                    setting_id = self.db.execute("SELECT id FROM settings WHERE text = ?", (setting,)).fetchone()[0]
                self.db.execute("INSERT OR REPLACE INTO files VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
                                (path, stat.st_size, stat.st_mtime_ns, stat.st_ino, status, message, run_id, outcome,
                                 setting_id, run))
        return {"read": len(stale), "dropped": len(gone), "kept": len(present) - len(stale)}

    def _row(self, path: str, read_run: Callable[[str, dict[str, Any]], None] | None = None,
             ) -> tuple[str, str | None, str | None, str | None, str | None, str | None]:
        """(status, message, run id, outcome key, setting JSON, per-run JSON) of one file."""
        try:
            document = read(self.folder / path)
        except NotAResult:
            return OTHER, None, None, None, None, None
        except HarnessError as exc:
            return REJECTED, str(exc), None, None, None, None
        if document["schema"] not in RUN_SCHEMAS:
            return DERIVED, None, None, None, None, None
        document = restore_nonfinite(document)
        if read_run is not None:
            read_run(path, document)
        kept = record(document)
        setting = {k: v for k, v in kept.items() if k not in PER_RUN}
        run = {k: v for k, v in kept.items() if k in PER_RUN}
        return (RUN, None, document["run_id"], _outcome_key(document), _dumps(setting, sort_keys=True), _dumps(run))

    def rejected(self) -> list[tuple[str, str]]:
        """(path below the folder, message) of every file that was refused."""
        return self.db.execute("SELECT path, message FROM files WHERE status = ? ORDER BY path", (REJECTED,)).fetchall()

    def others(self) -> list[str]:
        """The paths below the folder of JSON files that are no result documents."""
        return [p for (p,) in self.db.execute("SELECT path FROM files WHERE status = ? ORDER BY path", (OTHER,))]

    def runs(self) -> Iterator[tuple[str, str, str, dict[str, Any]]]:
        """(path below the folder, run id, outcome key, record) of every run document, by path.

        A record is its setting (one dict shared by every run of that setting: do not modify it)
        merged with its per-run fields; ``record["_setting"]`` is the setting's JSON text, a key a
        consumer may memoise work on the setting with."""
        settings: dict[int, tuple[str, dict[str, Any]]] = {}
        query = "SELECT path, run_id, outcome, setting, run FROM files WHERE status = ? ORDER BY path"
        for path, run_id, outcome, setting_id, text in self.db.execute(query, (RUN,)).fetchall():
            if setting_id not in settings:
                setting = self.db.execute("SELECT text FROM settings WHERE id = ?", (setting_id,)).fetchone()[0]
                settings[setting_id] = (setting, json.loads(setting))
            setting, values = settings[setting_id]
            yield path, run_id, outcome, {**values, **json.loads(text), "_setting": setting}


def _dumps(value: Any, sort_keys: bool = False) -> str:
    return json.dumps(value, separators=(",", ":"), allow_nan=True, sort_keys=sort_keys)


def prune(directory: Path) -> list[Path]:
    """Remove the index files in `directory` whose results folder no longer exists (test runs and
    temporary outputs would otherwise leave one behind each); returns those removed."""
    removed = []
    for path in sorted(directory.glob("*.sqlite")) if directory.is_dir() else []:
        try:
            with closing(sqlite3.connect(path, timeout=1)) as db:
                row = db.execute("SELECT value FROM meta WHERE key = 'folder'").fetchone()
        except sqlite3.Error:
            row = None
        if row is None or not Path(row[0]).is_dir():
            path.unlink(missing_ok=True)
            removed.append(path)
    return removed


def open_index(folder: Path, path: Path | None = None) -> Index:
    """`Index(folder, path)`, updated."""
    index = Index(folder, path)
    try:
        index.update()
    except BaseException:
        index.close()
        raise
    return index

