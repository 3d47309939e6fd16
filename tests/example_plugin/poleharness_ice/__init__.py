"""poleharness-ice: an example third-party plugin with one entry of every kind.

Found by poleharness through the `poleharness` entry-point group alone (see pyproject.toml);
nothing in poleharness names it. Written against docs/plugins.md, subclassing only the core's
base classes:

- plant `ice` (`plant.py`): the frictionless cart-pole, a `SimulatedPlant` with compiled dynamics;
- plant `ice-rig` (`rig.py`): a live-shaped plant, driven only through its session;
- learner `ice-ase` (`learner.py`): an online learner with a compiled trial kernel;
- learner `one-plus-one` (`search.py`): a policy-search learner, a (1+1)-ES on the regulator;
- optimizer `backtrack` (`optimizer.py`): steepest descent with a backtracking line search;
- task `saddle` (`task.py`): a small regression data set;
- decoder `ice81` (`decoder.py`): a coarse boxes decoder.
"""

from __future__ import annotations

from poleharness import hookimpl

from poleharness_ice.decoder import ICE81
from poleharness_ice.learner import IceAse
from poleharness_ice.optimizer import Backtrack
from poleharness_ice.plant import Ice
from poleharness_ice.rig import IceRig
from poleharness_ice.search import OnePlusOne
from poleharness_ice.task import Saddle


@hookimpl
def register_plants(register) -> None:
    register(Ice)
    register(IceRig)


@hookimpl
def register_learners(register) -> None:
    register(IceAse)
    register(OnePlusOne)


@hookimpl
def register_optimizers(register) -> None:
    register(Backtrack)


@hookimpl
def register_tasks(register) -> None:
    register(Saddle)


@hookimpl
def register_decoders(register) -> None:
    register(ICE81)
