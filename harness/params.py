"""Typed, validated parameters of plants and learners, and parsing of `NAME=VALUE` arguments."""

from __future__ import annotations

import math
import re
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any

from poleharness.errors import HarnessError, unknown_name

_KIND_WORDS = {float: "a number", int: "an integer", bool: "true or false", str: "a string"}

#: Where a default comes from: the first word of `Param.source`, then ": " and the reference.
#: - thesis: the thesis gives the value; the reference names its equation, table, section,
#:   figure or appendix ("thesis: table 2.1", "thesis: eq 6.5").
#: - authors: the original authors' choice, with the reference ("authors: Fahlman 1988").
#: - tuned: chosen here by trying values; the reference names the seeds and how (which task
#:   file, or that none was kept), and whether the seeds are among the reported ones.
#: - harness: this harness's own choice where neither gives one (a safeguard, a tolerance, a
#:   structural choice); the reference says why.
SOURCES = ("thesis", "authors", "tuned", "harness")
#: The source of a Param that does not give one (registration and `check plugin` note it).
UNSPECIFIED = "unspecified"
_SOURCE = re.compile(r"(?P<kind>[a-z]+): (?P<reference>\S.*)", re.DOTALL)
_THESIS_PLACE = re.compile(r"\b(eqs?|tables?|sections?|figures?|appendix)\b", re.IGNORECASE)


def source_problem(source: str) -> str | None:
    """Why `source` is not a well-formed `Param.source`, or None if it is (see `SOURCES`)."""
    if source == UNSPECIFIED:
        return None
    match = _SOURCE.fullmatch(source) if isinstance(source, str) else None
    if match is None or match["kind"] not in SOURCES:
        return f"source {source!r} is not 'KIND: reference' with KIND one of {', '.join(SOURCES)}"
    kind, reference = match["kind"], match["reference"]
    if kind == "thesis" and not _THESIS_PLACE.search(reference):
        return f"source {source!r} names no equation, table, section, figure or appendix of the thesis"
    if kind == "tuned" and "seed" not in reference:
        return f"source {source!r} does not name the seeds it was tuned on"
    return None


@dataclass(frozen=True)
class Param:
    """One parameter: its default (often a thesis value), meaning, type and allowed range, and
    where the default comes from.

    `low`/`high` bound the value (inclusive unless `low_open`/`high_open`); `choices` lists the
    allowed strings; `optional` lets the value be None (e.g. a quantity derived unless given).
    `source` is "KIND: reference", KIND one of `SOURCES` ("thesis: table 2.1", "authors: Fahlman
    1988", "tuned: seeds 0-7 ...", "harness: a safeguard ..."); a malformed one is refused here
    (ValueError), and `UNSPECIFIED`, the default, is noted when an entry is registered.
    """

    name: str
    default: Any
    doc: str
    kind: type = float
    low: float | None = None
    high: float | None = None
    low_open: bool = False
    high_open: bool = False
    choices: tuple[str, ...] | None = None
    optional: bool = False
    source: str = UNSPECIFIED

    def __post_init__(self) -> None:
        problem = source_problem(self.source)
        if problem is not None:
            raise ValueError(f"parameter {self.name!r}: {problem}")

    def parse(self, text: str, owner: str) -> Any:
        """Convert the text of a command-line value to this parameter's type, then validate it."""
        where = f"parameter {self.name!r} of {owner}"
        if self.optional and text.strip().lower() in ("none", "null", ""):
            return None
        try:
            if self.kind is bool:
                lowered = text.strip().lower()
                if lowered not in ("true", "false", "1", "0", "yes", "no"):
                    raise ValueError(text)
                value: Any = lowered in ("true", "1", "yes")
            elif self.kind is int:
                value = int(text)
            elif self.kind is float:
                value = float(text)
            else:
                value = text
        except ValueError:
            raise HarnessError(
                f"bad value {text!r} for {where}: expected {_KIND_WORDS[self.kind]}"
            ) from None
        return self.validate(value, owner)

    def validate(self, value: Any, owner: str) -> Any:
        """Check a value's type and range; return it (ints widened to float where floats are due)."""
        return self.check(value, f"parameter {self.name!r} of {owner}")

    def check(self, value: Any, where: str) -> Any:
        """`validate` with the value's place named by `where` (e.g. "--runs", "key 'seeds'").

        No coercion: a string is not a number or a boolean, 2.7 is not an integer; numbers must be
        finite. Only an int is widened, to float, where a float is due.
        """
        if value is None and self.optional:
            return None
        if self.kind is float and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        if not isinstance(value, self.kind) or (self.kind is not bool and isinstance(value, bool)):
            raise HarnessError(f"bad value {value!r} for {where}: expected {_KIND_WORDS[self.kind]}")
        if self.kind in (float, int):
            if self.kind is float and not math.isfinite(value):  # ints are finite (and may exceed floats)
                raise HarnessError(f"bad value {value!r} for {where}: must be finite")
            if self.low is not None and (value < self.low or (self.low_open and value == self.low)):
                op = ">" if self.low_open else ">="
                raise HarnessError(f"bad value {value!r} for {where}: must be {op} {self.low}")
            if self.high is not None and (value > self.high or (self.high_open and value == self.high)):
                op = "<" if self.high_open else "<="
                raise HarnessError(f"bad value {value!r} for {where}: must be {op} {self.high}")
        if self.choices is not None and value not in self.choices:
            raise HarnessError(
                f"bad value {value!r} for {where}: must be one of {', '.join(self.choices)}"
            )
        return str(value) if self.kind is str else value


