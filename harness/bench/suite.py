"""Suites of runs read from TOML suite files: training runs (the thesis's chapter-3 comparisons)
and control runs (chapters 2, 5 and 6).

Every key of both kinds is declared once below (`TRAINING`, `CONTROL`): how its value is checked
(its type and range), what it means, its default and an example, a `Key` each; docs/suites.md
lists them, rendered from these declarations (`poleharness.bench.suite_reference`), and the
defaults the loader applies are the declared ones. A file is checked against that schema before
any job is made: no coercion (`stop_on_success = "no"` and `hidden = 2.7` are errors, not true and
2), finite numbers, bounded counts (`poleharness.params`' MAX_* limits), no empty lists; an error
is one line naming the file and the key. The parameter tables' values are checked by the plugin's
own parameters, strings as they are (`Verbatim`). Every configuration expands to plain specs
(`TrainSpec` or `RunSpec`), labelled for the summary and the figures.
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, fields, replace
from pathlib import Path
from typing import Any

from poleharness.budget import Budget
from poleharness.engine.setup import RunSpec
from poleharness.engine.train import TrainSpec
from poleharness.errors import HarnessError
from poleharness.params import HIDDEN, MAX_JOBS, MAX_SEEDS, STEPS, Param, verbatim

DEFAULT_SEEDS = 5
#: A suite file is a page of settings; anything far larger is not one (and is not read into memory).
MAX_TASK_FILE_BYTES = 1_000_000


def _where(path: str) -> str:
    return f"key {path!r}"


_TYPE_WORDS = {float: "number", int: "integer", bool: "boolean", str: "string"}


def toml_literal(value: Any) -> str:
    """`value` as TOML writes it (`true`, `"tanh"`, `100000`): how docs/suites.md shows defaults."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return f'"{value}"'
    return str(value)


@dataclass(frozen=True)
class Value:
    """A key holding one TOML value: a `Param` gives its type and range."""

    param: Param

    def check(self, value: Any, path: str) -> Any:
        return self.param.check(value, _where(path))

    def accepts(self) -> str:
        p = self.param
        if p.choices is not None:
            return " or ".join(toml_literal(c) for c in p.choices)
        bounds = [f"{'>' if p.low_open else '>='} {p.low:g}" if p.low is not None else "",
                  f"{'<' if p.high_open else '<='} {p.high:g}" if p.high is not None else ""]
        return ", ".join([_TYPE_WORDS[p.kind], *filter(None, bounds)])

    nested = None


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

    def accepts(self) -> str:
        return f"non-empty list of {self.doc}"

    @property
    def nested(self) -> tuple[str, Table] | None:
        """The table every item is, and how a key inside it is written after the list's name."""
        return ("[].", self.item) if isinstance(self.item, Table) else None


@dataclass(frozen=True)
class TableOf:
    """A table with any keys (names), every value checked by `value`."""

    value: Any
    doc: str

    def check(self, value: Any, path: str) -> dict:
        if not isinstance(value, dict):
            raise HarnessError(f"bad value {value!r} for {_where(path)}: expected a table of {self.doc}")
        return {k: self.value.check(v, f"{path}.{k}") for k, v in value.items()}

    def accepts(self) -> str:
        return f"table of {self.doc}"

    @property
    def nested(self) -> tuple[str, Table] | None:
        """The table every value is, and how a key inside it is written after the table's name."""
        return (".NAME.", self.value) if isinstance(self.value, Table) else None


@dataclass(frozen=True)
class Table:
    """A table with the declared keys only (each a `Key`); `required` must be present."""

    keys: Mapping[str, Key]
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


