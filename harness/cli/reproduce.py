"""`reproduce`: bench every suite the reproduction report's claims read, from the task files, derive
the per-run files some claims read (chapter5-runs.csv), and write its REPRODUCTION.md from that
bench: the whole thesis from an empty folder, or `--quick`, the cheap claims alone."""

from __future__ import annotations

from pathlib import Path

import typer

from poleharness.cli.console import out_console, say
from poleharness.errors import HarnessError


def suite_files(names: set[str], tasks: Path) -> list[Path]:
    """The task file of each suite named (a suite is named by its file's stem), found below
    `tasks`; a name with no file, or with two, is an error."""
    if not tasks.is_dir():
        raise HarnessError(f"no such tasks folder: {tasks}")
    found: dict[str, list[Path]] = {}
    for path in sorted(tasks.rglob("*.toml")):
        found.setdefault(path.stem, []).append(path)
    missing = sorted(n for n in names if n not in found)
    if missing:
        raise HarnessError(f"no task file below {tasks} for the suite(s) {', '.join(missing)}")
    twice = sorted(n for n in names if len(found[n]) > 1)
    if twice:
        raise HarnessError(f"more than one task file below {tasks} for {twice[0]}: "
                           f"{', '.join(map(str, found[twice[0]]))}")
    return [found[n][0] for n in sorted(names)]


def derive_files(claims: list, out: Path) -> None:
    """Write into the bench folder `out` the files the claims read beside the summaries (their
    selector's `file`); one no bench can make is an error."""
    from poleharness.analysis import chapter5_runs

    for name in sorted({str(c.rows["file"]) for c in claims if "file" in c.rows}):
        if name != chapter5_runs.FILE:
            raise HarnessError(f"no bench output makes {name}, which claim(s) "
                               f"{', '.join(c.id for c in claims if c.rows.get('file') == name)} read")
        chapter5_runs.write(chapter5_runs.runs(out), out / name)


def reproduce_command(
    quick: bool = typer.Option(False, "--quick", help="Only the cheap claims (the claims file's profile 'quick': "
                               "the suites that take minutes, not the chapter-3 comparison's 64,000 runs)."),
    tasks: Path = typer.Option(Path("tasks"), "--tasks", help="The folder of task files (a suite is its file's "
                                                              "stem)."),
    out: Path = typer.Option(Path("out/reproduction"), "--out", help="The bench's folder; REPRODUCTION.md is "
                                                                      "written in it. Resumable, as bench."),
    jobs: int | None = typer.Option(None, "--jobs", help="Worker processes (default: one per core)."),
) -> None:
    """Bench the suites the reproduction report's claims read (harness/reproduction_claims.toml)
    into --out, then write --out/REPRODUCTION.md from that bench alone. Every claim is judged
    on its reported and its held-out seeds, as in results/REPRODUCTION.md."""
    from poleharness.analysis.reproduction import claim_suites, in_profile, load_claims, load_profile, reproduction
    from poleharness.cli.bench import run_suites

    profile = load_profile("quick") if quick else None
    claims = in_profile(load_claims(), profile)
    run_suites(suite_files({s for c in claims for s in claim_suites(c)}, tasks), out, jobs)
    derive_files(claims, out)
    written = reproduction(out, out / "REPRODUCTION.md", source=str(out), suites=profile)
    say(out_console, f"wrote {written} ({len(claims)} claims)")
