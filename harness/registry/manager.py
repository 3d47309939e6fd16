"""The plugin manager: loads entry-point plugins, collects what they register, reports breakage.

Loading and registering:

- A plugin that fails to import, whose register hook raises, or that registers an entry the
  guide's checks reject (`poleharness.registry.registration`: a simulated plant without `dt`, a plant
  without a default start, a malformed parameter tuple, a missing method ...) is reported by
  plugin and entry name on one line (through `warn`, stderr by default) and what it broke is
  skipped; everything else keeps working. A note (a plain-Python `step_one`) is one line and
  skips nothing. With `strict` (the CLI's ``--strict-plugins`` or ``POLEHARNESS_STRICT_PLUGINS=1``)
  every such report but a note is an error instead. `reports` keeps them for
  ``poleharness plugins``.
- Two plugins registering one name under one kind is a *conflict*. It does not stop the
  commands that do not use the name (``poleharness plugins`` and ``list`` show it with both
  providers): looking the name up is the error, naming both providers and how to disable one.
  At load time a conflict is a one-line warning (an error under `strict`).
- Disabling (pytest's ``-p no:NAME``): the names given to `Registry.load` (the CLI's repeatable
  ``--disable-plugin NAME``, plus ``POLEHARNESS_DISABLE_PLUGINS``, comma- or space-separated) skip
  plugins before they are imported. A NAME is an entry-point name, a distribution name (every
  entry point of it), or ``DIST:ENTRY_POINT``; a NAME matching entry points of several
  distributions is an error listing them, a NAME matching nothing a one-line warning.

Provenance: a run resolves its names through `recording()`, a view of the registry that
records every entry looked up through it (those the learner or task looks up itself, such as a
boxes learner's decoder or the predictor's optimizers, included), and its document's
`provenance` (`Registry.provenance`) names the plugin, distribution and version of each.
"""

from __future__ import annotations

import sys
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field, replace
from importlib.metadata import EntryPoint, entry_points
from types import ModuleType
from typing import Any

import pluggy

from poleharness import hookspecs
from poleharness.errors import HarnessError, close_matches, unknown_name
from poleharness.registry.entries import (
    DISABLE_ENV,
    KINDS,
    ROLES,
    Entry,
    PluginInfo,
    Report,
    disabled_from_env,
    names_plugin,
    plugin_info,
    strict_from_env,
)

_SINGULAR = {"plants": "plant", "learners": "learner", "optimizers": "optimizer", "tasks": "task",
             "decoders": "decoder"}
def _check(kind: str, singular: str, obj: Any) -> Any:
    """`poleharness.registry.registration.check`, imported with the first entry registered: it imports the
    core's base classes (and numba), which `poleharness --version` never needs."""
    from poleharness.registry.registration import check

    return check(kind, singular, obj)


def _stderr(message: str) -> None:
    print(f"poleharness: {message}", file=sys.stderr)


