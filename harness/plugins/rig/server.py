"""The rig's side of the link: `RigCore`, the protocol over the simulated rig (`rig` plant), and
`RigServer`, which serves it over TCP in real time (`poleharness rig serve`), a stand-in for the
hardware's interface board.

`RigCore` is transport-free: `receive(line)` handles one line from the controller and `tick()`
one sample period; both return the lines to send, each with a delay (an injected fault, or the
park's duration). In real time the server ticks every `dt` on its own clock; in lockstep (the
in-process `sim:` link, or `rig serve --lockstep`) the rig steps as soon as the command for its
latest sample arrives, so a run does not depend on the machine's timing.

A trial begun by CATCH (protocol version 3) runs the rig's own trial cycle of section 5.3.1 on
the simulated rig, the compiled phases of `poleharness.plugins.rig.cycle` (`RigCycle`):
hang, kick, swing and table E.1's catch, reported as PHASES, then S 0, the handed-over state, and
samples from there, as after RESET; a PARK in such a trial runs the park and the pause (PHASES,
then PARKED). In real time the rig's phases take their time (S 0 comes after the catch's samples'
duration, PARKED after the park's and the pause's); in lockstep none. A park the controller did
not ask for (watchdog, garbled line, the controller gone) runs the park program too, unreported.
A trial begun by RESET leaves the pendulum, after its park, hanging at rest mid-track (the next
CATCH starts from there, calibrated).

`Faults` injects the faults a controller must survive (for tests of controllers): samples
dropped, delayed or garbled, the connection dropped, the rig stopping for good, another protocol
version. They are indexed by the rig's samples over its life, from 0 (S 0 of the first trial).
"""

from __future__ import annotations

import math
import select
import socket
import threading
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import NamedTuple

from poleharness.errors import HarnessError
from poleharness.plugins.rig.cycle import PHASES, RigCycle
from poleharness.plugins.rig.physics import HAS_OUTPUT, LATCH, MEASURED
from poleharness.plugins.rig.protocol import (
    FLAG_CUTOUT,
    FLAG_LATE_COMMAND,
    VERSION,
    Aborted,
    Bye,
    Catch,
    Error,
    Heartbeat,
    Hello,
    Park,
    Parked,
    Phases,
    ProtocolError,
    Reset,
    Sample,
    Seed,
    Torque,
    parse,
    shown,
)
from poleharness.plugins.rig.rig import Rig

#: Periods without a command after which a streaming rig parks itself.
WATCHDOG_PERIODS = 10
#: Seconds between heartbeats from an idle rig.
HEARTBEAT_S = 0.5
#: Where the simulated rig's park program leaves it: the pendulum hanging at rest mid-track.
PARKED_STATE = (math.pi, 0.0, 0.0, 0.0)


@dataclass(frozen=True)
class Faults:
    """Faults to inject, by sample index (over the rig's life, from 0)."""

    drop: frozenset[int] = frozenset()
    delay: Mapping[int, float] = field(default_factory=dict)
    garble: frozenset[int] = frozenset()
    #: Drop the connection instead of sending this sample (the rig then serves the next one).
    disconnect: frozenset[int] = frozenset()
    #: Stop for good instead of sending this sample (the connection closes, nothing listens).
    stop_at: int | None = None
    #: The protocol version the rig speaks.
    version: int = VERSION


class Out(NamedTuple):
    line: str
    delay: float = 0.0


