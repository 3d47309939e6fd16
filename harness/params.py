"""Typed, validated parameters of plants and learners, and parsing of `NAME=VALUE` arguments."""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any

from poleharness.errors import HarnessError, unknown_name

_KIND_WORDS = {float: "a number", int: "an integer", bool: "true or false", str: "a string"}


@dataclass(frozen=True)
class Param:
    """One parameter: its default (often a thesis value), meaning, type and allowed range.

    `low`/`high` bound the value (inclusive unless `low_open`/`high_open`); `choices` lists the
    allowed strings; `optional` lets the value be None (e.g. a quantity derived unless given).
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
        where = f"parameter {self.name!r} of {owner}"
        if value is None and self.optional:
            return None
        if self.kind is float and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        if not isinstance(value, self.kind) or (self.kind is not bool and isinstance(value, bool)):
            raise HarnessError(f"bad value {value!r} for {where}: expected {_KIND_WORDS[self.kind]}")
        if self.kind in (float, int):
            if not math.isfinite(value):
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
        return value


def resolve(
    specs: Sequence[Param], overrides: Mapping[str, Any], owner: str
) -> Mapping[str, Any]:
    """Defaults overridden by `overrides` (strings are parsed), as a read-only mapping.

    Unknown names are rejected with the close matches, so a typo never silently does nothing.
    """
    by_name = {p.name: p for p in specs}
    values = {p.name: p.default for p in specs}
    for name, raw in overrides.items():
        if name not in by_name:
            raise unknown_name(f"parameter of {owner}", name, by_name)
        spec = by_name[name]
        values[name] = spec.parse(raw, owner) if isinstance(raw, str) else spec.validate(raw, owner)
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
