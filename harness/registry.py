"""The plugin manager: loads entry-point plugins, collects what they register, reports breakage.

A plugin that fails to import, or registers something malformed, is reported by name (through
`warn`, stderr by default) and skipped; everything else keeps working. With `strict` (the CLI's
``--strict-plugins`` or ``POLEHARNESS_STRICT_PLUGINS=1``) any such report is an error instead.
Two plugins registering the same name under one kind is always an error naming both.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from importlib.metadata import EntryPoint, entry_points
from types import ModuleType
from typing import Any

import pluggy

from poleharness import hookspecs
from poleharness.decoder import Decoder
from poleharness.errors import HarnessError, unknown_name
from poleharness.params import Param

KINDS = ("plants", "learners", "optimizers", "tasks", "decoders")
STRICT_ENV = "POLEHARNESS_STRICT_PLUGINS"
_SINGULAR = {"plants": "plant", "learners": "learner", "optimizers": "optimizer", "tasks": "task", "decoders": "decoder"}


@dataclass(frozen=True)
class PluginInfo:
    """One entry point of the group: where it came from and, if it broke, why."""

    name: str
    distribution: str
    version: str
    module: str
    error: str | None = None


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


def _malformed(kind: str, obj: Any) -> str | None:
    """Why `obj` cannot be registered as a `kind`, or None when it can."""
    name = getattr(obj, "name", None)
    if not isinstance(name, str) or not name or name != name.strip():
        return f"has no usable 'name' (got {name!r})"
    if not isinstance(getattr(obj, "description", None), str):
        return f"{name!r} has no 'description' string"
    if kind == "decoders":
        return None if isinstance(obj, Decoder) else f"{name!r} is not a poleharness.decoder.Decoder"
    params = getattr(obj, "parameters", None)
    if not isinstance(params, tuple) or not all(isinstance(p, Param) for p in params):
        return f"{name!r} has no 'parameters' tuple of poleharness.params.Param"
    if not callable(obj):
        return f"{name!r} is not callable"
    return None


def strict_from_env() -> bool:
    return os.environ.get(STRICT_ENV, "").strip().lower() in ("1", "true", "yes")


def _stderr(message: str) -> None:
    print(f"poleharness: {message}", file=sys.stderr)


@dataclass
class Registry:
    """Names of plants, learners, optimizers and tasks, resolved to the objects plugins gave."""

    strict: bool = False
    warn: Callable[[str], None] = _stderr
    plugins: list[PluginInfo] = field(default_factory=list)
    entries: dict[str, dict[str, Entry]] = field(default_factory=lambda: {k: {} for k in KINDS})

    @classmethod
    def load(
        cls,
        strict: bool | None = None,
        points: Iterable[EntryPoint] | None = None,
        warn: Callable[[str], None] = _stderr,
    ) -> "Registry":
        """Load every plugin of the ``poleharness`` entry-point group (or the given points)."""
        registry = cls(strict=strict_from_env() if strict is None else strict, warn=warn)
        pm = pluggy.PluginManager(hookspecs.PROJECT)
        pm.add_hookspecs(hookspecs)
        found = entry_points(group=hookspecs.PROJECT) if points is None else points
        loaded: dict[str, PluginInfo] = {}
        for point in sorted(found, key=lambda p: p.name):
            info = registry._load_one(pm, point)
            if info is not None:
                loaded[point.name] = info
        for kind in KINDS:
            hook = getattr(pm.hook, f"register_{kind}")
            for impl in hook.get_hookimpls():
                registry._call(kind, impl.function, loaded[impl.plugin_name])
        return registry

    def _problem(self, info: PluginInfo, message: str) -> None:
        text = f"plugin {info.name!r} ({info.distribution} {info.version}) {message}"
        if self.strict:
            raise HarnessError(text)
        self.warn(text + " — skipped")

    def _load_one(self, pm: pluggy.PluginManager, point: EntryPoint) -> PluginInfo | None:
        dist = getattr(point, "dist", None)
        info = PluginInfo(
            name=point.name,
            distribution=dist.name if dist is not None else "?",
            version=dist.version if dist is not None else "?",
            module=point.value,
        )
        try:
            module: ModuleType = point.load()
            pm.register(module, name=point.name)
        except Exception as exc:  # a third party's import can fail any way at all
            reason = f"{type(exc).__name__}: {exc}".strip()
            self.plugins.append(PluginInfo(**{**info.__dict__, "error": reason}))
            self._problem(info, f"failed to load: {reason}")
            return None
        self.plugins.append(info)
        return info

    def _call(self, kind: str, function: Callable[..., Any], info: PluginInfo) -> None:
        def register(obj: Any) -> None:
            why = _malformed(kind, obj)
            if why is not None:
                self._problem(info, f"registered a malformed {_SINGULAR[kind]}: {why}")
                return
            existing = self.entries[kind].get(obj.name)
            if existing is not None:
                raise HarnessError(
                    f"{_SINGULAR[kind]} {obj.name!r} is registered by two plugins: "
                    f"{existing.plugin.name!r} ({existing.plugin.distribution}) and "
                    f"{info.name!r} ({info.distribution})"
                )
            self.entries[kind][obj.name] = Entry(kind, obj.name, obj, info)

        try:
            function(register=register)
        except HarnessError:
            raise
        except Exception as exc:
            self._problem(info, f"failed in register_{kind}: {type(exc).__name__}: {exc}")

    def add(self, kind: str, obj: Any, plugin: PluginInfo) -> None:
        """Register `obj` directly (e.g. a decoder a task file defines), as a plugin would."""
        why = _malformed(kind, obj)
        if why is not None:
            raise HarnessError(f"cannot add {_SINGULAR[kind]}: {why}")
        existing = self.entries[kind].get(obj.name)
        if existing is not None and existing.obj != obj:
            raise HarnessError(f"{_SINGULAR[kind]} {obj.name!r} is already registered by plugin {existing.plugin.name!r}")
        self.entries[kind][obj.name] = Entry(kind, obj.name, obj, plugin)

    def names(self, kind: str) -> list[str]:
        return sorted(self.entries[kind])

    def entry(self, kind: str, name: str) -> Entry:
        """The entry registered as `name`, or a one-line error with the close matches."""
        try:
            return self.entries[kind][name]
        except KeyError:
            raise unknown_name(_SINGULAR[kind], name, self.entries[kind]) from None

    def get(self, kind: str, name: str) -> Any:
        return self.entry(kind, name).obj

    def versions(self) -> list[dict[str, str]]:
        """Every loaded plugin's name, distribution and version, for result documents."""
        return [
            {"name": p.name, "distribution": p.distribution, "version": p.version}
            for p in self.plugins
            if p.error is None
        ]