class RigCore:
    """The protocol state machine of one rig (see the module note and docs/rig-protocol.md)."""

    def __init__(self, plant: Rig, faults: Faults = Faults(), lockstep: bool = False,
                 watchdog: int = WATCHDOG_PERIODS, park_seconds: float = 0.0) -> None:
        self.plant, self.faults, self.lockstep = plant, faults, lockstep
        self.watchdog, self.park_seconds = watchdog, park_seconds
        self.step = type(plant).step_one
        self.step(PARKED_STATE, 0.0, plant.p.copy())  # compiled (or loaded) now, not at the first sample
        self.state: tuple = PARKED_STATE
        self.samples = 0  # samples produced over the rig's life: the index faults refer to
        self.greeted = self.streaming = self.hangup = self.stopped = False
        self.seq, self.command, self.torque, self.missed = 0, None, 0.0, 0
        self.cycle = RigCycle(plant)
        #: The trial under way was begun by CATCH (its park is the cycle's); the delay of its S 0, s.
        self.cycling, self.lead = False, 0.0
        self.counts = {"late_commands": 0, "garbled": 0, "parks": 0, "watchdog_parks": 0, "connections": 0}

    # --- connection ------------------------------------------------------------------------

    def connect(self) -> None:
        self.counts["connections"] += 1
        self.greeted = self.hangup = False
        self._park()

    def disconnect(self) -> None:
        self._park()

    def _park(self) -> list[Out]:
        """The park program: motor off, carriage to the centre, pendulum hanging at rest. In a
        trial begun by CATCH, the cycle's park and pause (`RigCycle.end`) on the simulated rig: the
        PHASES line reporting them, held back by their duration in real time; else nothing to say."""
        out: list[Out] = []
        if self.streaming:
            self.counts["parks"] += 1
            if self.cycling:
                post = self.cycle.end()
                out.append(Out(self._phases(post.samples, post.park).line(), self._duration(post.samples)))
                self.state = tuple(self.plant.p[MEASURED:MEASURED + 4])
            else:
                self.plant.p[HAS_OUTPUT] = 0.0  # hanging at rest mid-track: a CATCH starts there, calibrated
        if not self.cycling:
            self.state = PARKED_STATE
        self.streaming, self.cycling, self.command, self.torque = False, False, None, 0.0
        return out

    def _duration(self, samples: Mapping[str, int]) -> float:
        """How long the rig's own phases take: their samples' time in real time, none in lockstep."""
        return 0.0 if self.lockstep else sum(samples.values()) * self.plant.dt

    @staticmethod
    def _phases(samples: Mapping[str, int], end: str | None = None) -> Phases:
        return Phases(tuple((name, samples[name]) for name in PHASES if name in samples), end)

    def _catch(self) -> list[Out]:
        """CATCH: hang, kick, swing and catch (`RigCycle.begin`); S 0 at the hand-over, or ABORTED."""
        self._park()
        pre = self.cycle.begin()
        self.lead = self._duration(pre.samples)
        phases = Out(self._phases(pre.samples, pre.park).line(), self.lead)
        if pre.state is None:
            self.state = tuple(self.plant.p[MEASURED:MEASURED + 4])
            return [phases, Out(Aborted(pre.aborted).line())]
        self.state, self.seq, self.command, self.torque, self.missed = tuple(pre.state), 0, None, 0.0, 0
        self.streaming = self.cycling = True
        return [phases, *self._emit(Sample(0, self.state, 0))]

    def _hello(self) -> Hello:
        return Hello(self.faults.version, self.plant.dt, self.plant.torque_limit, self.plant.name)

    # --- messages --------------------------------------------------------------------------

    def receive(self, line: str) -> list[Out]:
        """Handle one line from the controller; the lines to send back."""
        try:
            msg = parse(line)
        except ProtocolError as exc:
            return self._garbled(f"garbled line {shown(line)}: {exc}")
        if not self.greeted:
            if not isinstance(msg, Hello):
                self.hangup = True
                return [Out(Error(f"expected HELLO {self._hello().line().split()[1]} first").line())]
            if msg.version != self.faults.version:
                self.hangup = True
                return [Out(Error(f"version: this rig speaks poleharness-rig {self.faults.version}, "
                                  f"the controller {msg.version}").line())]
            self.greeted = True
            return [Out(self._hello().line())]
        if isinstance(msg, Seed):
            if self.streaming:
                return self._garbled("SEED during a trial")
            return self._seed(msg.seed)
        if isinstance(msg, Catch):
            return self._catch()
        if isinstance(msg, Reset):
            if self.cycling:  # a RESET within a trial of the cycle: its park first (unreported)
                self._park()
            self.lead = 0.0
            self.state, self.seq, self.command, self.torque, self.missed = msg.state, 0, None, 0.0, 0
            self.streaming = True
            return self._emit(Sample(0, msg.state, 0))
        if isinstance(msg, Torque):
            if not self.streaming:
                return []  # a command after a park: stale
            if msg.seq == self.seq and self.command is None:
                self.command = msg.torque
                return self.tick() if self.lockstep else []
            self.counts["late_commands"] += msg.seq < self.seq
            return []
        if isinstance(msg, Park):
            return [*self._park(), Out(Parked("requested").line(), self.park_seconds)]
        if isinstance(msg, Heartbeat):
            return [Out(msg.line())]
        if isinstance(msg, Bye):
            self._park()
            self.hangup = True
            return []
        return self._garbled(f"unexpected {line.split(' ')[0]} from a controller")

    def _seed(self, seed: int) -> list[Out]:
        """The simulated rig remade with `rig_seed` = `seed` (its other parameters kept): the
        friction profile, drift and noise of another machine, a pure function of the seed."""
        if seed != self.plant.params["rig_seed"]:
            try:
                self.plant = type(self.plant)(**{**self.plant.params, "rig_seed": seed})
                self.cycle = RigCycle(self.plant)
            except HarnessError as exc:
                return [Out(Error(f"seed: {exc}").line())]
        return [Out(Seed(seed).line())]

    def _garbled(self, text: str) -> list[Out]:
        """A line that does not parse: refused; before HELLO the connection is closed (as any line
        before HELLO closes it), during a trial the rig parks."""
        self.counts["garbled"] += 1
        out = [Out(Error(text).line())]
        if not self.greeted:
            self.hangup = True
        if self.streaming:
            self._park()
            out.append(Out(Parked("garbled").line()))
        return out

    def tick(self) -> list[Out]:
        """One sample period: the rig steps under the command for its latest sample (or, if none
        came, the torque the DAC holds) and produces the next sample."""
        if not self.streaming:
            return []
        flags = 0
        if self.command is None:
            flags, self.missed = FLAG_LATE_COMMAND, self.missed + 1
        else:
            self.torque, self.missed = self.command, 0
        if self.missed >= self.watchdog:
            self.counts["watchdog_parks"] += 1
            self._park()
            return [Out(Parked("watchdog").line())]
        self.state = self.step(self.state, self.torque, self.plant.p)
        self.seq, self.command = self.seq + 1, None
        if self.plant.p[LATCH] != 0.0:
            flags |= FLAG_CUTOUT
        return self._emit(Sample(self.seq, self.state, flags))

    def _emit(self, sample: Sample) -> list[Out]:
        """Sample `sample` sent, unless a fault says otherwise."""
        n, f = self.samples, self.faults
        self.samples += 1
        if f.stop_at is not None and n >= f.stop_at:
            self.stopped = self.hangup = True
            self._park()
            return []
        if n in f.disconnect:
            self.hangup = True
            self._park()
            return []
        if n in f.drop:
            return []
        line = sample.line()
        if n in f.garble:
            line = line.replace(" ", " ?", 2)
        return [Out(line, f.delay.get(n, 0.0))]


