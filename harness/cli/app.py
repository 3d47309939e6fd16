"""The `poleharness` command line: thin typer commands over the library.

Errors a user can cause print one line on stderr and exit with code 2; long work shows a
progress bar on stderr; every command has `--json` for machines (stdout then holds only JSON).
"""

from __future__ import annotations

import json
import sys
import traceback
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING, Any, Optional

import typer
from typer.core import TyperGroup
from typer.exceptions import TyperException
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table
from rich.text import Text

import poleharness
from poleharness.budget import Budget
from poleharness.cli.console import err_console, out_console, say
from poleharness.errors import HarnessError, close_matches
from poleharness.params import MAX_HESSIAN_WEIGHTS, check_options, parse_assignments
from poleharness.preset import declared
from poleharness.registry.manager import DISABLE_ENV, KINDS, STRICT_ENV, Registry, command_points, disabled_from_env
from poleharness.registry.failure import PluginFailure, describe

if TYPE_CHECKING:
    from typer._click import Command, Context  # typer's own click, not the click distribution

    from poleharness.engine.run import RunSpec


class _WithPluginCommands(TyperGroup):
    """The root command group: its own commands and those plugins add (entry-point group
    ``poleharness.commands``, a typer app each, e.g. `rig` from the rig plugin), which are looked up
    only when listed (`--help`) or asked for by name, and left out when their plugin is disabled
    (--disable-plugin or the environment, as for plugins)."""

    @staticmethod
    def _points(ctx: Context) -> dict:
        """The plugins' command entry points, scanned once per command line."""
        if "poleharness.commands" not in ctx.meta:
            ctx.meta["poleharness.commands"] = command_points(disabled_from_env() + list(ctx.params.get("disable_plugin") or ()))
        return ctx.meta["poleharness.commands"]

    def list_commands(self, ctx: Context) -> list[str]:
        own = super().list_commands(ctx)
        return own + [name for name in self._points(ctx) if name not in own]

    def get_command(self, ctx: Context, name: str) -> Command | None:
        found = super().get_command(ctx, name)
        point = None if found is not None else self._points(ctx).get(name)
        if point is None:
            return found
        try:
            command = typer.main.get_group(point.load())  # a group, as add_typer mounts it
        except Exception as exc:  # a third party's import can fail any way at all
            raise HarnessError(f"command {name!r} ({point.value}) failed to load: {type(exc).__name__}: {exc}") from None
        command.name = name
        return command


# The modules that do the work (numba, numpy, jsonschema) are imported by the commands that use
# them, so that `poleharness --version` and `--help` start in a fraction of the time.
app = typer.Typer(
    cls=_WithPluginCommands,
    name="poleharness",
    help="Benchmark harness for learning controllers and network optimizers "
    "(the experiments of 'Connectionist Adaptive Control').",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    rich_markup_mode=None,
)
_options: dict[str, Any] = {"strict": False, "disable": [], "argv": [], "debug": False}
DEBUG_ENV = "POLEHARNESS_DEBUG"

PARAM_HELP = "Learner parameter NAME=VALUE (repeatable); `poleharness show learner NAME` lists them."
PRESET_HELP = ("A named set of the {kind}'s parameter values beneath --param: `thesis` follows the thesis's text "
               "where the default differs (its known slips stay corrected); `poleharness show {kind} NAME` lists them.")
PLANT_PARAM_HELP = "Plant parameter NAME=VALUE (repeatable), e.g. mu_r=0 or friction=florian; `poleharness show plant NAME` lists them."


def _version(value: bool) -> None:
    if value:
        say(out_console, f"poleharness {poleharness.__version__}")
        raise typer.Exit(0)


@app.callback()
def _root(
    strict_plugins: bool = typer.Option(
        False, "--strict-plugins", envvar=STRICT_ENV,
        help=f"Treat a plugin that fails to load or registers something malformed as an error (env {STRICT_ENV}=1).",
    ),
    disable_plugin: list[str] = typer.Option(
        [], "--disable-plugin", metavar="NAME",
        help=f"Do not load this plugin: an entry-point name, a distribution name or DIST:ENTRY_POINT "
        f"(repeatable; also env {DISABLE_ENV}, comma- or space-separated). Resolves a name conflict.",
    ),
    version: bool = typer.Option(False, "--version", callback=_version, is_eager=True, help="Print the version and exit."),
    debug: bool = typer.Option(
        False, "--debug", envvar=DEBUG_ENV,
        help=f"Show the traceback of an exception a plugin raised during a run (env {DEBUG_ENV}=1).",
    ),
) -> None:
    _options["strict"] = strict_plugins
    _options["debug"] = debug
    _options["disable"] = disable_plugin


def _report_failure(failure: PluginFailure, context: str = "") -> None:
    """One line naming the plugin, entry and message; with --debug the traceback too."""
    say(err_console, f"error: {context}{describe(failure.record)}"
         + ("" if _options["debug"] else " (--debug shows the traceback)"))
    if _options["debug"]:
        sys.stderr.write("".join(traceback.format_exception(failure.error)))


def _registry(strict: Optional[bool] = None) -> Registry:
    """The plugins' registry, loaded as the root options say (`strict` overrides theirs)."""
    return Registry.load(strict=_options["strict"] if strict is None else strict,
                         disable=[*disabled_from_env(), *_options["disable"]],
                         warn=lambda m: say(err_console, f"poleharness: {m}"))


def _print_json(data: Any) -> None:
    sys.stdout.write(json.dumps(data, indent=2, allow_nan=False) + "\n")


def _command() -> list[str]:
    """The exact command line, as recorded in result documents."""
    return ["poleharness", *_options["argv"]]


