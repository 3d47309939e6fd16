"""The rig tests' fixture: a simulated rig served on loopback."""

from __future__ import annotations

import pytest

from poleharness.plugins.rig.rig import Rig
from poleharness.plugins.rig.server import Faults, RigCore, RigServer

NO_FAULTS = Faults()


@pytest.fixture
def serve():
    """Start a rig server on 127.0.0.1 (a free port) in a thread; stopped after the test."""
    servers = []

    def start(faults: Faults = NO_FAULTS, lockstep: bool = False, **rig_params) -> RigServer:
        server = RigServer(RigCore(Rig(**rig_params), faults, lockstep=lockstep), "127.0.0.1", 0)
        server.start()
        servers.append(server)
        return server

    yield start
    for server in servers:
        server.stop()
