"""What the commands share: the root options the callback records, the registry they load, the
command line result documents record, the help of shared options, and output folders."""

from __future__ import annotations

import sys
import traceback
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

from poleharness.cli.console import err_console, print_json, say
from poleharness.registry.entries import disabled_from_env
from poleharness.registry.failure import PluginFailure, describe

if TYPE_CHECKING:
    from poleharness.registry.manager import Registry

DEBUG_ENV = "POLEHARNESS_DEBUG"

PARAM_HELP = "Learner parameter NAME=VALUE (repeatable); `poleharness show learner NAME` lists them."
PRESET_HELP = ("A named set of the {kind}'s parameter values beneath --param: `thesis` follows the thesis's text "
               "where the default differs (its known slips stay corrected); `poleharness show {kind} NAME` lists them.")
PLANT_PARAM_HELP = ("Plant parameter NAME=VALUE (repeatable), e.g. mu_r=0 or friction=florian; "
                    "`poleharness show plant NAME` lists them.")


@dataclass
class RootOptions:
    """The root command's options, as its callback received them, and the command line itself."""

    strict: bool = False
    disable: list[str] = field(default_factory=list)
    debug: bool = False
    argv: list[str] = field(default_factory=list)


root = RootOptions()


def report_failure(failure: PluginFailure, context: str = "") -> None:
    """One line naming the plugin, entry and message; with --debug the traceback too."""
    say(err_console, f"error: {context}{describe(failure.record)}"
         + ("" if root.debug else " (--debug shows the traceback)"))
    if root.debug:
        sys.stderr.write("".join(traceback.format_exception(failure.error)))



def load_registry(strict: bool | None = None) -> Registry:
    """The plugins' registry, loaded as the root options say (`strict` overrides theirs); the
    manager is imported here, so that `--help` and `--version` never load it."""
    from poleharness.registry.manager import Registry

    return Registry.load(strict=root.strict if strict is None else strict,
                         disable=[*disabled_from_env(), *root.disable],
                         warn=lambda m: say(err_console, f"poleharness: {m}"))



def command_line() -> list[str]:
    """The exact command line, as recorded in result documents."""
    return ["poleharness", *root.argv]



def write_aggregate_or_json(aggregate: dict | None, documents: list[dict], out: Path, as_json: bool) -> bool:
    """Write the aggregate over seeds (summary.json, for several seeds) and, with --json, print the
    aggregate or the single run's document; True when the JSON was printed (no table follows)."""
    from poleharness.results import as_read, write_document

    if aggregate is not None:
        write_document(aggregate, out / "summary.json")
    if as_json:
        print_json(as_read(aggregate if aggregate is not None else documents[0]))
    return as_json



@contextmanager
def new_out_dir(out: Path) -> Iterator[Path]:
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