@app.command("list")
def list_command(
    kind: Optional[str] = typer.Argument(None, help="plants, learners, optimizers, tasks or decoders (all when omitted)."),
    as_json: bool = typer.Option(False, "--json", help="Print JSON."),
) -> None:
    """List what the plugins provide: name, kind, providing plugin and version, description."""
    if kind is not None and kind not in KINDS:
        raise HarnessError(f"unknown kind {kind!r}{close_matches(kind, KINDS)}; known: {', '.join(KINDS)}")
    registry = _registry()
    rows = [
        {"name": e.name, "kind": k, "plugin": e.plugin.name, "distribution": e.plugin.distribution,
         "version": e.plugin.version, "description": e.description, **({"conflict": True} if len(found) > 1 else {})}
        for k in ([kind] if kind else KINDS)
        for found in (registry.providers(k, n) for n in registry.names(k))
        for e in found
    ]
    if as_json:
        _print_json(rows)
        return
    table = Table("name", "kind", "plugin", "version", "description")
    for r in rows:
        description = f"CONFLICT (see `poleharness plugins`): {r['description']}" if r.get("conflict") else r["description"]
        table.add_row(r["name"], r["kind"][:-1], f"{r['plugin']} ({r['distribution']})", r["version"], description)
    out_console.print(table)


def _allowed(p) -> str:
    """A parameter's allowed values as text: its choices, or its range (e.g. '> 0', '[0, 1)')."""
    if p.choices:
        return ", ".join(p.choices)
    if p.low is not None and p.high is not None:
        return f"{'(' if p.low_open else '['}{p.low:g}, {p.high:g}{')' if p.high_open else ']'}"
    if p.low is not None:
        return f"{'>' if p.low_open else '>='} {p.low:g}"
    if p.high is not None:
        return f"{'<' if p.high_open else '<='} {p.high:g}"
    return ""


@app.command("show")
def show_command(
    kind: str = typer.Argument(..., help="plants, learners, optimizers, tasks or decoders (or the singular)."),
    name: str = typer.Argument(..., help="The name, as `poleharness list` shows it."),
    as_json: bool = typer.Option(False, "--json", help="Print JSON."),
) -> None:
    """Describe one plant, learner, optimizer, task or decoder: its plugin, description and parameters."""
    kinds = {k: k for k in KINDS} | {k[:-1]: k for k in KINDS}
    if kind not in kinds:
        raise HarnessError(f"unknown kind {kind!r}{close_matches(kind, kinds)}; known: {', '.join(KINDS)}")
    entry = _registry().entry(kinds[kind], name)
    params = [
        {"name": p.name, "default": p.default, "type": p.kind.__name__, "allowed": _allowed(p), "doc": p.doc,
         "source": p.source}
        for p in entry.obj.parameters
    ]
    presets = {k: dict(v) for k, v in declared(entry.obj).items()}
    info = {"name": entry.name, "kind": entry.kind, "plugin": entry.plugin.name, "distribution": entry.plugin.distribution,
            "version": entry.plugin.version, "description": entry.obj.description.strip(), "parameters": params,
            "presets": presets}
    if entry.kind == "decoders":
        info["boxes"] = entry.obj.n_boxes
    if as_json:
        _print_json(info)
        return
    say(out_console, f"{entry.name} ({entry.kind[:-1]}, plugin {entry.plugin.name}, {entry.plugin.distribution} {entry.plugin.version})")
    say(out_console, info["description"])
    if params:
        names = sorted(presets)
        table = Table("parameter", "default", "source", *(f"preset {n}" for n in names), "type", "allowed", "meaning")
        for p in params:
            given = [repr(presets[n][p["name"]]) if p["name"] in presets[n] else "" for n in names]
            table.add_row(p["name"], repr(p["default"]), p["source"], *given, p["type"], p["allowed"], p["doc"])
        out_console.print(table)
    for n in sorted(presets):
        changed = ", ".join(f"{k}={v!r}" for k, v in presets[n].items()) or "the defaults (they already follow it)"
        say(out_console, f"--preset {n}: {changed}")


@app.command("plugins")
def plugins_command(as_json: bool = typer.Option(False, "--json", help="Print JSON.")) -> None:
    """Show the plugins: distributions, versions and status (ok; disabled; failed, with why; the
    entries skipped and why; name conflicts with every provider; notes). Works even under
    --strict-plugins: it reports problems rather than stopping at the first."""
    rows = _registry(strict=False).plugin_rows()
    if as_json:
        _print_json(rows)
        return
    table = Table("plugin", "distribution", "version", "module", "status")
    for p in rows:
        table.add_row(p["name"], p["distribution"], p["version"], p["module"], _status(p))
    out_console.print(table)


def _status(row: dict[str, Any]) -> str:
    """A plugin row's status as one line: 'disabled', 'FAILED: why' (it did not load), or 'ok' (or
    which register hook failed) with the entries skipped, in conflict or noted."""
    if row["disabled"]:
        return "disabled"
    if row["error"] is not None:
        return f"FAILED: {row['error']}"
    entry = lambda item: item["kind"][:-1] + ("" if item["name"] is None else f" {item['name']!r}")
    parts = [f"{h['hook']} FAILED: {h['error']}" for h in row["failed_hooks"]] or ["ok"]
    if row["skipped"]:
        n = len(row["skipped"])
        parts.append(f"{n} {'entry' if n == 1 else 'entries'} skipped: "
                     + "; ".join(f"{entry(s)} ({s['reason']})" for s in row["skipped"]))
    for c in row["conflicts"]:
        others = [p for p in c["providers"] if (p["plugin"], p["distribution"]) != (row["name"], row["distribution"])]
        parts.append(f"CONFLICT: {entry(c)} " + ("also registered by " + ", ".join(
            f"{p['plugin']!r} ({p['distribution']} {p['version']})" for p in others) if others else "registered twice"))
    parts += [f"note: {entry(n)} {n['note']}" for n in row["notes"]]
    return ", ".join(parts)


def _spec(plant: str, learner: str, seed: int, start: Optional[str], budget: Budget,
          params: list[str], plant_params: list[str], preset: Optional[str] = None) -> RunSpec:
    from poleharness.engine.run import RunSpec

    return RunSpec(
        plant=plant, learner=learner, budget=budget, seed=seed, start=start,
        plant_params=parse_assignments(plant_params, "--plant-param"),
        learner_params=parse_assignments(params, "--param"), preset=preset,
    )


