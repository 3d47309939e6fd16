"""What a client may send `rig serve` without taking it down: a line that is not ASCII, a long
unparseable line, binary without a newline. The server answers in ASCII or closes, stays up, and
serves the next well-behaved controller."""

from __future__ import annotations

import socket

import pytest

from poleharness.budget import Budget
from poleharness.engine.run import execute
from poleharness.engine.setup import RunSpec
from poleharness.plugins.rig.protocol import shown
from poleharness.registry.manager import Registry


def hostile(address: str, payload: bytes) -> bytes:
    """Send `payload` to the server at `address` and read what it answers until it closes (or 2 s)."""
    host, port = address.removeprefix("tcp://").rsplit(":", 1)
    with socket.create_connection((host, int(port)), timeout=2.0) as conn:
        conn.sendall(payload)
        received = b""
        try:
            while chunk := conn.recv(4096):
                received += chunk
        except (TimeoutError, ConnectionResetError):
            pass
    return received


@pytest.mark.parametrize("payload", [b"\xff\n", "S 1 \u00e9\u20ac nope\n".encode(), b"garbage " * 20 + b"\n",
                                     bytes(range(256)) * 80])
def test_a_hostile_line_gets_an_ascii_reply_and_the_next_controller_is_served(serve, payload):
    server = serve(lockstep=True)
    answer = hostile(server.address, payload)
    assert answer.isascii() and answer.startswith(b"ERROR")
    spec = RunSpec(plant="rig-link", learner="linear", budget=Budget(max_trials=1, max_steps=20), seed=0,
                   plant_params={"address": server.address})
    document = execute(spec, Registry.load(strict=True), ["test"])
    assert document["stop_reason"] != "error" and document["trials"][0]["steps"] > 0


def test_a_quoted_line_is_ascii_and_cut_with_three_dots():
    assert shown("\xff\u20ac") == "'\\xff\\u20ac'"
    long = shown("x" * 100)
    assert long.isascii() and len(long) == 60 and long.endswith("...")
