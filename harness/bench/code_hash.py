"""The hash of the installed harness's own code, by which bench tells a finished run made by
other code (a stale run, rerun unless `--reuse-stale`) and a Dask worker tells a client whose
code differs from its own."""

from __future__ import annotations

import hashlib
import importlib.util
from functools import cache
from pathlib import Path


@cache
def code_hash() -> str:
    """A hash of the installed harness's own code: every .py file and schema of `poleharness`
    and of its built-in plugins (`poleharness.plugins`), whatever the installation's layout.
    Computed once per process."""
    digest = hashlib.sha256()
    seen: set[Path] = set()
    for label, package in (("plugins", "poleharness.plugins"), ("core", "poleharness")):
        spec = importlib.util.find_spec(package)  # finds, without importing, the built-in plugins
        for root in map(Path, spec.submodule_search_locations or ()):
            for path in sorted([*root.rglob("*.py"), *root.glob("schemas/*.json")]):
                real = path.resolve()
                if real not in seen:
                    seen.add(real)
                    digest.update(f"{label}/{path.relative_to(root).as_posix()}\0".encode())
                    digest.update(real.read_bytes())
    return digest.hexdigest()[:16]
