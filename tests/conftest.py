"""Shared fixtures: the real registry, an in-process CLI runner and a loopback rig server."""

from __future__ import annotations

import json
from dataclasses import dataclass

import pytest
from hypothesis import settings

from poleharness.cli.app import main
from poleharness.numerics import environment
from poleharness.checks.reference import SHIPPED, load as load_reference
from poleharness.plugins.rig.server import Faults, RigCore, RigServer
from poleharness.plugins.rig.rig import Rig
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


def shipped_numerics() -> bool:
    """Whether this process computes in the floating-point environment the shipped results were
    computed in: `poleharness.numerics` pinned it, with the numerical packages of the reference
    runs (results/reference-runs.json). Only then can a long run be expected to give the shipped
    trials to the last bit; elsewhere tests check what still holds (the same run twice is the same)."""
    here, reference = environment(), load_reference(SHIPPED)["numerics"]
    return here["pinned"] and all(here[k] == reference[k] for k in ("machine", "numpy", "scipy", "numba"))


#: Marks a test that compares a long run with values pinned to the last bit: it runs wherever the
#: pin holds (poleharness.numerics), and skips only where it cannot (another architecture, a CPU
#: without x86-64-v3, POLEHARNESS_NATIVE_NUMERICS=1).
pinned_numerics = pytest.mark.skipif(not shipped_numerics(), reason="numerics not pinned here (poleharness numerics)")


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


@pytest.fixture
def serve():
    """Start a rig server on 127.0.0.1 (a free port) in a thread; stopped after the test."""
    servers = []

    def start(faults: Faults = Faults(), lockstep: bool = False, **rig_params) -> RigServer:
        server = RigServer(RigCore(Rig(**rig_params), faults, lockstep=lockstep), "127.0.0.1", 0)
        server.start()
        servers.append(server)
        return server

    yield start
    for server in servers:
        server.stop()
