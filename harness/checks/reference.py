"""Reference runs (`results/reference-runs.json`): a few short runs whose outcome, to the last bit,
says whether this machine's floating-point environment is the one the shipped results hold in.

Each entry is a plain spec (a control run's plant, learner, seed, parameters and budget, or a
training run's task, network and optimizer) and its expected outcome: the stop reason, the
metrics that are a function of the run (every wall- or CPU-time metric left out) and a digest of
every trial (steps, simulated seconds, flops, policy) or of the training curve and the final
weights. `poleharness check reference` runs them here and names each run that differs; where
`poleharness.numerics` pinned the environment, every run must equal the file.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from poleharness.budget import Budget
from poleharness.engine.run import execute
from poleharness.engine.setup import RunSpec
from poleharness.engine.train import TrainSpec, train
from poleharness.errors import HarnessError
from poleharness.numerics import environment
from poleharness.registry.manager import Registry
from poleharness.results import atomic_write, canonical_json, parse

SCHEMA = "poleharness/reference-runs"
#: The shipped file, beside the results it vouches for.
SHIPPED = Path(__file__).resolve().parents[2] / "results" / "reference-runs.json"
#: Metrics that measure the machine's speed, not the run.
TIMING = frozenset({"wall_s", "cpu_s", "learning_s", "rig_s"})
#: Files larger than this are not reference files (they are read whole).
MAX_BYTES = 1 << 20


def spec_of(entry: Mapping[str, Any]) -> RunSpec | TrainSpec:
    """The plain spec an entry names (`{"kind": "control"|"training", "spec": {...}}`)."""
    fields = dict(entry["spec"])
    if entry["kind"] == "control":
        return RunSpec(**{**fields, "budget": Budget(**fields["budget"])})
    return TrainSpec(**fields)


def _digest(value: Any) -> str:
    return "sha256:" + hashlib.sha256(canonical_json({"v": value}).encode()).hexdigest()[:32]


def outcome(document: Mapping[str, Any]) -> dict[str, Any]:
    """What a reference run must reproduce of its result document (module docstring)."""
    metrics = {k: v for k, v in document["metrics"].items() if k not in TIMING}
    kept = {"stop_reason": document["stop_reason"], "metrics": metrics}
    if "trials" in document:
        kept["trials"] = _digest(document["trials"])
    else:
        kept["iterations"] = document["iterations"]
        kept["curve"] = _digest(document["curve"])
        kept["weights"] = _digest(document["weights"])
    return kept


def run_entry(entry: Mapping[str, Any], registry: Registry) -> dict[str, Any]:
    """Run one entry here and return its outcome."""
    spec = spec_of(entry)
    command = ["poleharness", "check", "reference"]
    document = train(spec, registry, command) if isinstance(spec, TrainSpec) else execute(spec, registry, command)
    return outcome(document)


def differences(expected: Mapping[str, Any], got: Mapping[str, Any]) -> list[str]:
    """The fields of an outcome that differ, as `metrics.flops: 123 != 456` (file first)."""
    found = []
    for key in sorted(set(expected) | set(got)):
        want, have = expected.get(key), got.get(key)
        if isinstance(want, dict) and isinstance(have, dict):
            found += [f"{key}.{k}: {want.get(k)!r} != {have.get(k)!r}" for k in sorted(set(want) | set(have))
                      if want.get(k) != have.get(k)]
        elif want != have:
            found.append(f"{key}: {want!r} != {have!r}")
    return found


def load(path: Path) -> dict[str, Any]:
    """A reference file, checked for its shape (one line naming the file otherwise)."""
    try:
        if path.stat().st_size > MAX_BYTES:
            raise HarnessError(f"{path}: larger than {MAX_BYTES} bytes, not a reference-runs file")
        data = parse(path.read_bytes())
    except OSError as exc:
        raise HarnessError(f"{path}: cannot read ({exc.strerror})") from None
    except ValueError as exc:
        raise HarnessError(f"{path}: not JSON ({exc})") from None
    if not isinstance(data, dict) or data.get("schema") != SCHEMA or not isinstance(data.get("runs"), list):
        raise HarnessError(f"{path}: not a reference-runs file (schema {SCHEMA!r} with a list of runs)")
    for entry in data["runs"]:
        if not (isinstance(entry, dict) and isinstance(entry.get("name"), str) and entry.get("kind") in
                ("control", "training") and isinstance(entry.get("spec"), dict)
                and isinstance(entry.get("expected"), dict)):
            raise HarnessError(f"{path}: each run needs a name, a kind (control or training), a spec and expected")
    return data


def check(path: Path, registry: Registry, names: tuple[str, ...] = (),
          on_run: Callable[[str], None] | None = None) -> dict[str, Any]:
    """Run the file's reference runs (or those `names`) here: per run equal or its differences,
    with this environment's (`numerics.environment`)."""
    data = load(path)
    entries = [e for e in data["runs"] if not names or e["name"] in names]
    unknown = sorted(set(names) - {e["name"] for e in data["runs"]})
    if unknown:
        raise HarnessError(f"{path}: no reference run {', '.join(map(repr, unknown))} "
                           f"(it has {', '.join(e['name'] for e in data['runs'])})")
    runs = []
    for entry in entries:
        if on_run is not None:
            on_run(entry["name"])
        try:
            got = run_entry(entry, registry)
        except (TypeError, KeyError) as exc:
            raise HarnessError(f"{path}: run {entry['name']!r} has a malformed spec ({exc})") from None
        found = differences(entry["expected"], got)
        runs.append({"name": entry["name"], "equal": not found, "differences": found, "outcome": got})
    return {"file": str(path), "numerics": environment(), "reference_numerics": data.get("numerics"),
            "equal": all(r["equal"] for r in runs), "runs": runs}


def rewrite(path: Path, registry: Registry, on_run: Callable[[str], None] | None = None) -> dict[str, Any]:
    """Recompute every run's expected outcome here and write the file (only where pinned: the
    file is the reference environment's)."""
    if not environment()["pinned"]:
        raise HarnessError("the reference runs are rewritten only in the pinned environment (poleharness numerics)")
    data = load(path)
    for entry in data["runs"]:
        if on_run is not None:
            on_run(entry["name"])
        entry["expected"] = run_entry(entry, registry)
    data["numerics"] = environment()
    atomic_write(path, json.dumps(data, indent=2) + "\n")
    return data
