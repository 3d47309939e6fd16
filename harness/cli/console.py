"""The command line's two consoles (results on stdout, messages on stderr), its one way of printing
a plain message, JSON for machines, tables, and the progress bar long work shows on stderr."""

from __future__ import annotations

import json
import sys
from typing import TYPE_CHECKING, Any

from rich.console import Console

if TYPE_CHECKING:
    from rich.progress import Progress
    from rich.table import Table

out_console = Console()
err_console = Console(stderr=True)


def say(console: Console, text: str) -> None:
    """Print plain text as one unwrapped line (no markup, no highlighting)."""
    console.print(text, markup=False, highlight=False, soft_wrap=True)


def print_json(data: Any) -> None:
    """`--json`: the data on stdout, strict JSON (no NaN)."""
    sys.stdout.write(json.dumps(data, indent=2, allow_nan=False) + "\n")


def progress_bar() -> Progress:
    """A transient bar on stderr (description, bar, done of total, status, elapsed); off when stderr
    is not a terminal."""
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    return Progress(
        TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
        TextColumn("{task.fields[status]}"), TimeElapsedColumn(),
        console=err_console, transient=True, disable=not err_console.is_terminal,
    )


def new_table(*columns: str, **options: Any) -> Table:
    """A rich table (rich.table is imported here, when a command first prints one, so that
    `--help` and `--version` never load it)."""
    from rich.table import Table

    return Table(*columns, **options)
