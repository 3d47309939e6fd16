"""The import rule of pyproject.toml (import-linter, run by .ci/run): every core module sits in
one layer and in the plugin ban, so a new module cannot escape the contracts; and the contracts
catch what they forbid (a core module made to import a plugin, in a copy of the package)."""

from __future__ import annotations

import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

from helpers.paths import ROOT

HARNESS = ROOT / "harness"
CONTRACTS = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["importlinter"]["contracts"]
LINT = Path(sys.executable).with_name("lint-imports")


def core_modules() -> set[str]:
    """Every module and package directly under poleharness, the built-in plugins apart."""
    names = {p.stem for p in HARNESS.glob("*.py") if p.stem != "__init__"}
    names |= {p.name for p in HARNESS.iterdir() if (p / "__init__.py").exists() and p.name != "plugins"}
    return {f"poleharness.{n}" for n in names}


def contract(kind: str, name_starts: str) -> dict:
    return next(c for c in CONTRACTS if c["type"] == kind and c["name"].startswith(name_starts))


def covered(listed: set[str]) -> set[str]:
    """The core modules `listed` covers (a package, or every one of its submodules named)."""
    found = {m for m in listed if m.count(".") == 1}
    packages = {m.rsplit(".", 1)[0] for m in listed if m.count(".") == 2}
    return found | packages


def test_every_core_module_is_in_exactly_one_layer():
    layers = [[m.strip() for m in layer.split(":")] for layer in contract("layers", "The internals")["layers"]]
    listed = [m for layer in layers for m in layer]
    assert len(listed) == len(set(listed)), "a module is in two layers"
    assert covered(set(listed)) == core_modules()


def test_every_core_module_is_banned_from_importing_plugins():
    ban = contract("forbidden", "The core never imports a plugin")
    assert ban["forbidden_modules"] == ["poleharness.plugins"]
    assert set(ban["source_modules"]) == core_modules()


def test_the_contracts_hold_and_catch_a_core_module_importing_a_plugin(tmp_path):
    kept = subprocess.run([str(LINT)], cwd=ROOT, capture_output=True, text=True)
    assert kept.returncode == 0, kept.stdout[-2000:]
    copy = tmp_path / "poleharness"
    shutil.copytree(HARNESS, copy, ignore=shutil.ignore_patterns("__pycache__"))
    (copy / "stats.py").write_text((copy / "stats.py").read_text() + "\nfrom poleharness.plugins.plants import barto\n")
    shutil.copy(ROOT / "pyproject.toml", tmp_path / "pyproject.toml")
    broken = subprocess.run([str(LINT)], cwd=tmp_path, capture_output=True, text=True,
                            env={"PYTHONPATH": str(tmp_path), "PATH": ""})
    assert broken.returncode == 1
    assert "poleharness.stats is not allowed to import poleharness.plugins" in broken.stdout
