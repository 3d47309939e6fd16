"""The registry's plain data and how plugins are found and named: the kinds of entry, a plugin
(`PluginInfo`, one entry point of the group) and what it registered (`Entry`, `Report`), the
environment's strict and disable settings, PEP 503 name normalisation, and the sub-commands plugins
add (entry-point group ``poleharness.commands``). Nothing here imports pluggy or a plugin, so the
command line's `--help` and `--version` read it cheaply; `poleharness.registry.manager` loads the
plugins.
"""

from __future__ import annotations

import os
import re
from collections.abc import Iterable
from dataclasses import dataclass
from importlib.metadata import EntryPoint, entry_points
from typing import Any

KINDS = ("plants", "learners", "optimizers", "tasks", "decoders")
STRICT_ENV = "POLEHARNESS_STRICT_PLUGINS"
DISABLE_ENV = "POLEHARNESS_DISABLE_PLUGINS"
#: The entry-point group through which a plugin adds a sub-command (a typer app).
COMMANDS = "poleharness.commands"
#: The roles of a result document's `provenance` that a run uses directly, and their kinds.
ROLES = {"plant": "plants", "learner": "learners", "task": "tasks", "optimizer": "optimizers"}


@dataclass(frozen=True)
class PluginInfo:
    """One entry point of the group: where it came from and, if it broke, why."""

    name: str
    distribution: str
    version: str
    module: str
    error: str | None = None
    disabled: bool = False

    def label(self) -> str:
        return f"{self.name!r} ({self.distribution} {self.version})"


@dataclass(frozen=True)
class Entry:
    """One registered object and the plugin that provided it."""

    kind: str
    name: str
    obj: Any
    plugin: PluginInfo

    @property
    def description(self) -> str:
        lines = self.obj.description.strip().splitlines()
        return lines[0] if lines else ""

    def provenance(self) -> dict[str, str]:
        """Who provided this entry, as a result document's `provenance` records it."""
        return {"kind": self.kind, "name": self.name, "plugin": self.plugin.name,
                "distribution": self.plugin.distribution, "version": self.plugin.version}


@dataclass(frozen=True)
class Report:
    """What loading found in one plugin: an entry `skipped` (why in `message`; `name` None when
    it had no usable name), its ``register_KIND`` hook that `failed` (the exception in `message`),
    or a `note` on an entry that is kept."""

    plugin: PluginInfo
    status: str
    kind: str
    name: str | None
    message: str


def strict_from_env() -> bool:
    return os.environ.get(STRICT_ENV, "").strip().lower() in ("1", "true", "yes")


def disabled_from_env() -> list[str]:
    """The names of ``POLEHARNESS_DISABLE_PLUGINS``, comma- or space-separated."""
    return [n for n in re.split(r"[,\s]+", os.environ.get(DISABLE_ENV, "")) if n]


def canonical(distribution: str) -> str:
    """A distribution name as packaging compares them (PEP 503): case and -_. runs ignored."""
    return re.sub(r"[-_.]+", "-", distribution).lower()


def names_plugin(name: str, info: PluginInfo) -> bool:
    """Whether a `--disable-plugin` NAME names this plugin: its entry point's name, its
    distribution's (compared as PEP 503 normalises them) or DISTRIBUTION:ENTRY_POINT."""
    dist, sep, point = name.partition(":")
    if sep:
        return canonical(info.distribution) == canonical(dist) and info.name == point
    return info.name == name or canonical(info.distribution) == canonical(name)


def command_points(disable: Iterable[str]) -> dict[str, EntryPoint]:
    """The sub-commands plugins add (entry-point group ``poleharness.commands``, each naming a typer
    app), by name, not loaded; those of a plugin `disable` names (as `names_plugin`) left out."""
    names = list(disable)
    points = sorted(entry_points(group=COMMANDS), key=lambda p: p.name)
    return {p.name: p for p in points if not (names and any(names_plugin(n, plugin_info(p)) for n in names))}


def plugin_info(point: EntryPoint) -> PluginInfo:
    """An entry point as the registry names its plugin: entry-point name, distribution, version, module."""
    dist = getattr(point, "dist", None)
    metadata = dist.metadata if dist is not None else {}  # parsed once: each access reads the file
    return PluginInfo(name=point.name, distribution=metadata.get("Name", "?"), version=metadata.get("Version", "?"),
                      module=point.value)