@dataclass(frozen=True)
class ScalarOrMatrix:
    """A plant parameter in a suite file: a single value (`Scalar`), or a matrix, a non-empty list of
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


@dataclass(frozen=True)
class Key:
    """One key of a suite file, as docs/suites.md lists it: `value` checks it (`Value`, `ListOf`,
    ...), `doc` says what it means, `example` is TOML that sets it (top-level lines; each example
    loads and plans in a test), and `default` says what holds when it is absent — None for a
    `Value` whose `Param` default the loader applies (`default_of`)."""

    value: Any
    doc: str
    example: tuple[str, ...]
    default: str | None = None

    def __post_init__(self) -> None:
        if self.default is None and getattr(getattr(self.value, "param", None), "default", None) is None:
            raise ValueError(f"key declared without a default: {self.doc!r}")

    def check(self, value: Any, path: str) -> Any:
        return self.value.check(value, path)

    @property
    def nested(self) -> tuple[str, Table] | None:
        return self.value.nested

    @property
    def default_text(self) -> str:
        """The default as docs/suites.md states it."""
        if self.default is not None:
            return self.default
        return toml_literal(self.value.param.default)


def default_of(key: Key) -> Any:
    """The value the loader uses for a key that is absent: its declared `Param`'s default."""
    return key.value.param.default


def _text(name: str, doc: str, choices: tuple[str, ...] | None = None) -> Value:
    return Value(Param(name, None, doc, kind=str, choices=choices))


_PRESET = _text("preset", "a preset of the entry's (poleharness.preset), e.g. thesis")
_NAMES = ListOf(_text("name", "a name"), "names")
_PARAMS = TableOf(Scalar(), "parameter values")
_PLANT_PARAMS = TableOf(ScalarOrMatrix(), "plant parameter values (numbers, strings, booleans or matrices)")
_SEEDS = Value(Param("seeds", DEFAULT_SEEDS, "runs per configuration", kind=int, low=1, high=MAX_SEEDS))
_FLOPS = Value(Param("max_flops", None, "flop budget per run", low=0.0, low_open=True))
_WALL = Value(Param("max_wall_s", None, "wall-time budget per run, s", low=0.0, low_open=True))
_EDGES = ListOf(Value(Param("edge", None, "a box edge", kind=float)), "numbers")


_HELD_OUT = Key(Value(Param("held_out_first_seed", None, "the first seed of the held-out range", kind=int, low=0)),
                "a second, disjoint seed range: every configuration also runs as many seeds from here "
                "(REPRODUCTION.md's held-out confirmation)", ("held_out_first_seed = 5000",), "none")


def _common(kind: str, description: str, seeds: str, flops: str) -> dict[str, Key]:
    """The keys both kinds of suite file have: `seeds` says which seeds run, `flops` the flop
    budget without `max_flops`."""
    return {
        "kind": Key(_text("kind", "the suite's kind", (kind,)), "what the file holds; read first",
                    (f'kind = "{kind}"',), "required"),
        "description": Key(_text("description", "what the suite is"),
                           "what the suite is, for its readers (runs and summaries do not use it)",
                           (f'description = "{description}"',), "none"),
        "seeds": Key(_SEEDS, f"runs per configuration, {seeds}; `bench --seeds N` overrides it", ("seeds = 10",)),
        "max_flops": Key(_FLOPS, "flop budget per run (work stops before it would be exceeded)", ("max_flops = 1e6",),
                         flops),
        "max_wall_s": Key(_WALL, "wall-time budget per run, s", ("max_wall_s = 600",), "none"),
        "held_out_first_seed": _HELD_OUT,
    }


_LABEL_DEFAULT = "the entry's name, and \"(P preset)\" with a preset P"
_NETWORK_LABEL = Key(Value(Param("label", "default", "the variant's label", kind=str)),
                     "the network's label in summaries and figures", ('network = [{label = "small", hidden = 2}]',))
_HIDDEN = Key(Value(HIDDEN), "hidden nodes", ("network = [{hidden = 8}]",))
_ACTIVATION = Key(Value(Param("activation", "tanh", "hidden node type", kind=str)),
                  "hidden node type: tanh or logsig (log-sigmoid)", ('network = [{activation = "logsig"}]',))

