"""The command line's two consoles (results on stdout, messages on stderr) and its one way of
printing a plain message, shared by every command module."""

from __future__ import annotations

from rich.console import Console

out_console = Console()
err_console = Console(stderr=True)


def say(console: Console, text: str) -> None:
    """Print plain text as one unwrapped line (no markup, no highlighting)."""
    console.print(text, markup=False, highlight=False, soft_wrap=True)