def _progress() -> Progress:
    return Progress(
        TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
        TextColumn("{task.fields[status]}"), TimeElapsedColumn(),
        console=err_console, transient=True, disable=not err_console.is_terminal,
    )


@app.command("run")
def run_command(
    learner: str = typer.Option(..., "--learner", help="Learner name (`poleharness list learners`)."),
    plant: str = typer.Option(..., "--plant", help="Plant name (`poleharness list plants`)."),
    seed: int = typer.Option(0, "--seed", help="Seed of the first run."),
    runs: int = typer.Option(1, "--runs", help="Run seeds SEED..SEED+RUNS-1 and aggregate them (summary.json)."),
    start: Optional[str] = typer.Option(None, "--start", help="Start state (table B.1 names or random); the learner's default if omitted."),
    max_trials: Optional[int] = typer.Option(None, "--max-trials", help="Trials per run at most (the learner's default: 500, or 5000 for policy search)."),
    max_steps: Optional[int] = typer.Option(None, "--max-steps", help="Steps that make a trial a success (the learner's default: 100,000 = 2000 s, or 90,000 for policy search)."),
    max_flops: Optional[float] = typer.Option(None, "--max-flops", help="Flop budget of the learner per run."),
    max_wall_s: Optional[float] = typer.Option(None, "--max-wall-s", help="Wall-time budget per run, s (checked between trials and every 4096 steps); the learner's safeguard, if any, by default."),
    max_samples: Optional[int] = typer.Option(None, "--max-samples", help="The learner's samples over the whole run at most (figure 5.8's 400,000 sample runs)."),
    param: list[str] = typer.Option([], "--param", help=PARAM_HELP),
    preset: Optional[str] = typer.Option(None, "--preset", help=PRESET_HELP.format(kind="learner")),
    plant_param: list[str] = typer.Option([], "--plant-param", help=PLANT_PARAM_HELP),
    out: Path = typer.Option(Path("out"), "--out", help="Folder for the result files."),
    keep_going: bool = typer.Option(False, "--keep-going", help="Do not stop at the first success: run every trial."),
    as_json: bool = typer.Option(False, "--json", help="Print the result document (or, with --runs > 1, the summary) as JSON."),
) -> int:
    """Run a learner on a plant: trials until a success or a budget runs out; write JSON and CSV.

    An exception raised by a plugin ends that seed's run with stop_reason "error" (its document is
    still written, naming the plugin), as a live link lost for good does with stop_reason "link";
    the other seeds run, and the command exits 1."""
    from poleharness.results import ensure_out_dir, write_run
    from poleharness.engine.run import execute, setup

    check_options(runs=runs, max_steps=max_steps)
    registry = _registry()
    learner_cls = registry.get("learners", learner)
    budget = Budget(learner_cls.default_max_trials if max_trials is None else max_trials,
                    learner_cls.default_max_steps if max_steps is None else max_steps, max_flops,
                    learner_cls.default_max_wall_s if max_wall_s is None else max_wall_s, max_samples)
    specs = [replace(_spec(plant, learner, seed + i, start, budget, param, plant_param, preset), stop_on_success=not keep_going)
             for i in range(runs)]
    recording = registry.recording()
    first = setup(specs[0], recording)  # every name and parameter checked before work or files; kept, so that
    # the first run does not make its plant again (a live link connects once)
    ensure_out_dir(out)
    documents, files, notes = [], [], set()

    def on_note(text: str) -> None:
        if text not in notes:  # once per command, not per seed
            notes.add(text)
            say(err_console, text)

    with _progress() as progress:
        seeds = progress.add_task("seeds", total=runs, status="", visible=runs > 1)
        for spec in specs:
            task = progress.add_task(f"seed {spec.seed}", total=budget.max_trials, status="")
            best = [0.0]

            def on_trial(trial, success, task=task, best=best) -> None:
                best[0] = max(best[0], trial.seconds)
                progress.update(task, completed=trial.trial, status=f"best {best[0]:.2f} s")

            prepared = first if spec is specs[0] else None
            document = execute(spec, registry if prepared is None else recording, _command(), on_trial, on_note,
                               lambda failure, seed=spec.seed: _report_failure(failure, f"seed {seed}: "), prepared)
            if document["stop_reason"] == "link":
                say(err_console, f"error: seed {spec.seed}: {document['link']['failure']} (the trials so far are kept)")
            progress.remove_task(task)
            progress.advance(seeds)
            documents.append(document)
            files.append(write_run(document, out))
    summary = _summary(documents, files) if runs > 1 else None
    failed = any(d["stop_reason"] in ("error", "link") for d in documents)
    if not _write_summary_or_json(summary, documents, out, as_json):
        _print_run_table(documents, files, summary)
    return 1 if failed else 0


def _write_summary_or_json(summary: Optional[dict], documents: list[dict], out: Path, as_json: bool) -> bool:
    """Write summary.json (for several seeds) and, with --json, print the summary or the single
    run's document; True when the JSON was printed (no table follows)."""
    from poleharness.results import as_read, write_document

    if summary is not None:
        write_document(summary, out / "summary.json")
    if as_json:
        _print_json(as_read(summary if summary is not None else documents[0]))
    return as_json


def _summary(documents: list[dict], files: list[tuple[Path, Path]]) -> dict:
    """The aggregate over seeds: successes and the median trials-to-success with a bootstrap CI."""
    from poleharness.results import finite_or_none
    from poleharness.stats import bootstrap_median_ci, median, trials_or_inf

    values = trials_or_inf([d["metrics"]["trials_to_success"] for d in documents])
    first = documents[0]
    low, high = bootstrap_median_ci(values, seed=first["seed"])
    return {
        "schema": "poleharness/summary",
        "schema_version": 2,
        "command": first["command"],
        "poleharness_version": poleharness.__version__,
        "plant": first["plant"]["name"],
        "learner": first["learner"]["name"],
        "seeds": [d["seed"] for d in documents],
        "runs": [
            {"seed": d["seed"], "run_id": d["run_id"], "file": f[0].name, "trials_to_success": d["metrics"]["trials_to_success"]}
            for d, f in zip(documents, files)
        ],
        "successes": int(sum(d["metrics"]["trials_to_success"] is not None for d in documents)),
        "errors": sum(d["stop_reason"] == "error" for d in documents),
        "median_trials_to_success": finite_or_none(median(values)),
        "ci": [finite_or_none(low), finite_or_none(high)],
        "confidence": 0.95,
    }


