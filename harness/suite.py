"""Suites of runs read from TOML task files: training runs (the thesis's chapter-3 comparisons)
and control runs (chapters 2, 5 and 6).

A training suite file:

    kind = "training"
    description = "Figure 3.9-3.10: the default network"
    tasks = ["sin", "abs"]                       # task names
    optimizers = ["gdmom", {name = "gdmom", label = "gdmom0.1", params = {alpha = 0.1}}]
    seeds = 5                                    # runs per configuration (default 5)
    max_flops = 1e6                              # optional; each task's default otherwise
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
    label = "ase-ace"                            # optional; the learner's name otherwise
    seeds = 10
    max_trials = 500
    max_steps = 100000
    start = "barto"                              # optional; the learner's default otherwise
    max_flops = 1e9                              # optional
    max_wall_s = 600                             # optional
    stop_on_success = false                      # optional: use every trial (default true)
    [params]                                     # learner parameters
    decoder = "mine"
    [plant_params]
    mu_r = 0.0
    [[variant]]                                  # optional: configurations of the suite, each
    label = "blocks of 10"                       # with its own learner, params (merged over
    params = {block = 10}                        # [params]) and seeds
    seeds = 5
    [decoders.mine]                              # optional decoders, edges in appendix D's units
    theta_deg = [-6, -1, 0, 1, 6]
    theta_dot_deg = [-50, 50]
    x_m = [-0.8, 0.8]
    x_dot_m = [-0.5, 0.5]

Every configuration expands to plain specs (`TrainSpec` or `RunSpec`), labelled for the summary
and the figures.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from poleharness.budget import Budget
from poleharness.errors import HarnessError
from poleharness.run import RunSpec
from poleharness.train import TrainSpec

SUITE_KEYS = {"kind", "description", "tasks", "optimizers", "seeds", "max_flops", "network",
              "task_params", "max_flops_by_task"}
CONTROL_KEYS = {"kind", "description", "plant", "learner", "label", "seeds", "max_trials", "max_steps", "start",
                "max_flops", "max_wall_s", "params", "plant_params", "decoders", "stop_on_success", "variant"}
VARIANT_KEYS = {"label", "learner", "params", "seeds"}
NETWORK_KEYS = {"label", "hidden", "activation", "connectivity"}
DEFAULT_SEEDS = 5


@dataclass(frozen=True)
class Job:
    """One run of a suite: its spec and the labels it is summarised under (for training, the
    network variant and the optimizer's label; for control, 'default' and the learner's label)."""

    suite: str
    variant: str
    optimizer_label: str
    spec: TrainSpec | RunSpec


def _fail(path: Path, message: str) -> HarnessError:
    return HarnessError(f"{path}: {message}")


def _optimizers(path: Path, items: Any) -> list[tuple[str, str, dict]]:
    if not isinstance(items, list) or not items:
        raise _fail(path, "'optimizers' must be a non-empty list")
    out = []
    for item in items:
        if isinstance(item, str):
            out.append((item, item, {}))
        elif isinstance(item, dict) and isinstance(item.get("name"), str) and set(item) <= {"name", "label", "params"}:
            out.append((item["name"], str(item.get("label", item["name"])), dict(item.get("params", {}))))
        else:
            raise _fail(path, f"an optimizer must be a name or a table with name, label, params; got {item!r}")
    labels = [label for _, label, _ in out]
    if len(set(labels)) != len(labels):
        raise _fail(path, f"optimizer labels repeat: {labels}")
    return out


def load(path: Path, seeds_override: int | None = None) -> list[Job]:
    """The jobs of one suite file (with `seeds_override` seeds if given); a malformed file is a
    one-line error naming it."""
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError) as exc:
        raise _fail(path, f"cannot read: {exc}") from None
    except tomllib.TOMLDecodeError as exc:
        raise _fail(path, f"not valid TOML: {exc}") from None
    if data.get("kind") == "control":
        return _control(path, data, seeds_override)
    if data.get("kind") != "training":
        raise _fail(path, f"kind must be \"training\" or \"control\", got {data.get('kind')!r}")
    unknown = set(data) - SUITE_KEYS
    if unknown:
        raise _fail(path, f"unknown key(s) {', '.join(sorted(unknown))}; allowed: {', '.join(sorted(SUITE_KEYS))}")
    tasks = data.get("tasks")
    if not isinstance(tasks, list) or not tasks or not all(isinstance(t, str) for t in tasks):
        raise _fail(path, "'tasks' must be a non-empty list of task names")
    seeds = seeds_override if seeds_override is not None else data.get("seeds", DEFAULT_SEEDS)
    if isinstance(seeds, bool) or not isinstance(seeds, int) or seeds < 1:
        raise _fail(path, f"'seeds' must be a positive integer, got {seeds!r}")
    networks = data.get("network", [{"label": "default"}])
    if not isinstance(networks, list) or not all(isinstance(n, dict) and set(n) <= NETWORK_KEYS for n in networks):
        raise _fail(path, f"each [[network]] may set only {', '.join(sorted(NETWORK_KEYS))}")
    task_params = data.get("task_params", {})
    by_task = data.get("max_flops_by_task", {})
    jobs = []
    for net in networks:
        variant = str(net.get("label", "default"))
        for task in tasks:
            budget = by_task.get(task, data.get("max_flops"))
            for name, label, params in _optimizers(path, data.get("optimizers")):
                for seed in range(seeds):
                    spec = TrainSpec(
                        task=task, optimizer=name, seed=seed, hidden=int(net.get("hidden", 5)),
                        activation=str(net.get("activation", "tanh")), connectivity=net.get("connectivity"),
                        max_flops=budget, task_params=dict(task_params.get(task, {})), optimizer_params=params,
                    )
                    jobs.append(Job(path.stem, variant, label, spec))
    return jobs


def _control(path: Path, data: dict[str, Any], seeds_override: int | None) -> list[Job]:
    unknown = set(data) - CONTROL_KEYS
    if unknown:
        raise _fail(path, f"unknown key(s) {', '.join(sorted(unknown))}; allowed: {', '.join(sorted(CONTROL_KEYS))}")
    for key in ("params", "plant_params", "decoders"):
        if not isinstance(data.get(key, {}), dict):
            raise _fail(path, f"[{key}] must be a table")
    try:
        budget = Budget(data.get("max_trials", 500), data.get("max_steps", 100_000), data.get("max_flops"),
                        data.get("max_wall_s"))
    except HarnessError as exc:
        raise _fail(path, str(exc).replace("--max-", "max_").replace("-", "_")) from None
    variants = data.get("variant", [{}])
    if not isinstance(variants, list) or not all(isinstance(v, dict) and set(v) <= VARIANT_KEYS for v in variants):
        raise _fail(path, f"each [[variant]] may set only {', '.join(sorted(VARIANT_KEYS))}")
    jobs = []
    for variant in variants:
        learner = variant.get("learner", data.get("learner"))
        if not isinstance(data.get("plant"), str) or not isinstance(learner, str):
            raise _fail(path, "'plant' and 'learner' must be names")
        seeds = seeds_override if seeds_override is not None else variant.get("seeds", data.get("seeds", DEFAULT_SEEDS))
        if isinstance(seeds, bool) or not isinstance(seeds, int) or seeds < 1:
            raise _fail(path, f"'seeds' must be a positive integer, got {seeds!r}")
        params = {**data.get("params", {}), **variant.get("params", {})}
        label = str(variant.get("label", data.get("label", learner)))
        jobs += [
            Job(path.stem, "default", label, RunSpec(
                plant=data["plant"], learner=learner, budget=budget, seed=seed, start=data.get("start"),
                plant_params=dict(data.get("plant_params", {})), learner_params=params,
                decoders={k: dict(v) for k, v in data.get("decoders", {}).items()},
                stop_on_success=bool(data.get("stop_on_success", True)),
            ))
            for seed in range(seeds)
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
