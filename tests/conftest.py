"""Shared fixtures: the real registry and an in-process CLI runner (the rig tests' loopback rig
server: tests/plugins/rig/conftest.py)."""

from __future__ import annotations

import json
from dataclasses import dataclass

import pytest
from hypothesis import settings

from poleharness.cli.app import main
from poleharness.registry.manager import Registry

# numba compiles on first call, so a first example can take far longer than later ones.
settings.register_profile("poleharness", deadline=None)
settings.load_profile("poleharness")


@dataclass
class CliResult:
    code: int
    out: str
    err: str

    def json(self):
        return json.loads(self.out)


@pytest.fixture(scope="session")
def registry() -> Registry:
    return Registry.load(strict=True)


@pytest.fixture
def cli(capsys, monkeypatch):
    """Run `poleharness ARGS...` in process; returns exit code, stdout and stderr."""
    monkeypatch.delenv("POLEHARNESS_STRICT_PLUGINS", raising=False)

    def run(*args: str) -> CliResult:
        code = main(list(args))
        captured = capsys.readouterr()
        return CliResult(code, captured.out, captured.err)

    return run