#: The keys of a training suite file (docs/suites.md).
TRAINING = Table({
    **_common("training", "Figures 3.9-3.10: the default network", "seeds 0, 1, ...", "each task's own"),
    "tasks": Key(_NAMES, "training tasks (`poleharness list tasks`), each run with every optimizer and network",
                 ('tasks = ["sin", "xor"]',), "required"),
    "optimizers": Key(ListOf(Table({
        "name": Key(_text("name", "optimizer"), "the optimizer (`poleharness list optimizers`)",
                    ('optimizers = [{name = "rprop"}]',), "required"),
        "label": Key(_text("label", "label"), "its label in summaries and figures; labels must differ",
                     ('optimizers = [{name = "gdmom", label = "momentum"}]',), _LABEL_DEFAULT),
        "params": Key(_PARAMS, "its parameters (`poleharness show optimizer NAME`), over its preset's",
                      ('optimizers = [{name = "gdmom", params = {alpha = 0.1}}]',), "none: its defaults"),
        "preset": Key(_PRESET, "its preset", ('optimizers = [{name = "scg", preset = "thesis"}]',),
                      "the file's `preset`"),
    }, required=("name",), alternative=_text("name", "optimizer")), "optimizers"),
        "the optimizers: each a name, or a table with the keys below", (
            'optimizers = ["scg", {name = "gdmom", label = "gdmom0.1", params = {alpha = 0.1}}]',), "required"),
    "preset": Key(_PRESET, "a preset of every optimizer (an item's own `preset` wins)", ('preset = "thesis"',),
                  "none"),
    "max_iterations": Key(Value(Param("max_iterations", None, "iteration budget per run", kind=int, low=1)),
                          "iteration budget per run", ("max_iterations = 1000",), "none"),
    "network": Key(ListOf(Table({
        "label": _NETWORK_LABEL,
        "hidden": _HIDDEN,
        "activation": _ACTIVATION,
        "connectivity": Key(_text("connectivity", "layered or full"), "layered or full (every node to every later one)",
                            ('network = [{connectivity = "full"}]',), "the task's own"),
    }), "network tables"), "network variants, each run on every task with every optimizer",
        ('network = [{label = "default"}, {label = "hidden2", hidden = 2}]',),
        "one: the thesis's default network (label \"default\", 5 tanh hidden nodes)"),
    "task_params": Key(TableOf(_PARAMS, "tables of task parameters"),
                       "parameters per task of `tasks` (`poleharness show task NAME`)",
                       ('tasks = ["simpole"]', "task_params = {simpole = {patterns = 100}}"), "none: their defaults"),
    "max_flops_by_task": Key(TableOf(_FLOPS, "flop budgets"), "flop budget per task, over `max_flops`",
                             ("max_flops_by_task = {sin = 2e5}",), "none"),
}, required=("tasks", "optimizers"))

_FIRST_SEED = Key(Value(Param("first_seed", 0, "the first seed (seeds run from it up)", kind=int, low=0)),
                  "the first seed: seeds first_seed, first_seed + 1, ...", ("first_seed = 2000",))
_MAX_TRIALS = Key(Value(Param("max_trials", 500, "trials per run", kind=int, low=1)), "trials per run",
                  ("max_trials = 5000",))
_MAX_STEPS = Key(Value(replace(STEPS, default=100_000)),
                 "steps a trial lasts to succeed (a goal plant's: to time out); not the learner's own default",
                 ("max_steps = 90000",))
_STOP = Key(Value(Param("stop_on_success", True, "stop at the first success", kind=bool)),
            "stop a run at its first success; false uses every trial (figure 6.4)", ("stop_on_success = false",))
_CONTROL_PARAMS = Key(_PARAMS, "learner parameters (`poleharness show learner NAME`), over the preset's",
                      ("params = {k_theta = -19.0, bang = 10.0}",), "none: the learner's defaults")
_CONTROL_PLANT_PARAMS = Key(_PLANT_PARAMS, "plant parameters (`poleharness show plant NAME`); a matrix as its rows",
                            ('plant_params = {mu_r = 0.0, friction = "florian"}',), "none: the plant's defaults")
