"""Every hook a poleharness plugin can implement, in one place (pytest's and llm's pattern).

A plugin is a module named by an entry point in the group ``poleharness``. Each hook is handed a
``register`` callable; calling it with an object adds that object under its ``name``.
"""

from __future__ import annotations

from collections.abc import Callable

import pluggy

PROJECT = "poleharness"
hookspec = pluggy.HookspecMarker(PROJECT)
hookimpl = pluggy.HookimplMarker(PROJECT)


@hookspec
def register_plants(register: Callable[[object], None]) -> None:
    """Register plant classes (subclasses of `poleharness.plant.Plant`)."""


@hookspec
def register_learners(register: Callable[[object], None]) -> None:
    """Register learner classes (subclasses of `poleharness.learner.OnlineLearner`)."""


@hookspec
def register_optimizers(register: Callable[[object], None]) -> None:
    """Register network optimizers (objects with `name`, `description` and `minimize`)."""


@hookspec
def register_tasks(register: Callable[[object], None]) -> None:
    """Register tasks (objects with `name` and `description`)."""


@hookspec
def register_decoders(register: Callable[[object], None]) -> None:
    """Register state-space decoders (instances of `poleharness.decoder.Decoder`) for the boxes learners."""
