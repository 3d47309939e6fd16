"""Suites of runs read from TOML task files: training runs (the thesis's chapter-3 comparisons)
and control runs (chapters 2, 5 and 6).

A training suite file:

    kind = "training"
    description = "Figure 3.9-3.10: the default network"
    tasks = ["sin", "abs"]                       # task names
    optimizers = ["gdmom", {name = "gdmom", label = "gdmom0.1", params = {alpha = 0.1}}]
    preset = "thesis"                            # optional: an optimizer preset (an item's own `preset` wins)
    seeds = 5                                    # runs per configuration (default 5)
    max_flops = 1e6                              # optional; each task's default otherwise
    max_wall_s = 60                              # optional wall-time budget per run, s
    max_iterations = 1000                        # optional iteration budget per run
    [[network]]                                  # network variants (default: the thesis's default)
    label = "default"
    hidden = 5
    activation = "tanh"
    connectivity = "layered"                     # optional; the task's default otherwise
    [task_params.simpole]                        # optional, per task
    patterns = 270
    [max_flops_by_task]                          # optional budget per task
    simpole = 1e7

A control suite file:

    kind = "control"
    description = "Figure 2.3: ASE/ACE"
    plant = "barto"
    learner = "ase-ace"
    label = "ase-ace"                            # optional; the learner's name (and preset) otherwise
    preset = "thesis"                            # optional: a learner preset, beneath [params]
    seeds = 10
    first_seed = 1000                            # optional: seeds first_seed, first_seed + 1, ... (default 0)
    max_trials = 500
    max_steps = 100000
    start = "barto"                              # optional; the learner's default otherwise
    max_flops = 1e9                              # optional
    max_wall_s = 600                             # optional
    max_samples = 400000                         # optional: the learner's samples over the run
    stop_on_success = false                      # optional: use every trial (default true)
    [params]                                     # learner parameters
    decoder = "mine"
    [plant_params]                               # plant parameters; a matrix-valued one as rows,
    mu_r = 0.0                                   # e.g. lqr's A = [[1.0, 0.02], [0.0, 1.0]]
    [[variant]]                                  # optional: configurations of the suite, each
    label = "blocks of 10"                       # with its own learner, params (merged over
    params = {block = 10}                        # [params]), plant_params (merged over
    seeds = 5                                    # [plant_params]), preset and seeds
    [decoders.mine]                              # optional decoders, edges in appendix D's units
    theta_deg = [-6, -1, 0, 1, 6]
    theta_dot_deg = [-50, 50]
    x_m = [-0.8, 0.8]
    x_dot_m = [-0.5, 0.5]

Every key is declared once below (`TRAINING`, `CONTROL`: its type and range) and a file is checked
against that schema before any job is made: no coercion (`stop_on_success = "no"` and
`hidden = 2.7` are errors, not true and 2), finite numbers, bounded counts (`poleharness.params`'
MAX_* limits), no empty lists; an error is one line naming the file and the key. The parameter
tables' values are checked by the plugin's own parameters, strings as they are (`Verbatim`).
Every configuration expands to plain specs (`TrainSpec` or `RunSpec`), labelled for the summary
and the figures.
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

from poleharness.budget import Budget
from poleharness.engine.setup import RunSpec
from poleharness.engine.train import TrainSpec
from poleharness.errors import HarnessError
from poleharness.params import HIDDEN, MAX_JOBS, MAX_SEEDS, STEPS, Param, verbatim

DEFAULT_SEEDS = 5
#: A task file is a page of settings; anything far larger is not one (and is not read into memory).
MAX_TASK_FILE_BYTES = 1_000_000


def _where(path: str) -> str:
    return f"key {path!r}"


@dataclass(frozen=True)
class Value:
    """A key holding one TOML value: a `Param` gives its type and range."""

    param: Param

    def check(self, value: Any, path: str) -> Any:
        return self.param.check(value, _where(path))


@dataclass(frozen=True)
class Scalar:
    """Any single TOML value (string, number, boolean): a plugin parameter, checked later by the
    plugin's own `Param`."""

    def check(self, value: Any, path: str) -> Any:
        if isinstance(value, (list, dict)):
            raise HarnessError(f"bad value {value!r} for {_where(path)}: expected a string, number or boolean")
        if isinstance(value, float) and not math.isfinite(value):
            raise HarnessError(f"bad value {value!r} for {_where(path)}: must be finite")
        return value


