"""Every hook a poleharness plugin can implement, in one place (pytest's and llm's pattern).

A plugin is a module named by an entry point in the group ``poleharness``. Each hook is handed a
``register`` callable; calling it with an object adds that object under its ``name``. What is
registered is checked at once (`poleharness.registration`: names, descriptions, a `parameters`
tuple of `poleharness.params.Param` whose defaults validate, the methods of its kind); an entry
that fails is reported by plugin and entry name and skipped. Two plugins registering one name
make that name unusable until one is disabled (``--disable-plugin NAME``).
"""

from __future__ import annotations

from collections.abc import Callable

import pluggy

PROJECT = "poleharness"
hookspec = pluggy.HookspecMarker(PROJECT)
hookimpl = pluggy.HookimplMarker(PROJECT)


@hookspec
def register_plants(register: Callable[[object], None]) -> None:
    """Register plant classes: subclasses of `poleharness.plant.Plant` (a live plant: `session()`)
    or of `poleharness.plant.SimulatedPlant` (a `dt` parameter, `step_one`, preferably
    numba-compiled, and `packed()`), with `state_names`, `starts` and a `default_start` among them
    (the first of `starts` unless set)."""


@hookspec
def register_learners(register: Callable[[object], None]) -> None:
    """Register learner classes: subclasses of `poleharness.learner.OnlineLearner` (`act`,
    optionally `start_trial`, `learn`, `trial_kernel`) or of `PolicySearchLearner` (`propose`,
    `tell`)."""


@hookspec
def register_optimizers(register: Callable[[object], None]) -> None:
    """Register network optimizer classes: subclasses of `poleharness.optimizer.Optimizer` that
    write `iterate()` (its `minimize()` drives it and enforces the budget)."""


@hookspec
def register_tasks(register: Callable[[object], None]) -> None:
    """Register training task classes: subclasses of `poleharness.task.TrainingTask` that write
    `data()` (and declare their data choices as `parameters`)."""


@hookspec
def register_decoders(register: Callable[[object], None]) -> None:
    """Register state-space decoders (instances of `poleharness.decoder.Decoder`) for the boxes learners."""