class Verbatim(str):
    """A string given as a typed value (from a task file): checked as it is, never parsed as
    command-line text, so `bang = "no"` is not false and `delta = "0.5"` is not a number."""


def verbatim(values: Mapping[str, Any]) -> dict[str, Any]:
    """`values` (a task file's table of parameters) with every string marked `Verbatim`."""
    return {k: Verbatim(v) if isinstance(v, str) else v for k, v in values.items()}


def resolve(
    specs: Sequence[Param], overrides: Mapping[str, Any], owner: str
) -> Mapping[str, Any]:
    """Defaults overridden by `overrides` (strings are parsed as command-line text, except
    `Verbatim` ones), as a read-only mapping.

    Unknown names are rejected with the close matches, so a typo never silently does nothing.
    """
    by_name = {p.name: p for p in specs}
    values = {p.name: p.default for p in specs}
    for name, raw in overrides.items():
        if name not in by_name:
            raise unknown_name(f"parameter of {owner}", name, by_name)
        spec = by_name[name]
        text = isinstance(raw, str) and not isinstance(raw, Verbatim)
        values[name] = spec.parse(raw, owner) if text else spec.validate(raw, owner)
    return MappingProxyType(values)


def parse_assignments(items: Iterable[str], flag: str) -> dict[str, str]:
    """`["a=1", "b=x"]` -> `{"a": "1", "b": "x"}`; a malformed item names the flag it came with."""
    out: dict[str, str] = {}
    for item in items:
        name, sep, value = item.partition("=")
        name = name.strip()
        if not sep or not name or not name.isidentifier():
            raise HarnessError(f"malformed {flag} {item!r}: expected NAME=VALUE, e.g. {flag} mu_r=0")
        if name in out:
            raise HarnessError(f"{flag} {name} given twice")
        out[name] = value.strip()
    return out


# Sizes that allocate in proportion (counts, never seed values) are bounded, so that a typo
# cannot exhaust the memory; every bound is named in its error message.
#: Runs of one command (`--runs`), seeds of one suite configuration (`seeds`, `bench --seeds`).
MAX_SEEDS = 10_000
#: Hidden nodes of a trained network (`--hidden`, a suite's `hidden`).
MAX_HIDDEN = 1_000
#: Training patterns a task may generate (its `patterns`, `points`, 3 x `per_class`).
MAX_PATTERNS = 1_000_000
#: Node values (patterns x (inputs + hidden + outputs)) one forward pass holds: 80 MB an array.
MAX_NODE_VALUES = 10_000_000
#: Runs one suite file may expand to (networks x tasks x optimizers x seeds, or variants x seeds).
MAX_JOBS = 100_000
#: Candidates one generation of a population-based search evaluates (cma-es's `popsize`), and
#: the points a Gaussian process fits or EI samples (bayesopt): each is held in memory.
MAX_POPULATION = 100_000
#: Weights of a network whose full Hessian `check derivatives` forms (n_w^2 numbers: at 4000, a few
#: copies of 128 MB, about 0.7 GB in all).
MAX_HESSIAN_WEIGHTS = 4_000
#: Rows `trajectory` records (kept in memory until the CSV is written: about 180 MB at 200,000,
#: twice the thesis's 100,000-step trial).
MAX_TRAJECTORY_STEPS = 200_000

#: Steps of one trial: the compiled trial kernels count them in 64-bit integers (1e15 steps of
#: 0.02 s are 600 years).
MAX_STEPS = 10**15
#: A trial's steps (`--max-steps`, a control suite's `max_steps`).
STEPS = Param("max_steps", None, "steps that make a trial a success", kind=int, low=1, high=MAX_STEPS, optional=True)

#: Hidden nodes of a trained network, on the command line and in task files.
HIDDEN = Param("hidden", 5, "hidden nodes", kind=int, low=1, high=MAX_HIDDEN)

#: The command line's numeric options that no other check covers, declared once (`check_options`).
OPTIONS: Mapping[str, Param] = MappingProxyType({
    p.name: p for p in (
        Param("runs", 1, "seeds run by one command", kind=int, low=1, high=MAX_SEEDS),
        HIDDEN,
        STEPS,
        Param("steps", 1, "trajectory rows", kind=int, low=1, high=MAX_TRAJECTORY_STEPS),
        # finite here; positive (and enough for one evaluation) is the training run's own check
        Param("max_flops", None, "flop budget", optional=True),
    )
})


def check_options(**values: Any) -> None:
    """Check command-line values against `OPTIONS` (`check_options(runs=runs, hidden=hidden)`):
    one line naming the flag, e.g. "bad value 0 for --runs: must be >= 1"."""
    for name, value in values.items():
        OPTIONS[name].check(value, f"--{name.replace('_', '-')}")