@dataclass(frozen=True)
class ListOf:
    """A non-empty list (`[[table]]` arrays too), every item checked by `item`."""

    item: Any
    doc: str

    def check(self, value: Any, path: str) -> list:
        if not isinstance(value, list):
            raise HarnessError(f"bad value {value!r} for {_where(path)}: expected a list of {self.doc}")
        if not value:
            raise HarnessError(f"{_where(path)} must be a non-empty list of {self.doc}")
        return [self.item.check(v, f"{path}[{i}]") for i, v in enumerate(value)]


@dataclass(frozen=True)
class TableOf:
    """A table with any keys (names), every value checked by `value`."""

    value: Any
    doc: str

    def check(self, value: Any, path: str) -> dict:
        if not isinstance(value, dict):
            raise HarnessError(f"bad value {value!r} for {_where(path)}: expected a table of {self.doc}")
        return {k: self.value.check(v, f"{path}.{k}") for k, v in value.items()}


@dataclass(frozen=True)
class Table:
    """A table with the declared keys only; `required` must be present."""

    keys: Mapping[str, Any]
    required: tuple[str, ...] = ()
    alternative: Any = None  # also accepted in place of the table (e.g. an optimizer's bare name)

    def check(self, value: Any, path: str) -> Any:
        if self.alternative is not None and not isinstance(value, dict):
            try:
                return self.alternative.check(value, path)
            except HarnessError:
                raise HarnessError(f"bad value {value!r} for {_where(path)}: expected a name or a table "
                                   f"with {', '.join(self.keys)}") from None
        if not isinstance(value, dict):
            raise HarnessError(f"bad value {value!r} for {_where(path)}: expected a table")
        unknown = set(value) - set(self.keys)
        if unknown:
            inside = f" in {_where(path)}" if path else ""
            raise HarnessError(f"unknown key(s) {', '.join(sorted(unknown))}{inside}; allowed: "
                               f"{', '.join(sorted(self.keys))}")
        for key in self.required:
            if key not in value:
                raise HarnessError(f"missing {_where(f'{path}.{key}' if path else key)}")
        return {k: self.keys[k].check(v, f"{path}.{k}" if path else k) for k, v in value.items()}


def _text(name: str, doc: str, choices: tuple[str, ...] | None = None) -> Value:
    return Value(Param(name, None, doc, kind=str, choices=choices))


_PRESET = _text("preset", "a preset of the entry's (poleharness.preset), e.g. thesis")
_NAMES = ListOf(_text("name", "a name"), "names")
_PARAMS = TableOf(Scalar(), "parameter values")


@dataclass(frozen=True)
class ScalarOrMatrix:
    """A plant parameter in a task file: a single value (`Scalar`), or a matrix, a non-empty list of
    finite numbers or of non-empty lists of them (e.g. the `lqr` plant's A and B); the plant's own
    `Param` checks its shape."""

    def check(self, value: Any, path: str) -> Any:
        if not isinstance(value, list):
            return Scalar().check(value, path)
        rows = value if value and all(isinstance(r, list) for r in value) else [value]
        for row in rows:
            if not row or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in row):
                raise HarnessError(f"bad value {value!r} for {_where(path)}: expected a number, a list of numbers "
                                   f"or a list of lists of numbers (a matrix's rows)")
            if not all(math.isfinite(v) for v in row):
                raise HarnessError(f"bad value {value!r} for {_where(path)}: must be finite")
        return value


_PLANT_PARAMS = TableOf(ScalarOrMatrix(), "plant parameter values (numbers, strings, booleans or matrices)")
_SEEDS = Value(Param("seeds", DEFAULT_SEEDS, "runs per configuration", kind=int, low=1, high=MAX_SEEDS))
_FLOPS = Value(Param("max_flops", None, "flop budget per run", low=0.0, low_open=True))
_WALL = Value(Param("max_wall_s", None, "wall-time budget per run, s", low=0.0, low_open=True))
_COMMON = {"description": _text("description", "what the suite is"), "seeds": _SEEDS, "max_flops": _FLOPS,
           "max_wall_s": _WALL}
_EDGES = ListOf(Value(Param("edge", None, "a box edge", kind=float)), "numbers")