class RigServer:
    """`RigCore` served over TCP, one controller at a time, in real time (or in lockstep).

    Bound on construction (`port=0` picks a free port: `address` tells it); `serve()` runs until
    `stop()`, a `Faults.stop_at`, or `connections` controllers have come and gone."""

    def __init__(self, core: RigCore, host: str = "127.0.0.1", port: int = 0, connections: int | None = None,
                 log: Callable[[str], None] | None = None) -> None:
        self.core, self.connections, self.log = core, connections, log or (lambda text: None)
        self.listener = socket.create_server((host, port))
        self.host, self.port = self.listener.getsockname()[:2]
        self._stop = threading.Event()
        self.served = 0

    @property
    def address(self) -> str:
        return f"tcp://{self.host}:{self.port}"

    def stop(self) -> None:
        self._stop.set()

    def serve(self) -> None:
        try:
            while not self._stop.is_set() and not self.core.stopped:
                ready, _, _ = select.select([self.listener], [], [], 0.05)
                if not ready:
                    continue
                conn, peer = self.listener.accept()
                self.log(f"controller connected from {peer[0]}:{peer[1]}")
                try:
                    self._handle(conn)
                finally:
                    if self.core.stopped:  # closed before the connection: a controller reconnecting at once is refused
                        self.listener.close()
                    conn.close()
                    self.served += 1
                    self.log("controller gone" + ("; the rig stops" if self.core.stopped else ""))
                if self.connections is not None and self.served >= self.connections:
                    break
        finally:
            self.listener.close()

    def start(self) -> threading.Thread:
        """`serve()` in a daemon thread (tests and benchmarks)."""
        thread = threading.Thread(target=self.serve, name="rig-server", daemon=True)
        thread.start()
        return thread

    def _handle(self, conn: socket.socket) -> None:
        core, dt = self.core, self.core.plant.dt
        conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        conn.setblocking(False)
        core.connect()
        buffer = bytearray()
        outbox: list[tuple[float, str]] = []  # (when to send, line)
        next_tick = math.inf
        heartbeat, beats = time.perf_counter() + HEARTBEAT_S, 0

        def queue(outs: list[Out], now: float) -> None:
            for out in outs:  # first in, first out, as on a wire: a line held back holds back those after it
                outbox.append((max(now + out.delay, outbox[-1][0] if outbox else now), out.line))

        while not self._stop.is_set():
            now = time.perf_counter()
            wake = min(next_tick if core.streaming and not core.lockstep else math.inf,
                       outbox[0][0] if outbox else math.inf,
                       heartbeat if not core.streaming else math.inf)
            ready, _, _ = select.select([conn], [], [], max(0.0, min(wake - now, 0.05)))
            now = time.perf_counter()
            if ready:
                try:
                    data = conn.recv(4096)
                except BlockingIOError:
                    data = None
                except OSError:
                    data = b""
                if data == b"":
                    break
                if data:
                    buffer += data
                    while (end := buffer.find(b"\n")) >= 0 or len(buffer) >= 512:
                        cut = end if end >= 0 else 511
                        raw = bytes(buffer[:cut]).rstrip(b"\r").decode("ascii", "replace")
                        del buffer[:cut + 1]
                        was_streaming = core.streaming
                        queue(core.receive(raw), now)
                        if core.streaming and (not was_streaming or raw.startswith(("RESET", "CATCH"))):
                            next_tick = now + core.lead + dt  # after a CATCH, from the hand-over
            if core.streaming and not core.lockstep and now >= next_tick:
                queue(core.tick(), now)
                next_tick += dt
                if next_tick < now:  # more than a period behind: a stalled server skips, it does not burst
                    next_tick = now + dt
            if not core.streaming and now >= heartbeat:
                beats += 1
                queue([Out(Heartbeat(beats).line())], now)
                heartbeat = now + HEARTBEAT_S
            try:
                while outbox and outbox[0][0] <= now:
                    conn.setblocking(True)
                    # ASCII whatever a reply quotes (messages quote through `shown`; any other text escaped)
                    conn.sendall((outbox.pop(0)[1] + "\n").encode("ascii", "backslashreplace"))
                    conn.setblocking(False)
            except OSError:
                break
            if core.hangup:
                break
        core.disconnect()