def _print_run_table(documents: list[dict], files: list[tuple[Path, Path]], summary: Optional[dict]) -> None:
    """One row per seed, then the aggregate (with --runs) and where the files went."""
    first = documents[0]
    table = Table(title=f"{first['learner']['name']} on {first['plant']['name']}, start {first['start']['name']}")
    for column in ("seed", "trials", "solved at", "best s", "steps", "flops", "wall s", "stop"):
        table.add_column(column, justify="left" if column == "stop" else "right", no_wrap=True)
    for d in documents:
        m = d["metrics"]
        table.add_row(
            str(d["seed"]), str(m["trials"]), "-" if m["trials_to_success"] is None else str(m["trials_to_success"]),
            f"{m['best_duration_s']:.2f}", f"{m['total_steps']:,}", f"{m['flops']:.3g}", f"{m['wall_s']:.2f}",
            d["stop_reason"],
        )
    out_console.print(table)
    if summary is not None:
        show = lambda v: "inf" if v is None else f"{v:g}"
        med, (low, high) = summary["median_trials_to_success"], summary["ci"]
        say(out_console, f"{summary['successes']} of {len(documents)} seeds succeeded; median trials to success "
             f"{show(med)} (95% bootstrap CI {show(low)} to {show(high)})")
    written = [str(files[0][0])] if len(files) == 1 else [f"{len(files)} runs and summary.json in {files[0][0].parent}"]
    say(out_console, "results: " + written[0])


@app.command("trajectory")
def trajectory_command(
    plant: str = typer.Option(..., "--plant", help="Plant name."),
    learner: str = typer.Option(..., "--learner", help="Learner name."),
    steps: int = typer.Option(..., "--steps", help="Steps to record at most (fewer if the plant collapses)."),
    out: Path = typer.Option(..., "--out", help="CSV file to write: t, the state after each step, and the force u."),
    start: Optional[str] = typer.Option(None, "--start", help="Start state; the learner's default if omitted."),
    seed: int = typer.Option(0, "--seed", help="Seed."),
    param: list[str] = typer.Option([], "--param", help=PARAM_HELP),
    preset: Optional[str] = typer.Option(None, "--preset", help=PRESET_HELP.format(kind="learner")),
    plant_param: list[str] = typer.Option([], "--plant-param", help=PLANT_PARAM_HELP),
    as_json: bool = typer.Option(False, "--json", help="Print a JSON summary of what was written."),
) -> None:
    """Record one trial step by step as CSV (no row for the start state; a collapse row is last).

    With a policy-search learner (random-search, cma-es, ...) the trial is of the learner's first
    proposed regulator, held fixed (run step by step, the same trial a run's first trial is)."""
    from poleharness.results import atomic_write, csv_text, ensure_out_dir
    from poleharness.plant import LEARNER_PHASE
    from poleharness.engine.run import trajectory

    check_options(steps=steps)
    if out.is_dir():
        raise HarnessError(f"--out {str(out)!r} is a folder: trajectory writes one CSV file, e.g. --out {str(out / 'trajectory.csv')!r}")
    spec = _spec(plant, learner, seed, start, Budget(1, max(steps, 1)), param, plant_param, preset)
    s, rows = trajectory(spec, _registry(), steps)
    ensure_out_dir(out.parent if str(out.parent) else Path("."))
    header = ("t", *s.plant.state_names, "u")
    line = lambda r: (repr(r.t), *map(repr, r.state), repr(r.u))
    if any(r.phase is not None for r in rows):  # a trial cycle: each row's phase and the true state too
        header += ("phase", *(f"true_{name}" for name in s.plant.state_names))
        line = lambda r: (repr(r.t), *map(repr, r.state), repr(r.u), r.phase, *map(repr, r.true or ()))
    atomic_write(out, csv_text(header, map(line, rows)))
    collapsed = sum(r.phase in (None, LEARNER_PHASE) for r in rows) < steps  # (or aborted)
    info = {"file": str(out), "rows": len(rows), "collapsed": collapsed, "start": s.start_name}
    if as_json:
        _print_json(info)
    else:
        say(out_console, f"wrote {len(rows)} steps to {out}" + (" (collapsed)" if collapsed else ""))


