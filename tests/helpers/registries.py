"""Registries for tests: the built-in registry with test doubles added (attributed to a built-in
plugin), for good or for the length of a `with` block, and every built-in entry's parameters."""

from __future__ import annotations

import contextlib
from collections.abc import Iterator

from poleharness.params import Param
from poleharness.registry.entries import KINDS, Entry
from poleharness.registry.manager import Registry


def registry_with(*learners: type) -> Registry:
    """The installed registry with `learners` added as learners."""
    registry = Registry.load(strict=False, warn=lambda m: None)
    plugin = registry.entry("learners", "linear").plugin
    for cls in learners:
        registry.entries["learners"].setdefault(cls.name, Entry("learners", cls.name, cls, plugin))
    return registry


@contextlib.contextmanager
def added(registry: Registry, *entries: tuple[str, type]) -> Iterator[Registry]:
    """`registry` with each (kind, class) of `entries` added (attributed to the plugin of `barto`)
    inside the block, and removed again after it."""
    plugin = registry.entry("plants", "barto").plugin
    for kind, cls in entries:
        registry.entries[kind][cls.name] = Entry(kind, cls.name, cls, plugin)
    try:
        yield registry
    finally:
        for kind, cls in entries:
            del registry.entries[kind][cls.name]


def builtin_parameters() -> Iterator[tuple[str, Param]]:
    """("KIND NAME PARAM", its Param) for every parameter of every built-in entry."""
    registry = Registry.load(strict=True)
    for kind in KINDS:
        for name in registry.names(kind):
            entry = registry.entry(kind, name)
            if entry.plugin.distribution == "poleharness":
                for p in getattr(entry.obj, "parameters", ()):
                    yield f"{kind} {name} {p.name}", p


def source_kind(param: Param) -> str:
    """The first word of a parameter's `source`: one of `poleharness.params.SOURCES`, or `UNSPECIFIED`."""
    return param.source.partition(":")[0]
