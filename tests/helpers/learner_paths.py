"""A learner driven by its compiled trial kernel and step by step through act/learn, for tests
that the two paths give the same trials and weights, and a run whose first trial starts with a
weight made non-finite (for `forward-model` and `brody`, which share the forward model's state)."""

from __future__ import annotations

from unittest import mock

from poleharness.budget import Budget
from poleharness.engine.run import execute
from poleharness.engine.setup import RunSpec
from poleharness.plugins.learners import forward_model as fm
from poleharness.registry.manager import Registry

CMD = ["poleharness", "test"]


def two_paths(base: type) -> tuple[type, type]:
    """(Recorded, Stepped) subclasses of learner `base`: Recorded remembers the learners it made
    (in `made`), Stepped is Recorded driven step by step through act/learn (no kernel)."""
    name = base.name
    recorded = type("Recorded", (base,), {"name": f"{name}-recorded", "made": []})
    original = recorded.__init__

    def __init__(self, *args, **kwargs):
        original(self, *args, **kwargs)
        recorded.made.append(self)

    recorded.__init__ = __init__
    stepped = type("Stepped", (recorded,), {"name": f"{name}-stepped", "trial_kernel": lambda self, plant: None})
    return recorded, stepped


def both_paths(reg: Registry, recorded: type, case: dict) -> tuple[dict, dict, object, object]:
    """The run `case` by the kernel and step by step: (documents and learners of each)."""
    made = []
    for name in (recorded.name, recorded.name.replace("-recorded", "-stepped")):
        recorded.made.clear()
        made.append(execute(RunSpec("barto", name, **case), reg, CMD))
        made.append(recorded.made[0])
    fast, kernel, slow, stepped = made
    return fast, slow, kernel, stepped


def poisoned_run(reg, recorded: type, poison, **spec) -> tuple[dict, object]:
    """A 3-trial run of `recorded` whose first trial starts with `poison(learner)` applied (a weight
    made non-finite) instead of the learner's own start_trial: (document, learner)."""
    recorded.made.clear()
    original = recorded.start_trial

    def poisoned(self, state):
        if not getattr(self, "_poisoned", False):
            self._poisoned = True
            poison(self)
            self.mem[fm.HAS_PREV] = 0.0
            return
        original(self, state)

    with mock.patch.object(recorded, "start_trial", poisoned):
        doc = execute(RunSpec("barto", recorded.name, Budget(max_trials=3, max_steps=500), **spec), reg, CMD)
    return doc, recorded.made[0]