@app.command("train")
def train_command(
    task: str = typer.Option(..., "--task", help="Training task (`poleharness list tasks`)."),
    optimizer: str = typer.Option(..., "--optimizer", help="Optimizer (`poleharness list optimizers`)."),
    hidden: int = typer.Option(5, "--hidden", help="Hidden nodes (the thesis's default network has 5)."),
    activation: str = typer.Option("tanh", "--activation", help="Hidden nodes: tanh or logsig."),
    connectivity: Optional[str] = typer.Option(None, "--connectivity", help="layered or full (direct input-output links); the task's default if omitted."),
    output: Optional[str] = typer.Option(None, "--output", help="linear or softmax; the task's loss decides, so only a check."),
    max_flops: Optional[float] = typer.Option(None, "--max-flops", help="Flop budget (1e6 by default; 1e8 for classify)."),
    max_wall_s: Optional[float] = typer.Option(None, "--max-wall-s", help="Stop after this many seconds (checked after every iteration)."),
    max_iterations: Optional[int] = typer.Option(None, "--max-iterations", help="Stop after this many iterations."),
    seed: int = typer.Option(0, "--seed", help="Seed of the first run's initial weights."),
    runs: int = typer.Option(1, "--runs", help="Train seeds SEED..SEED+RUNS-1 and aggregate them (summary.json)."),
    param: list[str] = typer.Option([], "--param", help="Optimizer parameter NAME=VALUE (repeatable)."),
    preset: Optional[str] = typer.Option(None, "--preset", help=PRESET_HELP.format(kind="optimizer")),
    task_param: list[str] = typer.Option([], "--task-param", help="Task parameter NAME=VALUE (repeatable), e.g. patterns=100."),
    out: Path = typer.Option(Path("out"), "--out", help="Folder for the result files."),
    as_json: bool = typer.Option(False, "--json", help="Print the result document (or, with --runs > 1, the summary) as JSON."),
) -> None:
    """Train a network on a task with one optimizer under a flop budget; write JSON and CSV.
    A run whose optimizer or task raised is written with stop reason "error" (one line on stderr
    names the plugin); the other seeds still run, and the command then exits 1."""
    from poleharness.results import ensure_out_dir, write_run
    from poleharness.engine.train import TrainSpec, prepare, train

    check_options(runs=runs, hidden=hidden, max_flops=max_flops)
    registry = _registry()
    specs = [
        TrainSpec(task, optimizer, seed + k, hidden, activation, connectivity, output, max_flops,
                  parse_assignments(task_param, "--task-param"), parse_assignments(param, "--param"),
                  max_wall_s, max_iterations, preset)
        for k in range(runs)
    ]
    try:
        prepare(specs[0], registry)  # every name, parameter and the budget checked before work
    except PluginFailure as failure:  # the same for every seed: no run to record
        _report_failure(failure)
        raise typer.Exit(1)
    ensure_out_dir(out)
    documents, files = [], []
    with _progress() as progress:
        bar = progress.add_task(f"{task} / {optimizer}", total=runs, status="")
        for spec in specs:
            document = train(spec, registry, _command(),
                             lambda failure, seed=spec.seed: _report_failure(failure, f"seed {seed}: "))
            documents.append(document)
            files.append(write_run(document, out))
            progress.update(bar, advance=1, status=f"seed {spec.seed}: error {document['metrics']['final_error']:.3g}")
    summary = _train_summary(documents, files) if runs > 1 else None
    failed = any(d["stop_reason"] == "error" for d in documents)
    if not _write_summary_or_json(summary, documents, out, as_json):
        _print_train_table(documents, files, summary)
    if failed:
        raise typer.Exit(1)


def _print_train_table(documents: list[dict], files: list[tuple[Path, Path]], summary: Optional[dict]) -> None:
    """One row per seed, then the median over seeds (with --runs) and where the files went."""
    first = documents[0]
    net = first["network"]
    table = Table(title=f"{first['optimizer']['name']} on {first['task']['name']} ({net['n_in']}-{net['n_hidden']}-{net['n_out']}, "
                        f"{net['activation']}, {net['connectivity']})")
    for column in ("seed", "final error", "objective", "iterations", "flops", "wall s", "stop"):
        table.add_column(column, justify="left" if column == "stop" else "right", no_wrap=True)
    for d in documents:
        m = d["metrics"]
        table.add_row(str(d["seed"]), f"{m['final_error']:.4g}", f"{m['objective']:.4g}", str(d["iterations"]),
                      f"{m['flops']:.3g}", f"{m['wall_s']:.2f}", d["stop_reason"])
    out_console.print(table)
    if summary is not None:
        errors = f"; {summary['errors']} of {len(documents)} runs ended in an error" if summary["errors"] else ""
        if summary["median_final_error"] is None:
            say(out_console, "no median final error: every run ended in an error")
        else:
            low, high = summary["ci"]
            say(out_console, f"median final error {summary['median_final_error']:.4g} (95% bootstrap CI {low:.4g} to {high:.4g})" + errors)
    say(out_console, "results: " + (str(files[0][0]) if len(files) == 1 else f"{len(files)} runs and summary.json in {files[0][0].parent}"))


def _train_summary(documents: list[dict], files: list[tuple[Path, Path]]) -> dict:
    """The median final error over the seeds whose run did not end in an error, and the error count."""
    import numpy as np

    from poleharness.stats import bootstrap_median_ci, median

    errors = np.array([d["metrics"]["final_error"] for d in documents if d["stop_reason"] != "error"])
    median_error, (low, high) = (median(errors), bootstrap_median_ci(errors, seed=documents[0]["seed"])) if errors.size else (None, (None, None))
    return {
        "schema": "poleharness/train-summary", "schema_version": 2, "command": documents[0]["command"],
        "poleharness_version": poleharness.__version__, "task": documents[0]["task"]["name"],
        "optimizer": documents[0]["optimizer"]["name"], "seeds": [d["seed"] for d in documents],
        "runs": [{"seed": d["seed"], "run_id": d["run_id"], "file": f[0].name, "final_error": d["metrics"]["final_error"],
                  "flops": d["metrics"]["flops"], "stop_reason": d["stop_reason"]} for d, f in zip(documents, files)],
        "errors": len(documents) - errors.size,
        "median_final_error": median_error, "ci": [low, high], "confidence": 0.95,
    }


