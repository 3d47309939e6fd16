"""The `poleharness` command line: the root group and its options, the commands of cli/'s modules
(one per command group) and those plugins add, and `main`, which turns user errors into one line.

Errors a user can cause print one line on stderr and exit with code 2; long work shows a
progress bar on stderr; every command has `--json` for machines (stdout then holds only JSON).
"""

from __future__ import annotations

import importlib
import sys
from typing import TYPE_CHECKING

import typer
from typer.core import TyperGroup
from typer.exceptions import TyperException

import poleharness
from poleharness.cli.console import err_console, out_console, say
from poleharness.cli.context import DEBUG_ENV, report_failure, root
from poleharness.errors import HarnessError
from poleharness.registry.entries import DISABLE_ENV, STRICT_ENV, command_points, disabled_from_env
from poleharness.registry.failure import PluginFailure

if TYPE_CHECKING:
    from typer._click import Command, Context  # typer's own click, not the click distribution


#: The built-in commands, in `--help`'s order: name -> (module of `poleharness.cli`, its command
#: function, or the typer app of a command group).
BUILTIN = {
    "list": ("catalogue", "list_command"), "show": ("catalogue", "show_command"),
    "plugins": ("catalogue", "plugins_command"), "run": ("control", "run_command"),
    "trajectory": ("control", "trajectory_command"), "train": ("training", "train_command"),
    "bench": ("bench", "bench_command"), "reproduce": ("reproduce", "reproduce_command"),
    "report": ("analysis", "report_command"),
    "compare": ("analysis", "compare_command"), "leaderboard": ("analysis", "leaderboard_command"),
    "numerics": ("numerics", "numerics_command"), "check": ("check", "check_app"),
}


class _Commands(TyperGroup):
    """The root command group. Its commands, the built-in ones (`BUILTIN`) and those plugins add
    (entry-point group ``poleharness.commands``, a typer app each, e.g. `rig` from the rig
    plugin), are imported only when listed (`--help`) or asked for by name, so a command line
    loads the code of its own command alone; a plugin's are left out when the plugin is disabled
    (--disable-plugin or the environment, as for plugins)."""

    @staticmethod
    def _points(ctx: Context) -> dict:
        """The plugins' command entry points, scanned once per command line."""
        if "poleharness.commands" not in ctx.meta:
            disabled = disabled_from_env() + list(ctx.params.get("disable_plugin") or ())
            ctx.meta["poleharness.commands"] = command_points(disabled)
        return ctx.meta["poleharness.commands"]

    def list_commands(self, ctx: Context) -> list[str]:
        return [*BUILTIN, *(name for name in self._points(ctx) if name not in BUILTIN)]

    def get_command(self, ctx: Context, name: str) -> Command | None:
        if name in BUILTIN:
            module, attribute = BUILTIN[name]
            found = getattr(importlib.import_module(f"poleharness.cli.{module}"), attribute)
            if isinstance(found, typer.Typer):
                command = typer.main.get_group(found)
            else:
                single = typer.Typer(add_completion=False, pretty_exceptions_enable=False, rich_markup_mode=None)
                single.command(name)(found)
                command = typer.main.get_command(single)
            command.name = name
            return command
        point = self._points(ctx).get(name)
        if point is None:
            return None
        try:
            command = typer.main.get_group(point.load())  # a group, as add_typer mounts it
        except Exception as exc:  # a third party's import can fail any way at all
            raise HarnessError(f"command {name!r} ({point.value}) failed to load: "
                               f"{type(exc).__name__}: {exc}") from None
        command.name = name
        return command


# The modules that do the work (numba, numpy, jsonschema) are imported by the commands that use
# them, so that `poleharness --version` and `--help` start in a fraction of the time.
app = typer.Typer(
    cls=_Commands,
    name="poleharness",
    help="Benchmark harness for learning controllers and network optimizers "
    "(the experiments of 'Connectionist Adaptive Control').",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    rich_markup_mode=None,
)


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
    version: bool = typer.Option(False, "--version", callback=_version, is_eager=True, help="Print the version and "
                                                                                            "exit."),
    debug: bool = typer.Option(
        False, "--debug", envvar=DEBUG_ENV,
        help=f"Show the traceback of an exception a plugin raised during a run (env {DEBUG_ENV}=1).",
    ),
) -> None:
    root.strict = strict_plugins
    root.debug = debug
    root.disable = disable_plugin


def main(argv: list[str] | None = None) -> int:
    """Entry point: runs the app and turns user errors into one line and exit code 2 (a write the
    machine refused: exit 1)."""
    argv = sys.argv[1:] if argv is None else list(argv)
    root.argv = argv
    try:
        result = app(args=argv, prog_name="poleharness", standalone_mode=False)
    except HarnessError as exc:
        say(err_console, f"error: {exc}")
        return exc.exit_code
    except PluginFailure as failure:  # a plugin raised outside a run's trial loop (set-up, trajectory)
        report_failure(failure)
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

