"""Test doubles of `ase-ace` shared by the ASE/ACE, rig and trial-cycle tests: one that remembers
the learners it made, one driven step by step without its compiled kernel (`registries.registry_with`
makes a registry that knows them)."""

from __future__ import annotations

from poleharness.plugins.learners.ase_ace import AseAce


class Recorded(AseAce):
    """`ase-ace` that remembers the learners it made (to read their final weights)."""

    name = "ase-ace-recorded"
    made: list[AseAce] = []

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        Recorded.made.append(self)


class Stepped(Recorded):
    """The same learner without its compiled kernel: driven step by step through act/learn."""

    name = "ase-ace-stepped"

    def trial_kernel(self, plant):
        return None

