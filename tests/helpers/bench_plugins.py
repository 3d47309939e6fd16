"""What the bench and Dask tests share: the optimizers of a fake third-party distribution (its
module's source, for `plugin_factory.install_fake_plugin`) and waiting for a condition."""

from __future__ import annotations

import time

# Optimizers of a fake third-party distribution. `slow` waits for the file $PH_BARRIER (if set),
# sleeps $PH_SLEEP seconds, then waits while the file $PH_HOLD exists (at most 60 s), and appends a
# line naming its process and start weights to $PH_COUNTER (if set): one line per computation.
OPTIMIZERS = """
import os, time
from poleharness import hookimpl
from poleharness.optimizer import Optimizer
from poleharness.plugins.optimizers.gd import GradientDescent

class Boom(Optimizer):
    name = "boom"
    description = "raises"

    def iterate(self, objective, w0):
        raise RuntimeError("boom from the plugin")
        yield

class Die(Optimizer):
    name = "die"
    description = "takes its process down"

    def iterate(self, objective, w0):
        os._exit(3)
        yield

class Slow(Optimizer):
    name = "slow"
    description = "one evaluation, slowly"

    def iterate(self, objective, w0):
        barrier = os.environ.get("PH_BARRIER")
        while barrier and not os.path.exists(barrier):
            time.sleep(0.02)
        time.sleep(float(os.environ.get("PH_SLEEP", "0")))
        hold, until = os.environ.get("PH_HOLD"), time.monotonic() + 60
        while hold and os.path.exists(hold) and time.monotonic() < until:
            time.sleep(0.02)
        if os.environ.get("PH_COUNTER"):
            with open(os.environ["PH_COUNTER"], "a") as handle:
                handle.write(f"{os.getpid()} {w0.tobytes().hex()}\\n")
        yield w0, objective.f(w0)

class Bumpy(GradientDescent):
    name = "bumpy"
    description = "gradient descent from a plugin whose version changes"

class Fragile(GradientDescent):
    name = "fragile"
    description = "cannot even be configured"

    def __init__(self, **overrides):
        raise ValueError("bad init")

@hookimpl
def register_optimizers(register):
    for cls in (Boom, Die, Slow, Bumpy, Fragile):
        register(cls)
"""


def until(condition, timeout: float, what: str):
    """`condition()` once it is true (polled every 50 ms), or an AssertionError naming `what` after
    `timeout` seconds."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = condition()
        if value:
            return value
        time.sleep(0.05)
    raise AssertionError(f"timed out waiting for {what}")
