"""`numerics`: the floating-point environment results computed here record, and its pin as assignments."""

from __future__ import annotations

import typer

from poleharness.cli.console import out_console, print_json, say


def numerics_command(
    env: bool = typer.Option(False, "--env", help="Print the pin as NAME=VALUE assignments (for `env $(poleharness "
                                                  "numerics --env) dask worker ...`)."),
    as_json: bool = typer.Option(False, "--json", help="Print JSON."),
) -> None:
    """The floating-point environment results computed here record (README, Reproducibility): numpy's
    dispatch targets, the OpenBLAS cores, and whether they are pinned to the shipped results' own."""
    import os

    from poleharness.numerics import NUMPY_VARIABLE, OPENBLAS_VARIABLE, environment

    if env:
        pin = (NUMPY_VARIABLE, OPENBLAS_VARIABLE)
        out_console.print(" ".join(f"{k}={os.environ[k]}" for k in pin if k in os.environ),
                          soft_wrap=True)
        return
    info = environment()
    if as_json:
        print_json(info)
        return
    for key, value in info.items():
        say(out_console, f"{key}: {', '.join(value) if isinstance(value, list) else value}")