@dataclass
class Registry:
    """Names of plants, learners, optimizers, tasks and decoders, resolved to the objects plugins
    gave; `used` is None, or (in a `recording()` view) every entry looked up through it."""

    strict: bool = False
    warn: Callable[[str], None] = _stderr
    plugins: list[PluginInfo] = field(default_factory=list)
    entries: dict[str, dict[str, Entry]] = field(default_factory=lambda: {k: {} for k in KINDS})
    #: (kind, name) -> every entry registered under it, when more than one plugin registered it.
    conflicts: dict[tuple[str, str], list[Entry]] = field(default_factory=dict)
    reports: list[Report] = field(default_factory=list)
    #: The names asked to be disabled (as given to `load`, so a worker process can load alike).
    disabled: tuple[str, ...] = ()
    used: list[Entry] | None = None
    #: The plugins' `resolve_entry` hooks, each with its plugin, in the order they are asked.
    resolvers: list[tuple[Callable[..., Any], PluginInfo]] = field(default_factory=list)

    @classmethod
    def load(
        cls,
        strict: bool | None = None,
        points: Iterable[EntryPoint] | None = None,
        warn: Callable[[str], None] = _stderr,
        disable: Iterable[str] | None = None,
    ) -> Registry:
        """Load every plugin of the ``poleharness`` entry-point group (or the given points) but
        those `disable` names (``POLEHARNESS_DISABLE_PLUGINS``'s when None)."""
        names = tuple(disabled_from_env() if disable is None else disable)
        registry = cls(strict=strict_from_env() if strict is None else strict, warn=warn, disabled=names)
        pm = pluggy.PluginManager(hookspecs.PROJECT)
        pm.add_hookspecs(hookspecs)
        found = entry_points(group=hookspecs.PROJECT) if points is None else points
        infos = sorted(((point, plugin_info(point)) for point in found),
                       key=lambda pair: (pair[1].name, pair[1].distribution))
        off = registry._to_disable([info for _point, info in infos], names)
        loaded: dict[str, PluginInfo] = {}
        for i, (point, info) in enumerate(infos):
            if i in off:
                registry.plugins.append(replace(info, disabled=True))
            elif registry._load_one(pm, point, info):
                loaded[_key(info)] = info
        for kind in KINDS:
            hook = getattr(pm.hook, f"register_{kind}")
            for impl in hook.get_hookimpls():
                registry._call(kind, impl.function, loaded[impl.plugin_name])
        # resolve_entry is firstresult: tried in pluggy's calling order, the last registered first
        registry.resolvers = [(impl.function, loaded[impl.plugin_name])
                              for impl in reversed(pm.hook.resolve_entry.get_hookimpls())]
        return registry

    def _to_disable(self, infos: list[PluginInfo], names: Iterable[str]) -> set[int]:
        """The indices of `infos` that `names` disable (see the module docstring)."""
        off: set[int] = set()
        for name in dict.fromkeys(names):
            hits = [i for i, p in enumerate(infos) if names_plugin(name, p)]
            providers = {infos[i].distribution for i in hits}
            if not hits:
                known = {p.name for p in infos} | {p.distribution for p in infos}
                self.warn(f"cannot disable {name!r}: no plugin entry point or distribution has that name"
                          f"{close_matches(name, known)}; ignored")
            elif len(providers) > 1:
                listed = ", ".join(infos[i].label() for i in hits)
                raise HarnessError(
                    f"cannot disable {name!r}: it names entry points of {len(providers)} distributions: {listed}; "
                    "name one as DISTRIBUTION:ENTRY_POINT (e.g. "
                    f"{infos[hits[-1]].distribution}:{infos[hits[-1]].name}) "
                    "or name a distribution"
                )
            off.update(hits)
        return off

    def _problem(self, info: PluginInfo, message: str) -> None:
        text = f"plugin {info.label()} {message}"
        if self.strict:
            raise HarnessError(text)
        self.warn(text + " — skipped")

    def _load_one(self, pm: pluggy.PluginManager, point: EntryPoint, info: PluginInfo) -> bool:
        try:
            module: ModuleType = point.load()
            pm.register(module, name=_key(info))
        except Exception as exc:  # a third party's import can fail any way at all
            reason = f"{type(exc).__name__}: {exc}".strip()
            self.plugins.append(replace(info, error=reason))
            self._problem(info, f"failed to load: {reason}")
            return False
        self.plugins.append(info)
        return True

    def _call(self, kind: str, function: Callable[..., Any], info: PluginInfo) -> None:
        singular = _SINGULAR[kind]

        def register(obj: Any) -> None:
            verdict = _check(kind, singular, obj)
            name = verdict.name
            if verdict.problems:
                reason = "; ".join(verdict.problems)
                self.reports.append(Report(info, "skipped", kind, name, reason))
                what = singular if name is None else f"{singular} {name!r}"
                self._problem(info, f"registered a malformed {what}: {reason}")
                return
            # A note is legal: `poleharness plugins` shows it, and a run that meets it says so itself
            # (e.g. the slow step-by-step path), so loading stays quiet.
            self.reports += [Report(info, "note", kind, name, note) for note in verdict.notes]
            self._add(Entry(kind, name, obj, info))

        try:
            function(register=register)
        except HarnessError:
            raise
        except Exception as exc:
            reason = f"{type(exc).__name__}: {exc}"
            self.reports.append(Report(info, "failed", kind, None, reason))
            self._problem(info, f"failed in register_{kind}: {reason}")

    def _add(self, entry: Entry) -> None:
        """Add a checked entry; a second one of its kind and name makes a conflict."""
        existing = self.entries[entry.kind].get(entry.name)
        if existing is None:
            self.entries[entry.kind][entry.name] = entry
            return
        if existing.plugin == entry.plugin and existing.obj is entry.obj:
            return  # registered twice by one plugin: the same entry
        providers = self.conflicts.setdefault((entry.kind, entry.name), [existing])
        providers.append(entry)
        message = (f"{self._conflict((entry.kind, entry.name))}; "
                   "using it is an error until one is disabled (--disable-plugin NAME)")
        if self.strict:
            raise HarnessError(message)
        self.warn(message)

    def _conflict(self, key: tuple[str, str]) -> str:
        providers = self.conflicts[key]
        who = ", ".join(e.plugin.label() for e in providers)
        return f"{_SINGULAR[key[0]]} {key[1]!r} is registered by {len(providers)} plugins: {who}"

    def add(self, kind: str, obj: Any, plugin: PluginInfo) -> None:
        """Register `obj` directly (e.g. a decoder a task file defines), as a plugin would."""
        verdict = _check(kind, _SINGULAR[kind], obj)
        if verdict.problems:
            raise HarnessError(f"cannot add {_SINGULAR[kind]}: {'; '.join(verdict.problems)}")
        existing = self.entries[kind].get(obj.name)
        if existing is not None and existing.obj != obj:
            raise HarnessError(f"{_SINGULAR[kind]} {obj.name!r} is already registered by plugin "
                               f"{existing.plugin.name!r}")
        self.entries[kind][obj.name] = Entry(kind, obj.name, obj, plugin)

    def names(self, kind: str) -> list[str]:
        return sorted(self.entries[kind])

    def providers(self, kind: str, name: str) -> list[Entry]:
        """Every entry registered as `name`: one, or all the providers of a conflict."""
        return self.conflicts.get((kind, name), [self.entries[kind][name]])

    def entry(self, kind: str, name: str) -> Entry:
        """The entry registered as `name`, or a one-line error: with the close matches for an
        unknown name, naming the providers for a conflict."""
        if (kind, name) in self.conflicts:
            raise HarnessError(f"{self._conflict((kind, name))}; disable one with --disable-plugin NAME "
                               f"(or {DISABLE_ENV}), NAME an entry point or distribution")
        found = self.entries[kind].get(name)
        if found is None:
            found = self._resolve(kind, name)
        if found is None:
            raise unknown_name(_SINGULAR[kind], name, self.entries[kind])
        if self.used is not None:
            self.used.append(found)
        return found

    def _resolve(self, kind: str, name: str) -> Entry | None:
        """The entry a plugin's `resolve_entry` hook gives for an unregistered name, if one does."""
        for function, info in self.resolvers:
            try:
                obj = function(kind=kind, name=name)
            except HarnessError:
                raise
            except Exception as exc:  # a third party's hook can fail any way at all: one line, not a traceback
                raise HarnessError(f"plugin {info.label()} failed to resolve {_SINGULAR[kind]} {name!r}: "
                                   f"{type(exc).__name__}: {exc}") from None
            if obj is not None:
                provider = getattr(obj, "provided_by", None)
                if provider:
                    info = replace(info, distribution=provider["distribution"], version=provider["version"],
                                   module=provider["module"])
                return Entry(kind, name, obj, info)
        return None

    def get(self, kind: str, name: str) -> Any:
        return self.entry(kind, name).obj

    def registered(self, kind: str) -> dict[str, Any]:
        """Every object of `kind` by name (a name in conflict left out), none recorded as used."""
        return {name: entry.obj for name, entry in self.entries[kind].items() if (kind, name) not in self.conflicts}

    def extended(self) -> Registry:
        """A view of this registry with entry tables of its own (the entries themselves shared), so
        that what is added to it (a task file's decoders) stays in it; it records into the same
        `used` as this registry."""
        return replace(self, entries={kind: dict(table) for kind, table in self.entries.items()})

    def recording(self) -> Registry:
        """A view of this registry (as `extended`) that records every entry looked up through it
        in `used`, for `provenance`."""
        return replace(self.extended(), used=[])

    def provenance(self, **roles: str) -> dict[str, Any]:
        """A result document's `provenance`: for each role given (``plant=NAME``, ``learner=``,
        ``task=``, ``optimizer=``) its entry's provider, and in `uses` every other entry looked up
        through this view (in lookup order, each once)."""
        direct = {role: self.entry(ROLES[role], name) for role, name in roles.items()}
        seen = {(e.kind, e.name) for e in direct.values()}
        uses = []
        for e in self.used or ():
            if (e.kind, e.name) not in seen:
                seen.add((e.kind, e.name))
                uses.append(e.provenance())
        return {**{role: e.provenance() for role, e in direct.items()}, "uses": uses}

    def plugin_rows(self) -> list[dict[str, Any]]:
        """One row per plugin (``poleharness plugins --json``): its PluginInfo, the entries it had
        `skipped` (`name` null when it had none), its register hooks that raised (`failed_hooks`),
        its `conflicts` (with every provider) and `notes`."""
        rows = []
        for info in self.plugins:
            mine = [r for r in self.reports if r.plugin == info]
            conflicts = [
                {"kind": kind, "name": name, "providers": [
                    {"plugin": e.plugin.name, "distribution": e.plugin.distribution, "version": e.plugin.version}
                    for e in entries]}
                for (kind, name), entries in self.conflicts.items() if any(e.plugin == info for e in entries)
            ]
            rows.append({
                **info.__dict__,
                "skipped": [{"kind": r.kind, "name": r.name, "reason": r.message}
                            for r in mine if r.status == "skipped"],
                "failed_hooks": [{"hook": f"register_{r.kind}", "error": r.message}
                                 for r in mine if r.status == "failed"],
                "conflicts": conflicts,
                "notes": [{"kind": r.kind, "name": r.name, "note": r.message} for r in mine if r.status == "note"],
            })
        return rows

    def versions(self) -> list[dict[str, str]]:
        """Every loaded plugin's name, distribution and version, for result documents."""
        return [
            {"name": p.name, "distribution": p.distribution, "version": p.version}
            for p in self.plugins
            if p.error is None and not p.disabled
        ]


def _key(info: PluginInfo) -> str:
    """The plugin's name in pluggy: unique even when two distributions use one entry-point name."""
    return f"{info.distribution}:{info.name}"