#: The keys of a training suite file (see the module docstring).
TRAINING = Table({
    "kind": _text("kind", "the suite's kind", ("training",)),
    **_COMMON,
    "tasks": _NAMES,
    "preset": _PRESET,
    "optimizers": ListOf(Table({"name": _text("name", "optimizer"), "label": _text("label", "label"), "params": _PARAMS,
                                "preset": _PRESET},
                               required=("name",), alternative=_text("name", "optimizer")), "optimizers"),
    "max_iterations": Value(Param("max_iterations", None, "iteration budget per run", kind=int, low=1)),
    "network": ListOf(Table({
        "label": _text("label", "the variant's label"),
        "hidden": Value(HIDDEN),
        "activation": _text("activation", "hidden node type"),
        "connectivity": _text("connectivity", "layered or full"),
    }), "network tables"),
    "task_params": TableOf(_PARAMS, "tables of task parameters"),
    "max_flops_by_task": TableOf(_FLOPS, "flop budgets"),
}, required=("tasks", "optimizers"))

#: The keys of a control suite file (see the module docstring).
CONTROL = Table({
    "kind": _text("kind", "the suite's kind", ("control",)),
    **_COMMON,
    "plant": _text("plant", "plant name"),
    "learner": _text("learner", "learner name"),
    "label": _text("label", "the learner's label"),
    "preset": _PRESET,
    "first_seed": Value(Param("first_seed", 0, "the first seed (seeds run from it up)", kind=int, low=0)),
    "max_trials": Value(Param("max_trials", 500, "trials per run", kind=int, low=1)),
    "max_steps": Value(STEPS),
    "max_samples": Value(Param("max_samples", None, "the learner's samples over the whole run", kind=int, low=1)),
    "start": _text("start", "start state"),
    "params": _PARAMS,
    "plant_params": _PLANT_PARAMS,
    "decoders": TableOf(Table({unit: _EDGES for unit in ("theta_deg", "theta_dot_deg", "x_m", "x_dot_m")},
                              required=("theta_deg", "theta_dot_deg", "x_m", "x_dot_m")), "decoder tables"),
    "stop_on_success": Value(Param("stop_on_success", True, "stop at the first success", kind=bool)),
    "variant": ListOf(Table({"label": _text("label", "the variant's label"),
                             "learner": _text("learner", "learner name"),
                             "params": _PARAMS, "plant_params": _PLANT_PARAMS, "preset": _PRESET,
                             "seeds": _SEEDS}), "variant tables"),
}, required=("plant",))

#: Budgets a training suite may set that this version's TrainSpec may not have yet.
_TRAIN_SPEC_FIELDS = {f.name for f in fields(TrainSpec)}


@dataclass(frozen=True)
class Job:
    """One run of a suite: its spec and the labels it is summarised under: the network variant
    ('default' for control) and `entry_label`, the label of its optimizer (training) or learner
    (control)."""

    suite: str
    variant: str
    entry_label: str
    spec: TrainSpec | RunSpec


def _label(name: str, preset: str | None) -> str:
    """An entry's label in summaries when the file gives none: its name, and its preset if any."""
    return name if preset is None else f"{name} ({preset} preset)"


def _optimizer(table: dict[str, Any], preset: str | None) -> tuple[str, str, dict[str, Any], str | None]:
    """An `optimizers` item as (name, label, params, preset), the file's preset beneath its own."""
    preset = table.get("preset", preset)
    return table["name"], table.get("label", _label(table["name"], preset)), verbatim(table.get("params", {})), preset


def _fail(path: Path, message: str) -> HarnessError:
    return HarnessError(f"{path}: {message}")


def _count(path: Path, jobs: int, what: str) -> None:
    if jobs > MAX_JOBS:
        raise _fail(path, f"{jobs:,} runs ({what}) exceed the limit of {MAX_JOBS:,} runs per suite file")