@app.command("bench")
def bench_command(
    target: Path = typer.Argument(..., help="A task file (TOML) or a folder of them, e.g. tasks/training."),
    out: Path = typer.Option(Path("out/bench"), "--out", help="Folder for runs/, summaries/ and summary.csv."),
    seeds: Optional[int] = typer.Option(None, "--seeds", help="Seeds per configuration, overriding the files' (default 5)."),
    jobs: Optional[int] = typer.Option(None, "--jobs", help="Jobs in flight at once: worker processes (default: one per "
                                       "core), or with --executor dask jobs on the cluster (default: twice its threads)."),
    reuse_stale: bool = typer.Option(False, "--reuse-stale", help="Reuse finished runs even when their plugins' versions or the harness's code changed since."),
    executor: str = typer.Option("processes", "--executor", help="Where the jobs run: 'processes' (worker processes "
                                 "here) or 'dask' (an existing Dask cluster, --address; see docs/dask.md)."),
    address: Optional[str] = typer.Option(None, "--address", help="The Dask scheduler for --executor dask, tcp://HOST:PORT."),
    as_json: bool = typer.Option(False, "--json", help="Print a JSON summary of what was run."),
) -> None:
    """Run suites of training and control runs; resumable (finished runs are not redone, failed
    ones are retried) and shareable (bench processes on one --out compute each run once).
    Writes summary.csv, control-summary.csv and, if a job failed, failures.csv (exit code 1)."""
    from poleharness.bench.runner import plan, run_planned
    from poleharness.results import ensure_out_dir
    from poleharness.bench.suite import discover, load
    from poleharness.bench.executors import check_executor, executors

    if seeds is not None and seeds < 1:
        raise HarnessError(f"--seeds must be positive, got {seeds}")
    if jobs is not None and jobs < 1:
        raise HarnessError(f"--jobs must be positive, got {jobs}")
    check_executor(executor, address)
    all_jobs = [job for path in discover(target) for job in load(path, seeds)]
    registry = _registry()
    planned = plan(all_jobs, registry, out)  # every job checked before --out is created
    with executors(executor, address, registry) as where, _progress() as progress:  # a scheduler reached before --out too
        ensure_out_dir(out)
        if executor != "processes":
            say(err_console, f"bench: running on the {where.describe()}")
        bar = progress.add_task("bench", total=len({p.run_id for p in planned}), status="")
        notes = {"reused": " (done before)", "other": " (done by another bench)", "failed": " FAILED", "ran": ""}

        def on_done(p, status: str) -> None:
            progress.update(bar, advance=1, status=f"{p.subject} {p.job.optimizer_label} seed {p.job.spec.seed}{notes[status]}")

        result = run_planned(planned, registry, out, _command(), jobs, on_done,
                             lambda m: say(err_console, f"bench: {m}"), reuse_stale, where)
    for failure in result.failures:
        say(err_console, f"failed: {failure.line(out)}")
    if as_json:
        _print_json(result.to_dict(len(all_jobs)))
    else:
        say(out_console, result.sentence(len(all_jobs), out))
    if result.failures:
        raise typer.Exit(1)


@app.command("report")
def report_command(
    results_dir: Path = typer.Argument(..., help="A bench output folder (with runs/) or a folder of training results; "
                                       "with --reproduction, a results folder (the shipped results/, or a bench output)."),
    out: Optional[Path] = typer.Option(None, "--out", help="Folder for the figures and tables; with --reproduction, "
                                       "the report's file (default RESULTS_DIR/REPRODUCTION.md)."),
    reproduction: bool = typer.Option(False, "--reproduction", help="Write the reproduction report instead: one row "
                                      "per claim of the thesis (harness/reproduction_claims.toml) with its verdict."),
    as_json: bool = typer.Option(False, "--json", help="Print the files written as JSON."),
) -> None:
    """Draw training error against flops (log axes, one panel per task and network variant, as
    figures 3.9-3.22) and flops against CPU seconds (figure 3.6); or, with --reproduction, write
    REPRODUCTION.md from the results' summaries."""
    if reproduction:
        from poleharness.analysis.reproduction import reproduction as write_reproduction

        if not results_dir.is_dir():
            raise HarnessError(f"no such results folder: {results_dir}")
        target = out if out is not None else results_dir / "REPRODUCTION.md"
        if target.is_dir():
            raise HarnessError(f"--out {target} is a folder; with --reproduction it names the report's file")
        if not target.parent.is_dir():
            raise HarnessError(f"no such folder for --out: {target.parent}")
        written = [write_reproduction(results_dir, target)]
        if as_json:
            _print_json([str(p) for p in written])
        else:
            say(out_console, f"wrote {written[0]}")
        return
    if out is None:
        raise HarnessError("report needs --out FOLDER for the figures (or --reproduction)")
    from poleharness.analysis.report import report

    with _new_out_dir(out):
        written = report(results_dir, out)
    if as_json:
        _print_json([str(p) for p in written])
    else:
        say(out_console, f"wrote {len(written)} figures to {out}")


@app.command("compare")
def compare_command(
    base: Path = typer.Argument(..., help="The baseline: a folder of result documents (a bench output, or `run`/`train` --out)."),
    new: Path = typer.Argument(..., help="The result set to judge against the baseline (a folder, as BASE)."),
    ignore_params: bool = typer.Option(False, "--ignore-params", help="Match runs by everything but the learner's or "
                                       "optimizer's parameters, to compare a deliberate change of a parameter."),
    fail_worse: Optional[float] = typer.Option(None, "--fail-worse", metavar="PCT", help="Exit 1 when a cell is "
                                               "significantly worse and its median ratio exceeds 1 + PCT/100 or its "
                                               "success rate fell by more than PCT percentage points."),
    confidence: float = typer.Option(0.95, "--confidence", help="Confidence of the bootstrap intervals; each of a "
                                     "control cell's two one-sided tests is at level (1 - confidence)/2."),
    resamples: int = typer.Option(10_000, "--resamples", help="Bootstrap resamples per cell."),
    strict: bool = typer.Option(False, "--strict", help="A rejected result file is an error, not a note."),
    write: Optional[Path] = typer.Option(None, "--write", metavar="FILE", help="Also write the comparison as JSON "
                                         "to FILE (atomically), e.g. for a CI artefact."),
    markdown: Optional[Path] = typer.Option(None, "--markdown", metavar="FILE", help="Also write the comparison as "
                                            "Markdown to FILE (atomically), e.g. for a CI job's step summary."),
    as_json: bool = typer.Option(False, "--json", help="Print the comparison as JSON."),
) -> None:
    """Compare two result sets cell by cell: success rates, median trials to success (control) or
    final training error (training), their ratio NEW/BASE with a bootstrap interval, and a verdict:
    for control cells from one-sided Fisher exact and log-rank tests (trials censored at the
    budget), for training cells from the interval. Result files are read as untrusted data; a
    rejected one is named and skipped."""
    from poleharness.analysis.compare import compare
    from poleharness.results import atomic_write

    notes = (lambda m: say(err_console, f"poleharness compare: {m}")) if not as_json else None
    for option, path in (("--write", write), ("--markdown", markdown)):
        if path is not None and (path.is_dir() or not path.parent.is_dir()):
            raise HarnessError(f"{option} {path}: needs a file name in an existing folder")
    result = compare(base, new, ignore_params, fail_worse, confidence, resamples, strict, notes)
    if write is not None:
        atomic_write(write, json.dumps(result.to_dict(), indent=2, allow_nan=False) + "\n")
    if markdown is not None:
        atomic_write(markdown, result.markdown())
    if as_json:
        _print_json(result.to_dict())
    else:
        _print_comparison(result)
    if result.failing:
        raise typer.Exit(1)


