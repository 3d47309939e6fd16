"""The built-in registry with test doubles added (attributed to the built-in plugin)."""

from __future__ import annotations

from poleharness.registry.manager import Entry, Registry


def registry_with(*learners: type) -> Registry:
    """The installed registry with `learners` added as learners."""
    registry = Registry.load(strict=False, warn=lambda m: None)
    plugin = registry.entry("learners", "linear").plugin
    for cls in learners:
        registry.entries["learners"].setdefault(cls.name, Entry("learners", cls.name, cls, plugin))
    return registry
