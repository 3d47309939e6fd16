"""Plants: the base classes, the session shape the trial loop talks through, and compiled helpers.

Every plant is driven as a *session* — reset, observe, apply a force, observe — so a live device
(the rig of chapter 5, which cannot be stepped from an arbitrary state) and a simulation look the
same to the trial loop. A simulation additionally exposes its dynamics as one pure compiled
function ``step_one(state, u, p) -> next_state`` that hot loops (learners' trial kernels) call
directly, and a NumPy-level ``step`` that serves one state or a batch through that same function.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, ClassVar, Protocol

import numpy as np
from numba import njit

from poleharness.errors import unknown_name
from poleharness.params import Param, resolve


@dataclass(frozen=True)
class Start:
    """A named start state; `state` None means drawn from U(-`spread`, `spread`) per variable."""

    name: str
    description: str
    state: tuple[float, ...] | None = None
    spread: float = 0.05

    def draw(self, rng: np.random.Generator, size: int) -> np.ndarray:
        if self.state is not None:
            return np.array(self.state, dtype=np.float64)
        return rng.uniform(-self.spread, self.spread, size)


class PlantSession(Protocol):
    """What the trial loop needs of any plant, simulated or live."""

    def reset(self, start: np.ndarray) -> np.ndarray:
        """Bring the plant to (or near) `start`; return the observed state."""

    def apply(self, u: float) -> tuple[np.ndarray, bool]:
        """Apply force `u` for one time step; return the observed state and whether it collapsed."""


class _FirstStart:
    """The default of `Plant.default_start`: the first name in the plant's `starts` (None if none)."""

    def __get__(self, obj: object, owner: type) -> str | None:
        starts = getattr(owner, "starts", None)
        return next(iter(starts), None) if isinstance(starts, Mapping) else None


class Plant:
    """A registered plant class. Instances are configured by `__init__(**overrides)`.

    Subclasses set `name`, `description`, `parameters`, `state_names`, `starts` and implement
    `session()`; they may set `default_start`.
    """

    name: ClassVar[str]
    description: ClassVar[str]
    parameters: ClassVar[tuple[Param, ...]]
    state_names: ClassVar[tuple[str, ...]]
    starts: ClassVar[Mapping[str, Start]]
    #: The start state (a name in `starts`) for a run that names none its plant has; unless a
    #: plant sets it, the first of its `starts`.
    default_start: ClassVar[str] = _FirstStart()  # type: ignore[assignment]

    def __init__(self, **overrides: Any) -> None:
        self.params = resolve(self.parameters, overrides, f"plant {self.name!r}")

    def start(self, name: str) -> Start:
        try:
            return self.starts[name]
        except KeyError:
            raise unknown_name(f"start state of plant {self.name!r}", name, self.starts) from None

    def session(self) -> PlantSession:
        raise NotImplementedError


@njit(cache=True)
def outside(state: tuple, bounds: np.ndarray) -> bool:
    """True when any variable is not strictly inside its (low, high) bound; NaN is outside."""
    for i in range(len(state)):
        if not (bounds[i, 0] < state[i] < bounds[i, 1]):
            return True
    return False


@njit(cache=True)
def outside_rows(states: np.ndarray, bounds: np.ndarray, out: np.ndarray) -> None:
    """`outside` for every row of a batch of states."""
    for i in range(states.shape[0]):
        out[i] = False
        for j in range(states.shape[1]):
            if not (bounds[j, 0] < states[i, j] < bounds[j, 1]):
                out[i] = True
                break


class SimulatedPlant(Plant):
    """A plant given by a pure discrete-time map, compiled with numba.

    Subclasses provide `step_one(state: tuple, u, p) -> tuple` (the dynamics of one state: the
    only implementation of the physics), `step_rows(states, u, p, out)` (the same function over the
    rows of a batch), `packed()` (the float64 parameter vector `p`) and `bounds`, an (n, 2) array
    of open intervals outside which the plant has collapsed (table B.2 for the cart-pole).
    Learners' compiled trial kernels call `step_one` directly; states are tuples there because
    numba passes them in registers, which is about twice as fast as array rows.
    """

    step_one: ClassVar[Any]
    step_rows: ClassVar[Any]
    bounds: np.ndarray

    def __init__(self, **overrides: Any) -> None:
        super().__init__(**overrides)
        self.p = self.packed()

    @property
    def dt(self) -> float:
        return float(self.params["dt"])

    def packed(self) -> np.ndarray:
        raise NotImplementedError

    def step(self, state: np.ndarray, u: float | np.ndarray) -> np.ndarray:
        """The next state(s): `state` is one state (n,) or a batch (b, n), `u` a force or (b,)."""
        state = np.asarray(state, dtype=np.float64)
        if state.ndim == 1:
            return np.array(type(self).step_one(tuple(state), float(u), self.p))
        out = np.empty_like(state)
        forces = np.ascontiguousarray(np.broadcast_to(np.asarray(u, dtype=np.float64), state.shape[:1]))
        type(self).step_rows(np.ascontiguousarray(state), forces, self.p, out)
        return out

    def failed(self, state: np.ndarray | tuple) -> bool | np.ndarray:
        """Whether a state (n,) has collapsed, or for a batch (b, n) a boolean array per row."""
        if isinstance(state, np.ndarray) and state.ndim == 2:
            out = np.empty(state.shape[0], dtype=np.bool_)
            outside_rows(np.ascontiguousarray(state, dtype=np.float64), self.bounds, out)
            return out
        return bool(outside(tuple(float(v) for v in state), self.bounds))

    def session(self) -> "SimulatedSession":
        return SimulatedSession(self)


class SimulatedSession:
    """The session shape over a simulated plant's pure step."""

    def __init__(self, plant: SimulatedPlant) -> None:
        self.plant = plant
        self.state: tuple = ()

    def reset(self, start: np.ndarray) -> np.ndarray:
        self.state = tuple(float(v) for v in start)
        return np.array(self.state)

    def apply(self, u: float) -> tuple[np.ndarray, bool]:
        self.state = type(self.plant).step_one(self.state, float(u), self.plant.p)
        return np.array(self.state), bool(outside(self.state, self.plant.bounds))