def load(path: Path, seeds_override: int | None = None) -> list[Job]:
    """The jobs of one suite file (with `seeds_override` seeds if given); a malformed file is a
    one-line error naming it (and the key)."""
    if seeds_override is not None:
        _SEEDS.param.check(seeds_override, "--seeds")
    try:
        if path.stat().st_size > MAX_TASK_FILE_BYTES:
            raise _fail(path, f"larger than the limit of {MAX_TASK_FILE_BYTES:,} bytes for a task file")
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError) as exc:
        raise _fail(path, f"cannot read: {exc}") from None
    except tomllib.TOMLDecodeError as exc:
        raise _fail(path, f"not valid TOML: {exc}") from None
    kind = data.get("kind")
    schema = {"training": TRAINING, "control": CONTROL}.get(kind) if isinstance(kind, str) else None
    if schema is None:
        raise _fail(path, f"kind must be \"training\" or \"control\", got {kind!r}")
    try:
        data = schema.check(data, "")
    except HarnessError as exc:
        raise _fail(path, str(exc)) from None
    if data["kind"] == "control":
        return _control(path, data, seeds_override)
    return _training(path, data, seeds_override)


def _training(path: Path, data: dict[str, Any], seeds_override: int | None) -> list[Job]:
    tasks, networks = data["tasks"], data.get("network", [{"label": "default"}])
    optimizers = [_optimizer({"name": o} if isinstance(o, str) else o, data.get("preset")) for o in data["optimizers"]]
    labels = [label for _, label, _, _ in optimizers]
    if len(set(labels)) != len(labels):
        raise _fail(path, f"optimizer labels repeat: {labels}")
    seeds = seeds_override if seeds_override is not None else data.get("seeds", DEFAULT_SEEDS)
    _count(path, len(networks) * len(tasks) * len(optimizers) * seeds, "networks x tasks x optimizers x seeds")
    extra = {}
    for key in ("max_wall_s", "max_iterations"):
        if key in data:
            if key not in _TRAIN_SPEC_FIELDS:
                raise _fail(path, f"key {key!r}: this version's training runs have no such budget")
            extra[key] = data[key]
    task_params, by_task = data.get("task_params", {}), data.get("max_flops_by_task", {})
    jobs = []
    for net in networks:
        variant = net.get("label", "default")
        for task in tasks:
            budget = by_task.get(task, data.get("max_flops"))
            for name, label, params, preset in optimizers:
                for seed in range(seeds):
                    spec = TrainSpec(
                        task=task, optimizer=name, seed=seed, hidden=net.get("hidden", 5),
                        activation=net.get("activation", "tanh"), connectivity=net.get("connectivity"),
                        max_flops=budget, task_params=verbatim(task_params.get(task, {})), optimizer_params=params,
                        preset=preset, **extra,
                    )
                    jobs.append(Job(path.stem, variant, label, spec))
    return jobs


def _control(path: Path, data: dict[str, Any], seeds_override: int | None) -> list[Job]:
    budget = Budget(data.get("max_trials", 500), data.get("max_steps", 100_000), data.get("max_flops"),
                    data.get("max_wall_s"), data.get("max_samples"))
    variants = data.get("variant", [{}])
    counts = [seeds_override if seeds_override is not None else v.get("seeds", data.get("seeds", DEFAULT_SEEDS))
              for v in variants]
    _count(path, sum(counts), "variants x seeds")
    first = data.get("first_seed", 0)
    jobs = []
    for variant, seeds in zip(variants, counts, strict=True):
        learner = variant.get("learner", data.get("learner"))
        if learner is None:
            raise _fail(path, "missing key 'learner' (at the top, or in every [[variant]])")
        params = verbatim({**data.get("params", {}), **variant.get("params", {})})
        preset = variant.get("preset", data.get("preset"))
        label = variant.get("label", data.get("label", _label(learner, preset)))
        jobs += [
            Job(path.stem, "default", label, RunSpec(
                plant=data["plant"], learner=learner, budget=budget, seed=seed, start=data.get("start"),
                plant_params=verbatim({**data.get("plant_params", {}), **variant.get("plant_params", {})}),
                learner_params=params,
                decoders={k: dict(v) for k, v in data.get("decoders", {}).items()},
                stop_on_success=data.get("stop_on_success", True), preset=preset,
            ))
            for seed in range(first, first + seeds)
        ]
    return jobs


def discover(target: Path) -> list[Path]:
    """The suite files named: one file, or every *.toml below a folder (sorted)."""
    if target.is_dir():
        files = sorted(target.rglob("*.toml"))
        if not files:
            raise HarnessError(f"no task files (*.toml) in {target}")
        return files
    if not target.exists():
        raise HarnessError(f"no such task file or folder: {target}")
    return [target]
