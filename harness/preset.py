"""Presets: named sets of parameter values an entry declares, applied beneath the user's own.

`--preset thesis` (`run`, `train`) and `preset = "thesis"` (task files) select the settings that
follow the thesis's text wherever it is explicit and the harness's default differs — the
predictor without weight decay (section 6.3.5), ASE/ACE resetting only the ASE traces (section
2.3.4), the annealed simplex counting its blocks in simplex iterations (figure 6.6). The thesis's
known slips (DESIGN.md: the pole mass, mu_p in eq B.23, the printed optimizer equations) stay
corrected in every preset. An entry declares its presets as a class attribute,
`presets = {"thesis": {"weight_decay": 0.0}}`; one whose defaults already follow the thesis
declares `{"thesis": {}}`, so that asking for it is not an error. Values the user gives
(`--param`, a task file's `params`) override the preset's.
"""

from __future__ import annotations

from collections.abc import Mapping
from types import MappingProxyType
from typing import Any

from poleharness.errors import HarnessError, close_matches
from poleharness.params import Param, verbatim

#: The preset every entry of the thesis's may declare (others may declare their own names).
THESIS = "thesis"
#: The `presets` of an entry whose defaults already follow the thesis wherever its text is explicit.
FOLLOWS_THESIS: Mapping[str, Mapping[str, Any]] = MappingProxyType({THESIS: MappingProxyType({})})


def declared(cls: Any) -> Mapping[str, Mapping[str, Any]]:
    """The presets an entry class declares (none when it has no `presets`)."""
    return getattr(cls, "presets", None) or {}


def problems(cls: Any, params: tuple[Param, ...], where: str) -> list[str]:
    """What is wrong with an entry's `presets` declaration (registration's check): each must be a
    name -> {parameter: value} table naming the entry's own parameters with valid values."""
    presets = getattr(cls, "presets", None)
    if presets is None:
        return []
    if not isinstance(presets, Mapping):
        return [f"has 'presets' that is not a mapping of names to parameter tables (got {type(presets).__name__})"]
    by_name = {p.name: p for p in params}
    found = []
    for name, values in presets.items():
        if not isinstance(name, str) or not name.isidentifier():
            found.append(f"has a preset with a bad name {name!r} (a word, e.g. 'thesis')")
        elif not isinstance(values, Mapping):
            found.append(f"has preset {name!r} that is not a table of parameter values")
        else:
            for key, value in values.items():
                if key not in by_name:
                    found.append(f"has preset {name!r} setting {key!r}, which is not one of its parameters")
                    continue
                try:
                    by_name[key].validate(value, f"{where} (preset {name!r})")
                except HarnessError as exc:
                    found.append(f"has an invalid preset value: {exc}")
    return found


def values(cls: Any, preset: str | None, kind: str) -> dict[str, Any]:
    """The parameter values preset `preset` gives entry `cls` (a `kind`, e.g. "learner"), as
    task-file values (strings taken as they are); {} for no preset. An entry without that preset
    is the user's error, one line naming what it has."""
    if preset is None:
        return {}
    presets = declared(cls)
    if preset not in presets:
        has = f"its presets: {', '.join(sorted(presets))}" if presets else "it has none"
        raise HarnessError(f"{kind} {cls.name!r} has no preset {preset!r}{close_matches(preset, presets)}; {has}")
    return verbatim(presets[preset])


def apply(cls: Any, preset: str | None, overrides: Mapping[str, Any], kind: str) -> dict[str, Any]:
    """`overrides` on top of preset `preset`'s values for `cls` (see `values`)."""
    return {**values(cls, preset, kind), **overrides}