def _print_comparison(result: Any) -> None:
    from poleharness.analysis.compare import COLUMNS

    table = Table(*COLUMNS)
    for row in result.rows():
        table.add_row(Text(row[0]), *row[1:])
    out_console.print(table)
    for label in result.only_base:
        say(out_console, f"only in base: {label}")
    for label in result.only_new:
        say(out_console, f"only in new: {label}")
    say(out_console, result.summary())


@app.command("leaderboard")
def leaderboard_command(
    folders: list[Path] = typer.Argument(..., help="Result folders: bench outputs, run/train --out folders, or the "
                                         "shipped results/ (its summary CSVs, resolved with --suites)."),
    out: Path = typer.Option(..., "--out", help="Folder for leaderboard.md, leaderboard.json, leaderboard.html and figures/."),
    suites: Optional[Path] = typer.Option(None, "--suites", help="The folder of the task files that summary CSVs name "
                                          "(e.g. tasks/); without it summaries are skipped with a note."),
    strict: bool = typer.Option(False, "--strict", help="A rejected result file is an error, not a note."),
    gallery: Optional[str] = typer.Option(None, "--gallery", metavar="LINK", help="Link the pages to a report's "
                                          "gallery, LINK relative to --out (e.g. ../gallery/gallery.html)."),
    as_json: bool = typer.Option(False, "--json", help="Print the files written as JSON."),
) -> None:
    """Rank every learner (per plant, start and success criterion) and every optimizer (per task,
    network and flop budget) found in the folders: success rate, median and interquartile mean
    with bootstrap intervals, and performance profiles; Markdown, JSON and a static HTML page."""
    from poleharness.analysis.leaderboard import boards, gather
    from poleharness.analysis.leaderboard_figures import write

    for folder in folders:
        if not folder.is_dir():
            raise HarnessError(f"no such results folder: {folder}")
    if suites is not None and not suites.is_dir():
        raise HarnessError(f"no such folder for --suites: {suites}")
    notes = lambda m: say(err_console, f"poleharness leaderboard: {m}")  # noqa: E731
    ranked = boards(gather(folders, suites, _registry(), strict, notes))
    with _new_out_dir(out):
        written = write(ranked, [str(f) for f in folders], out, gallery)
    if as_json:
        _print_json([str(p) for p in written])
    else:
        say(out_console, f"wrote {len(ranked)} boards to {out}: leaderboard.md, leaderboard.json, leaderboard.html")


@contextmanager
def _new_out_dir(out: Path) -> Iterator[Path]:
    """`ensure_out_dir(out)` for a command that validates its input while it works: the folders
    made here are removed again if it fails before writing into them."""
    from poleharness.results import ensure_out_dir

    made = [p for p in (out, *out.parents) if not p.exists()]
    ensure_out_dir(out)
    try:
        yield out
    except BaseException:
        for folder in made:  # innermost first; stops at the first that is not empty
            try:
                folder.rmdir()
            except OSError:
                break
        raise


check_app = typer.Typer(help="Checks for plugin authors.", no_args_is_help=True)
app.add_typer(check_app, name="check")



@check_app.command("derivatives")
def check_derivatives_command(
    task: str = typer.Option("sin", "--task", help="Training task whose data and objective to use."),
    hidden: int = typer.Option(5, "--hidden", help="Hidden nodes."),
    activation: str = typer.Option("tanh", "--activation", help="tanh or logsig."),
    connectivity: Optional[str] = typer.Option(None, "--connectivity", help="layered or full; the task's default if omitted."),
    seed: int = typer.Option(0, "--seed", help="Seed of the weights and the direction v."),
    task_param: list[str] = typer.Option([], "--task-param", help="Task parameter NAME=VALUE (repeatable)."),
    as_json: bool = typer.Option(False, "--json", help="Print JSON."),
) -> None:
    """Backprop's gradient and R-backprop's Hv against central differences (netlab's gradchek and
    hesschek): the largest relative errors, at random weights N(0, 1) and a random direction."""
    import numpy as np

    from poleharness.nn.derivatives import check
    from poleharness.engine.train import TrainSpec, prepare

    check_options(hidden=hidden)
    registry = _registry()
    spec = TrainSpec(task, "gd", seed, hidden, activation, connectivity, task_params=parse_assignments(task_param, "--task-param"))
    _task, _opt, net, objective, _budget = prepare(TrainSpec(**{**spec.__dict__, "max_flops": 1e300}), registry)
    if net.n_weights > MAX_HESSIAN_WEIGHTS:
        raise HarnessError(f"check derivatives forms the full Hessian: at most {MAX_HESSIAN_WEIGHTS:,} weights, and the "
                           f"{net.n_in}-{net.n_hidden}-{net.n_out} network has {net.n_weights:,} (use fewer --hidden)")
    rng = np.random.default_rng(seed)
    result = check(objective, rng.normal(size=net.n_weights), rng.normal(size=net.n_weights))
    info = {"task": task, "network": f"{net.n_in}-{net.n_hidden}-{net.n_out} {net.activation} {net.connectivity}",
            "gradient_relative_error": result.gradient, "hvp_relative_error": result.hvp,
            "hessian_asymmetry": result.hessian_asymmetry}
    if as_json:
        _print_json(info)
        return
    say(out_console, f"{info['network']} on {task}: gradient {result.gradient:.2e}, Hv {result.hvp:.2e}, "
         f"Hessian asymmetry {result.hessian_asymmetry:.2e} (largest relative errors against central differences)")