_DECODER_EXAMPLE = ("decoders = {mine = {theta_deg = [-6, -1, 0, 1, 6], theta_dot_deg = [-50, 50], "
                    "x_m = [-0.8, 0.8], x_dot_m = [-0.5, 0.5]}}",)
_EDGES_DOC = "box edges of {}, strictly increasing (appendix D's units)"

#: The keys of a control suite file (docs/suites.md).
CONTROL = Table({
    **_common("control", "Figure 2.3: ASE/ACE", "from `first_seed` up", "none"),
    "plant": Key(_text("plant", "plant name"), "the plant (`poleharness list plants`; `gym:ID` too)",
                 ('plant = "geva"',), "required"),
    "learner": Key(_text("learner", "learner name"), "the learner (`poleharness list learners`)",
                   ('learner = "ase-ace"',), "required, unless every `variant` names one"),
    "label": Key(_text("label", "the learner's label"), "the learner's label in summaries and figures",
                 ('label = "ASE/ACE"',), _LABEL_DEFAULT),
    "preset": Key(_PRESET, "a learner preset, beneath `params`", ('preset = "thesis"',), "none"),
    "first_seed": _FIRST_SEED,
    "max_trials": _MAX_TRIALS,
    "max_steps": _MAX_STEPS,
    "max_samples": Key(Value(Param("max_samples", None, "the learner's samples over the whole run", kind=int,
                                   low=1)), "the learner's samples (steps) over the whole run",
                       ("max_samples = 400000",), "none"),
    "start": Key(_text("start", "start state"), "the start state (`poleharness show plant NAME`)",
                 ('start = "perturbed-barto"',), "the learner's default start, or the plant's when it lacks that"),
    "params": _CONTROL_PARAMS,
    "plant_params": _CONTROL_PLANT_PARAMS,
    "decoders": Key(TableOf(Table({
        unit: Key(_EDGES, _EDGES_DOC.format(what), _DECODER_EXAMPLE, "required")
        for unit, what in (("theta_deg", "theta, degrees"), ("theta_dot_deg", "theta_dot, degrees/s"),
                           ("x_m", "x, m"), ("x_dot_m", "x_dot, m/s"))
    }, required=("theta_deg", "theta_dot_deg", "x_m", "x_dot_m")), "decoder tables"),
        "boxes decoders defined here by name, for `params = {decoder = \"NAME\"}`", _DECODER_EXAMPLE, "none"),
    "stop_on_success": _STOP,
    "variant": Key(ListOf(Table({
        "label": Key(_text("label", "the variant's label"), "the variant's label in summaries and figures",
                     ('variant = [{label = "gain -25", params = {k_theta = -25.0}}]',),
                     "the file's `label`, else as there"),
        "learner": Key(_text("learner", "learner name"), "the variant's learner",
                       ('variant = [{learner = "ase-ace"}]',), "the file's `learner`"),
        "params": Key(_PARAMS, "learner parameters, merged over the file's `params`",
                      ("variant = [{params = {bang = 10.0}}]",), "the file's `params`"),
        "plant_params": Key(_PLANT_PARAMS, "plant parameters, merged over the file's `plant_params`",
                            ("variant = [{plant_params = {mu_p = 0.0}}]",), "the file's `plant_params`"),
        "preset": Key(_PRESET, "the variant's learner preset", ('variant = [{preset = "thesis"}]',),
                      "the file's `preset`"),
        "seeds": Key(_SEEDS, "the variant's runs", ("variant = [{seeds = 3}]",), "the file's `seeds`"),
    }), "variant tables"), "configurations of the suite, each run with its own seeds",
        ('variant = [{label = "table B.4"}, {label = "bang-bang", params = {bang = 10.0}, seeds = 3}]',),
        "one: the file's own settings"),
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


def _seeds(path: Path, data: dict[str, Any], first: int, count: int) -> list[int]:
    """The seeds a configuration runs: `count` from `first`, and as many from the held-out range's
    first seed when the file gives one (the two ranges may not overlap)."""
    seeds = list(range(first, first + count))
    held_out = data.get("held_out_first_seed")
    if held_out is None:
        return seeds
    if held_out < first + count and first < held_out + count:
        raise _fail(path, f"the held-out seeds {held_out}..{held_out + count - 1} overlap the seeds "
                          f"{first}..{first + count - 1}")
    return seeds + list(range(held_out, held_out + count))


def load(path: Path, seeds_override: int | None = None) -> list[Job]:
    """The jobs of one suite file (with `seeds_override` seeds if given); a malformed file is a
    one-line error naming it (and the key)."""
    if seeds_override is not None:
        _SEEDS.param.check(seeds_override, "--seeds")
    try:
        if path.stat().st_size > MAX_TASK_FILE_BYTES:
            raise _fail(path, f"larger than the limit of {MAX_TASK_FILE_BYTES:,} bytes for a suite file")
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
    tasks, networks = data["tasks"], data.get("network", [{}])
    optimizers = [_optimizer({"name": o} if isinstance(o, str) else o, data.get("preset")) for o in data["optimizers"]]
    labels = [label for _, label, _, _ in optimizers]
    if len(set(labels)) != len(labels):
        raise _fail(path, f"optimizer labels repeat: {labels}")
    seeds = seeds_override if seeds_override is not None else data.get("seeds", DEFAULT_SEEDS)
    seed_list = _seeds(path, data, 0, seeds)
    _count(path, len(networks) * len(tasks) * len(optimizers) * len(seed_list), "networks x tasks x optimizers x seeds")
    extra = {}
    for key in ("max_wall_s", "max_iterations"):
        if key in data:
            if key not in _TRAIN_SPEC_FIELDS:
                raise _fail(path, f"key {key!r}: this version's training runs have no such budget")
            extra[key] = data[key]
    task_params, by_task = data.get("task_params", {}), data.get("max_flops_by_task", {})
    jobs = []
    for net in networks:
        variant = net.get("label", default_of(_NETWORK_LABEL))
        for task in tasks:
            budget = by_task.get(task, data.get("max_flops"))
            for name, label, params, preset in optimizers:
                for seed in seed_list:
                    spec = TrainSpec(
                        task=task, optimizer=name, seed=seed, hidden=net.get("hidden", default_of(_HIDDEN)),
                        activation=net.get("activation", default_of(_ACTIVATION)), connectivity=net.get("connectivity"),
                        max_flops=budget, task_params=verbatim(task_params.get(task, {})), optimizer_params=params,
                        preset=preset, **extra,
                    )
                    jobs.append(Job(path.stem, variant, label, spec))
    return jobs


def _control(path: Path, data: dict[str, Any], seeds_override: int | None) -> list[Job]:
    budget = Budget(data.get("max_trials", default_of(_MAX_TRIALS)), data.get("max_steps", default_of(_MAX_STEPS)),
                    data.get("max_flops"),
                    data.get("max_wall_s"), data.get("max_samples"))
    variants = data.get("variant", [{}])
    counts = [seeds_override if seeds_override is not None else v.get("seeds", data.get("seeds", DEFAULT_SEEDS))
              for v in variants]
    first = data.get("first_seed", default_of(_FIRST_SEED))
    seed_lists = [_seeds(path, data, first, count) for count in counts]
    _count(path, sum(map(len, seed_lists)), "variants x seeds")
    jobs = []
    for variant, seeds in zip(variants, seed_lists, strict=True):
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
                stop_on_success=data.get("stop_on_success", default_of(_STOP)), preset=preset,
            ))
            for seed in seeds
        ]
    return jobs


def discover(target: Path) -> list[Path]:
    """The suite files named: one file, or every *.toml below a folder (sorted)."""
    if target.is_dir():
        files = sorted(target.rglob("*.toml"))
        if not files:
            raise HarnessError(f"no suite files (*.toml) in {target}")
        return files
    if not target.exists():
        raise HarnessError(f"no such suite file or folder: {target}")
    return [target]
