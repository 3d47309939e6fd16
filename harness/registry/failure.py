"""A plugin's exception, contained: who raised what, as a result document's `error` object.

Control runs (`poleharness.engine.run`) and training runs (`poleharness.engine.train`) both turn an exception
from a plugin's code into a `PluginFailure` of the kind of entry that raised it, attribute it to
the entry's plugin through the registry, record it in the document (stop_reason "error") and
describe it in one line; the CLI exits 1. A `HarnessError` stays the user's error (exit 2).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import TYPE_CHECKING, Any, TypeVar

import poleharness
from poleharness.errors import HarnessError

if TYPE_CHECKING:
    from poleharness.registry.manager import Registry

#: The longest exception message an error record keeps, and a one-line description shows.
MAX_MESSAGE = 2000
MAX_LINE = 200
T = TypeVar("T")


class PluginFailure(Exception):
    """An exception raised by a plugin's code, attributed by where it was raised: `kind` is the
    entry's kind in the singular ("plant", "learner", "optimizer", "task", "decoder"; "harness"
    for the harness's own loop). `error` is the original exception (its traceback intact);
    `steps` the steps of a failing trial completed before it; `record` the document's `error`
    object once `attribute` has named the entry."""

    def __init__(self, kind: str, error: BaseException) -> None:
        super().__init__(f"{kind}: {type(error).__name__}: {error}")
        self.kind = kind
        self.error = error
        self.steps = 0
        self.record: dict[str, str] = {}

    def attribute(self, registry: Registry, name: str) -> PluginFailure:
        """Fill `record` for entry `name` of this failure's kind (the harness for "harness")."""
        if self.kind == "harness":
            name, plugin, dist, version = "trial-loop", "poleharness", "poleharness", poleharness.__version__
        else:
            info = registry.entry(f"{self.kind}s", name).plugin
            plugin, dist, version = info.name, info.distribution, info.version
        self.record = {
            "kind": self.kind, "entry": name, "plugin": plugin, "distribution": dist, "version": version,
            "type": type(self.error).__name__, "message": str(self.error)[:MAX_MESSAGE],
        }
        return self

    def __str__(self) -> str:
        return describe(self.record) if self.record else super().__str__()


def contained(kind: str, call: Callable[..., T], *args: Any,
              passes: tuple[type[BaseException], ...] = (HarnessError,)) -> T:
    """`call(*args)`, an exception of the plugin's code re-raised as a `PluginFailure` of `kind`
    (its `error` the original); the exceptions of `passes` go through unchanged: by default the
    user's `HarnessError`, in the trial loop the loop's own control flow."""
    try:
        return call(*args)
    except passes:
        raise
    except Exception as exc:
        raise PluginFailure(kind, exc) from exc


def describe(record: Mapping[str, str]) -> str:
    """An `error` record as one line: who raised what (the message's whitespace collapsed, at most
    `MAX_LINE` characters of it)."""
    message = " ".join(record["message"].split())
    if len(message) > MAX_LINE:
        message = message[:MAX_LINE - 1] + "…"
    return (f"{record['kind']} {record['entry']!r} (plugin {record['plugin']!r}, {record['distribution']} "
            f"{record['version']}) raised {record['type']}" + (f": {message}" if message else ""))
