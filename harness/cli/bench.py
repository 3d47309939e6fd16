"""`bench`: suites of training and control runs from task files, resumable, on processes here or a Dask cluster."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import typer

from poleharness.cli.console import err_console, out_console, print_json, say
from poleharness.cli.context import command_line, load_registry
from poleharness.cli.progress import progress_bar
from poleharness.errors import HarnessError


def bench_command(
    target: Path = typer.Argument(..., help="A suite file (TOML; every key in docs/suites.md) or a folder of them, "
                                            "e.g. tasks/training."),
    out: Path = typer.Option(Path("out/bench"), "--out", help="Folder for runs/, summaries/ and summary.csv."),
    seeds: int | None = typer.Option(None, "--seeds", help="Seeds per configuration, overriding the files' (default "
                                                           "5)."),
    jobs: int | None = typer.Option(None, "--jobs", help="Jobs in flight at once: worker processes (default: one per "
                                       "core), or with --executor dask jobs on the cluster (default: twice its "
                                       "threads)."),
    reuse_stale: bool = typer.Option(False, "--reuse-stale", help="Reuse finished runs even when their plugins' "
                                                                  "versions or the harness's code changed since."),
    executor: str = typer.Option("processes", "--executor", help="Where the jobs run: 'processes' (worker processes "
                                 "here) or 'dask' (an existing Dask cluster, --address; see docs/dask.md)."),
    address: str | None = typer.Option(None, "--address", help="The Dask scheduler for --executor dask, "
                                                               "tcp://HOST:PORT."),
    as_json: bool = typer.Option(False, "--json", help="Print a JSON summary of what was run."),
    check: bool = typer.Option(False, "--check", help="Check the suite files without running them: read, names "
                               "resolved, every job planned; print what would run and create nothing (exit 0, "
                               "2 for a bad file, 1 when a plugin's code fails to set a job up)."),
) -> None:
    """Run suites of training and control runs; resumable (finished runs are not redone, failed
    ones are retried) and shareable (bench processes on one --out compute each run once).
    Writes summary.csv, control-summary.csv and, if a job failed, failures.csv (exit code 1).
    Suite files and every key they take: docs/suites.md."""
    from poleharness.bench.suite import discover, load

    if seeds is not None and seeds < 1:
        raise HarnessError(f"--seeds must be positive, got {seeds}")
    run_suites([*discover(target)], out, jobs, executor, address, reuse_stale, as_json, check,
               lambda path: load(path, seeds))


def run_suites(paths: list[Path], out: Path, jobs: int | None, executor: str = "processes",
               address: str | None = None, reuse_stale: bool = False, as_json: bool = False, check: bool = False,
               load: Callable[[Path], list] | None = None) -> None:
    """Bench the suite files `paths` into `out` (`bench`'s work, for `reproduce` too): every job
    planned first, then run with a progress bar; exit code 1 when a job failed."""
    from poleharness.bench.executors import check_executor, executors
    from poleharness.bench.plan import plan
    from poleharness.bench.runner import run_planned
    from poleharness.bench.suite import load as load_suite
    from poleharness.results import ensure_out_dir

    if jobs is not None and jobs < 1:
        raise HarnessError(f"--jobs must be positive, got {jobs}")
    check_executor(executor, address)
    files = {path: (load or load_suite)(path) for path in paths}
    all_jobs = [job for file_jobs in files.values() for job in file_jobs]
    registry = load_registry()
    planned = plan(all_jobs, registry, out)  # every job checked before --out is created
    if check:
        from poleharness.bench.preview import preview

        found = preview(files, planned)
        for line in found.failures():
            say(err_console, line)
        if as_json:
            print_json(found.to_dict())
        else:
            say(out_console, "\n".join(found.lines()))
        raise typer.Exit(1 if found.failing else 0)
    # a scheduler is reached before --out is created, too
    needs = [provider for p in planned for provider in p.providers]
    with executors(executor, address, registry, needs) as where, progress_bar("runs") as progress:
        ensure_out_dir(out)
        if executor != "processes":
            say(err_console, f"bench: running on the {where.describe()}")
        bar = progress.add_task("bench", total=len({p.run_id for p in planned}), status="")
        notes = {"reused": " (done before)", "other": " (done by another bench)", "failed": " FAILED", "ran": ""}

        def on_done(p, status: str) -> None:
            progress.update(bar, advance=1, status=f"{p.subject} {p.job.entry_label} seed "
                                                   f"{p.job.spec.seed}{notes[status]}")

        result = run_planned(planned, registry, out, command_line(), jobs, on_done,
                             lambda m: say(err_console, f"bench: {m}"), reuse_stale, where)
    for failure in result.failures:
        say(err_console, f"failed: {failure.line(out)}")
    if as_json:
        print_json(result.to_dict(len(all_jobs)))
    else:
        say(out_console, result.sentence(len(all_jobs), out))
    if result.failures:
        raise typer.Exit(1)
