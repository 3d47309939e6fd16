"""`list`, `show` and `plugins`: what the registered plugins provide, one entry's parameters and
presets, and each plugin's status."""

from __future__ import annotations

from typing import Any

import typer

from poleharness.cli.console import new_table, out_console, print_json, say
from poleharness.cli.context import load_registry
from poleharness.errors import HarnessError, close_matches
from poleharness.preset import declared
from poleharness.registry.entries import KINDS


def list_command(
    kind: str | None = typer.Argument(None, help="plants, learners, optimizers, tasks or decoders (all when omitted)."),
    as_json: bool = typer.Option(False, "--json", help="Print JSON."),
) -> None:
    """List what the plugins provide: name, kind, providing plugin and version, description."""
    if kind is not None and kind not in KINDS:
        raise HarnessError(f"unknown kind {kind!r}{close_matches(kind, KINDS)}; known: {', '.join(KINDS)}")
    registry = load_registry()
    rows = [
        {"name": e.name, "kind": k, "plugin": e.plugin.name, "distribution": e.plugin.distribution,
         "version": e.plugin.version, "description": e.description, **({"conflict": True} if len(found) > 1 else {})}
        for k in ([kind] if kind else KINDS)
        for found in (registry.providers(k, n) for n in registry.names(k))
        for e in found
    ]
    if as_json:
        print_json(rows)
        return
    table = new_table("name", "kind", "plugin", "version", "description")
    for r in rows:
        description = r["description"]
        if r.get("conflict"):
            description = f"CONFLICT (see `poleharness plugins`): {description}"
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


def show_command(
    kind: str = typer.Argument(..., help="plants, learners, optimizers, tasks or decoders (or the singular)."),
    name: str = typer.Argument(..., help="The name, as `poleharness list` shows it."),
    as_json: bool = typer.Option(False, "--json", help="Print JSON."),
) -> None:
    """Describe one plant, learner, optimizer, task or decoder: its plugin, description and parameters."""
    kinds = {k: k for k in KINDS} | {k[:-1]: k for k in KINDS}
    if kind not in kinds:
        raise HarnessError(f"unknown kind {kind!r}{close_matches(kind, kinds)}; known: {', '.join(KINDS)}")
    entry = load_registry().entry(kinds[kind], name)
    params = [
        {"name": p.name, "default": p.default, "type": p.kind.__name__, "allowed": _allowed(p), "doc": p.doc,
         "source": p.source}
        for p in entry.obj.parameters
    ]
    presets = {k: dict(v) for k, v in declared(entry.obj).items()}
    info = {"name": entry.name, "kind": entry.kind, "plugin": entry.plugin.name,
            "distribution": entry.plugin.distribution,
            "version": entry.plugin.version, "description": entry.obj.description.strip(), "parameters": params,
            "presets": presets}
    if entry.kind == "decoders":
        info["boxes"] = entry.obj.n_boxes
    if as_json:
        print_json(info)
        return
    say(out_console, f"{entry.name} ({entry.kind[:-1]}, plugin {entry.plugin.name}, {entry.plugin.distribution} "
                     f"{entry.plugin.version})")
    say(out_console, info["description"])
    if params:
        names = sorted(presets)
        columns = ("parameter", "default", "source", *(f"preset {n}" for n in names), "type", "allowed", "meaning")
        table = new_table(*columns)
        for p in params:
            given = [repr(presets[n][p["name"]]) if p["name"] in presets[n] else "" for n in names]
            table.add_row(p["name"], repr(p["default"]), p["source"], *given, p["type"], p["allowed"], p["doc"])
        out_console.print(table)
    for n in sorted(presets):
        changed = ", ".join(f"{k}={v!r}" for k, v in presets[n].items()) or "the defaults (they already follow it)"
        say(out_console, f"--preset {n}: {changed}")


def plugins_command(as_json: bool = typer.Option(False, "--json", help="Print JSON.")) -> None:
    """Show the plugins: distributions, versions and status (ok; disabled; failed, with why; the
    entries skipped and why; name conflicts with every provider; notes). Works even under
    --strict-plugins: it reports problems rather than stopping at the first."""
    rows = load_registry(strict=False).plugin_rows()
    if as_json:
        print_json(rows)
        return
    table = new_table("plugin", "distribution", "version", "module", "status")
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
    def entry(item: dict[str, Any]) -> str:
        return item["kind"][:-1] + ("" if item["name"] is None else f" {item['name']!r}")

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