@check_app.command("plugin")
def check_plugin_command(
    dist_or_entry: str = typer.Argument(
        ..., metavar="DIST_OR_ENTRY", help="A distribution (e.g. poleharness-ice), KIND:NAME, an entry's name, or a plugin's entry-point name."),
    as_json: bool = typer.Option(False, "--json", help="Print JSON."),
) -> None:
    """Conformance checks of a plugin's entries (docs/plugins.md): small bounded runs with a default
    partner check determinism, compiled against step-by-step paths, flop charging and budgets,
    non-finite values and parameter validation; exits 1 when a check fails."""
    from poleharness.checks.conformance import STATUS_FAILED, check_entries, select

    registry = _registry()
    entries = select(registry, dist_or_entry)
    with _progress() as progress:
        bar = progress.add_task("checking", total=len(entries), status="")

        def on_entry(entry) -> None:
            progress.update(bar, advance=1, status=f"{entry.kind[:-1]} {entry.name}")

        outcomes = check_entries(registry, entries, _command(), on_entry)
    failed = [o for o in outcomes if o.status == STATUS_FAILED]
    if as_json:
        _print_json({"target": dist_or_entry, "entries": len(entries), "failed": len(failed),
                     "checks": [o.record() for o in outcomes]})
    else:
        table = Table("entry", "check", "status", "detail")
        for o in outcomes:
            table.add_row(o.entry, o.check, o.status, o.detail)
        out_console.print(table)
        say(out_console, f"{len(entries)} entries, {len(outcomes)} checks: "
             + (f"{len(failed)} FAILED" if failed else "all passed or skipped"))
    if failed:
        raise typer.Exit(1)


@check_app.command("reference")
def check_reference_command(
    file: Path = typer.Argument(None, metavar="[FILE]", help="A reference-runs file (default: the shipped results/reference-runs.json)."),
    names: list[str] = typer.Option([], "--run", help="Only this reference run (repeatable)."),
    rewrite: bool = typer.Option(False, "--rewrite", help="Recompute every expected outcome here and write the file (pinned environment only)."),
    as_json: bool = typer.Option(False, "--json", help="Print JSON."),
) -> None:
    """Run the reference runs and check that this machine reproduces them to the last bit (trials,
    steps, flops, metrics): it must wherever `poleharness numerics` says pinned; exits 1 when a run differs."""
    from poleharness.checks.reference import SHIPPED, check, rewrite as rewrite_file

    path = file if file is not None else SHIPPED
    registry = _registry()
    with _progress() as progress:
        bar = progress.add_task("reference runs", total=None, status="")
        on_run = lambda name: progress.update(bar, advance=1, status=name)
        if rewrite:
            data = rewrite_file(path, registry, on_run)
            say(out_console, f"wrote {len(data['runs'])} reference runs to {path}")
            return
        report = check(path, registry, tuple(names), on_run)
    if as_json:
        _print_json(report)
    else:
        table = Table("run", "outcome", "differences")
        for r in report["runs"]:
            table.add_row(r["name"], "equal" if r["equal"] else "DIFFERS", "; ".join(r["differences"][:3]))
        out_console.print(table)
        n = report["numerics"]
        say(out_console, f"numerics {'pinned' if n['pinned'] else 'NOT pinned'} (numpy {', '.join(n['numpy_dispatch']) or 'baseline'}, "
             f"OpenBLAS {n['openblas_numpy']}/{n['openblas_scipy']}): " + ("every run equals the file" if report["equal"] else
             f"{sum(not r['equal'] for r in report['runs'])} of {len(report['runs'])} runs differ"))
    if not report["equal"]:
        raise typer.Exit(1)


@app.command("numerics")
def numerics_command(
    env: bool = typer.Option(False, "--env", help="Print the pin as NAME=VALUE assignments (for `env $(poleharness numerics --env) dask worker ...`)."),
    as_json: bool = typer.Option(False, "--json", help="Print JSON."),
) -> None:
    """The floating-point environment results computed here record (README, Reproducibility): numpy's
    dispatch targets, the OpenBLAS cores, and whether they are pinned to the shipped results' own."""
    import os

    from poleharness.numerics import NUMPY_VARIABLE, OPENBLAS_VARIABLE, fingerprint

    if env:
        out_console.print(" ".join(f"{k}={os.environ[k]}" for k in (NUMPY_VARIABLE, OPENBLAS_VARIABLE) if k in os.environ),
                          soft_wrap=True)
        return
    info = fingerprint()
    if as_json:
        _print_json(info)
        return
    for key, value in info.items():
        say(out_console, f"{key}: {', '.join(value) if isinstance(value, list) else value}")


def main(argv: Optional[list[str]] = None) -> int:
    """Entry point: runs the app and turns user errors into one line and exit code 2."""
    argv = sys.argv[1:] if argv is None else list(argv)
    _options["argv"] = argv
    try:
        result = app(args=argv, prog_name="poleharness", standalone_mode=False)
    except HarnessError as exc:
        say(err_console, f"error: {exc}")
        return 2
    except PluginFailure as failure:  # a plugin raised outside a run's trial loop (set-up, trajectory)
        _report_failure(failure)
        return 1
    except TyperException as exc:  # usage errors: unknown option, missing value, bad type
        message = exc.format_message()
        if type(exc).__name__ == "NoArgsIsHelpError":
            say(err_console, message)
            return 2
        ctx = getattr(exc, "ctx", None)
        command = ctx.command_path if ctx is not None else "poleharness"
        say(err_console, f"error: {message} (see '{command} --help')")
        return 2 if exc.exit_code in (1, 2) else exc.exit_code
    except (typer.Abort, KeyboardInterrupt):
        say(err_console, "aborted")
        return 130
    return result if isinstance(result, int) else 0
