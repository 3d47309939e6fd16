"""The rig link's line protocol, version 3 (docs/rig-protocol.md is its specification).

One message a line: ASCII, fields separated by single spaces, ended by "\\n" (a "\\r" before it is
dropped), at most `MAX_LINE` bytes. Numbers are decimal: floats as Python's `repr` writes them
(the shortest text that reads back to the same double, so a state survives the link to the last
bit; "nan" and "inf" are refused), integers without sign or point.

Controller -> rig: HELLO, SEED, RESET, CATCH (a trial by the rig's own cycle), T (a torque
command), PARK, HB (heartbeat), BYE.
Rig -> controller: HELLO (the answer), SEED (its echo), PHASES (the samples of the rig's own
phases), ABORTED (its catch failed), S (a sample), PARKED, HB, ERROR.
Version 2 added SEED (version 1 had no way to give a simulated rig the run's seed); version 3
added CATCH, PHASES and ABORTED (the trial cycle of section 5.3.1 run by the rig).

This module only formats and parses; `poleharness.plugins.rig.server` is the rig's side and
`poleharness.plugins.rig.link` the controller's.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

from poleharness.errors import HarnessError
from poleharness.plant import SessionLost

PROTOCOL = "poleharness-rig"
VERSION = 3
#: The longest line either side accepts, bytes (its end included).
MAX_LINE = 512
#: Sample flags: the hardware cut-out has tripped (the motor is off); the command for the previous
#: sample missed its period (the DAC held the torque before it).
FLAG_CUTOUT, FLAG_LATE_COMMAND = 1, 2
#: Why the rig parked: asked to (PARK), no command for `watchdog` periods, a garbled command, the
#: controller went away.
PARK_REASONS = ("requested", "watchdog", "garbled", "disconnected")

_INT = re.compile(r"0|[1-9][0-9]{0,17}")
_FLOAT = re.compile(r"[-+]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][-+]?[0-9]+)?")


class ProtocolError(ValueError):
    """A line that is not a message of this protocol (a garbled line)."""


class LinkLost(ConnectionError):
    """The link is gone: the peer closed it, or a send or receive failed."""


class LinkFailed(SessionLost):
    """The link was lost and could not be re-established: the plant's `SessionLost`, so the run
    stops (stop_reason "link") with this reason, the trials so far kept."""


def number(text: str) -> float:
    """A finite float field."""
    if not _FLOAT.fullmatch(text):
        raise ProtocolError(f"not a number: {text!r}")
    value = float(text)
    if not math.isfinite(value):
        raise ProtocolError(f"not a finite number: {text!r}")
    return value


def count(text: str) -> int:
    """A non-negative integer field."""
    if not _INT.fullmatch(text):
        raise ProtocolError(f"not a non-negative integer: {text!r}")
    return int(text)


def fmt(value: float) -> str:
    return repr(float(value))


# --- messages ----------------------------------------------------------------------------------


@dataclass(frozen=True)
class Hello:
    """Either side's greeting: the controller's names the version it speaks; the rig's answer also
    carries its sample period, torque limit and name."""

    version: int
    dt: float | None = None
    torque_limit: float | None = None
    rig: str | None = None

    def line(self) -> str:
        extra = ""
        if self.dt is not None:
            extra = f" dt={fmt(self.dt)} torque_limit={fmt(self.torque_limit)} rig={self.rig}"
        return f"HELLO {PROTOCOL} {self.version}{extra}"


@dataclass(frozen=True)
class Seed:
    """The seed of a simulated rig's imperfections (its `rig_seed`: friction profile, drift,
    sensor noise), sent after HELLO; the rig echoes it when it has taken it (a real rig echoes it
    and ignores the value)."""

    seed: int

    def line(self) -> str:
        return f"SEED {self.seed}"


@dataclass(frozen=True)
class Reset:
    """Start a trial at `state` (a simulated rig starts there; a real one catches the pendulum and
    starts streaming when the learner's phase begins)."""

    state: tuple[float, float, float, float]

    def line(self) -> str:
        return "RESET " + " ".join(fmt(v) for v in self.state)


@dataclass(frozen=True)
class Catch:
    """Start a trial by the rig's own cycle (section 5.3.1): it catches the pendulum, reports its
    phases (PHASES) and streams from the hand-over (S 0), or reports ABORTED."""

    def line(self) -> str:
        return "CATCH"


@dataclass(frozen=True)
class Phases:
    """The samples of the phases the rig ran on its own (after CATCH: hang, kick, swing, catch; after
    PARK in such a trial: park, pause), in order, and how a park ended (`end`: rest, timeout,
    cut-out), if one ran."""

    samples: tuple[tuple[str, int], ...]
    end: str | None = None

    def line(self) -> str:
        fields = [f"{name}={n}" for name, n in self.samples] + ([f"end={self.end}"] if self.end else [])
        return " ".join(["PHASES", *fields])


@dataclass(frozen=True)
class Aborted:
    """The rig's own catch failed (the reason); it has parked (its PHASES said how long it took)."""

    text: str

    def line(self) -> str:
        return "ABORTED " + " ".join(self.text.split())


@dataclass(frozen=True)
class Torque:
    """The torque command for sample `seq`, N m."""

    seq: int
    torque: float

    def line(self) -> str:
        return f"T {self.seq} {fmt(self.torque)}"


@dataclass(frozen=True)
class Sample:
    """Sample `seq` of the trial under way: the measured state and the flags."""

    seq: int
    state: tuple[float, float, float, float]
    flags: int = 0

    def line(self) -> str:
        return f"S {self.seq} " + " ".join(fmt(v) for v in self.state) + f" {self.flags}"


@dataclass(frozen=True)
class Park:
    def line(self) -> str:
        return "PARK"


@dataclass(frozen=True)
class Parked:
    reason: str = "requested"

    def line(self) -> str:
        return f"PARKED {self.reason}"


@dataclass(frozen=True)
class Heartbeat:
    n: int

    def line(self) -> str:
        return f"HB {self.n}"


@dataclass(frozen=True)
class Bye:
    def line(self) -> str:
        return "BYE"


@dataclass(frozen=True)
class Error:
    """The rig refuses something (a version, a line); after a version error it closes the link."""

    text: str

    def line(self) -> str:
        return "ERROR " + " ".join(self.text.split())


Message = Hello | Seed | Reset | Catch | Phases | Aborted | Torque | Sample | Park | Parked | Heartbeat | Bye | Error
_NAME = re.compile(r"[a-z][a-z_-]{0,31}")


def parse(line: str) -> Message:
    """The message of one line (without its end), or ProtocolError."""
    if len(line) >= MAX_LINE:
        raise ProtocolError(f"line of {len(line)} characters (at most {MAX_LINE - 1})")
    if not line.isascii() or not line.isprintable():
        raise ProtocolError("non-printable or non-ASCII characters")
    fields = line.split(" ")
    head, rest = fields[0], fields[1:]
    try:
        if head == "HELLO" and len(rest) in (2, 5) and rest[0] == PROTOCOL:
            version = count(rest[1])
            if len(rest) == 2:
                return Hello(version)
            keys = dict(field.partition("=")[::2] for field in rest[2:])
            if sorted(keys) != ["dt", "rig", "torque_limit"] or not keys["rig"]:
                raise ProtocolError("HELLO needs dt=, torque_limit= and rig=")
            return Hello(version, number(keys["dt"]), number(keys["torque_limit"]), keys["rig"])
        if head == "HELLO" and len(rest) >= 2 and rest[0] == PROTOCOL:
            return Hello(count(rest[1]))  # another version's greeting: the caller refuses it by version
        if head == "SEED" and len(rest) == 1:
            return Seed(count(rest[0]))
        if head == "RESET" and len(rest) == 4:
            return Reset(tuple(number(v) for v in rest))  # type: ignore[arg-type]
        if head == "CATCH" and not rest:
            return Catch()
        if head == "PHASES":
            return _phases(rest)
        if head == "ABORTED" and rest:
            return Aborted(" ".join(rest))
        if head == "T" and len(rest) == 2:
            return Torque(count(rest[0]), number(rest[1]))
        if head == "S" and len(rest) == 6:
            return Sample(count(rest[0]), tuple(number(v) for v in rest[1:5]), count(rest[5]))  # type: ignore[arg-type]
        if head == "PARK" and not rest:
            return Park()
        if head == "PARKED" and len(rest) == 1 and rest[0] in PARK_REASONS:
            return Parked(rest[0])
        if head == "HB" and len(rest) == 1:
            return Heartbeat(count(rest[0]))
        if head == "BYE" and not rest:
            return Bye()
        if head == "ERROR" and rest:
            return Error(" ".join(rest))
    except ProtocolError as exc:
        raise ProtocolError(f"{head}: {exc}") from None
    raise ProtocolError(f"not a message: {shown(line)}")


def _phases(fields: list[str]) -> Phases:
    """PHASES name=n ... [end=WORD]: names of lower-case letters, counts non-negative integers."""
    samples, end = [], None
    for i, field in enumerate(fields):
        name, sep, value = field.partition("=")
        if not sep or not _NAME.fullmatch(name):
            raise ProtocolError(f"not name=value: {field!r}")
        if name == "end" and i == len(fields) - 1:
            if not _NAME.fullmatch(value):
                raise ProtocolError(f"not a word: {value!r}")
            end = value
        else:
            samples.append((name, count(value)))
    return Phases(tuple(samples), end)


def shown(line: str, limit: int = 60) -> str:
    """A line as an error message quotes it: its ASCII repr (every other character escaped, so a
    reply quoting it can always be sent), cut to `limit` characters with "..."."""
    text = ascii(line)
    return text if len(text) <= limit else text[:limit - 3] + "..."


# --- addresses ---------------------------------------------------------------------------------


@dataclass(frozen=True)
class Address:
    """Where the rig is: ``tcp://HOST:PORT``, ``serial:DEVICE[@BAUD]`` (DEVICE a port name or a
    pyserial URL such as ``socket://HOST:PORT``), or ``sim:`` (the simulated rig in process,
    stepped in lockstep with the controller: no real time, no sockets)."""

    scheme: str
    host: str = ""
    port: int = 0
    device: str = ""
    baud: int = 115200

    def __str__(self) -> str:
        if self.scheme == "tcp":
            return f"tcp://{self.host}:{self.port}"
        if self.scheme == "serial":
            return f"serial:{self.device}@{self.baud}"
        return "sim:"


_TCP = re.compile(r"tcp://(?P<host>\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9.-]+):(?P<port>[0-9]{1,5})")
_SERIAL = re.compile(r"serial:(?P<device>[^@\s]+)(?:@(?P<baud>[0-9]{1,7}))?")

ADDRESS_FORMS = "tcp://HOST:PORT, serial:DEVICE[@BAUD] or sim:"


def parse_address(text: str) -> Address:
    """An `Address`, or a one-line HarnessError naming the accepted forms."""
    if not isinstance(text, str):
        raise HarnessError(f"rig address {text!r} is not text; expected {ADDRESS_FORMS}")
    if text == "sim:":
        return Address("sim")
    match = _TCP.fullmatch(text)
    if match:
        port = int(match["port"])
        if not 1 <= port <= 65535:
            raise HarnessError(f"rig address {text!r}: port {port} is not in 1-65535")
        return Address("tcp", host=match["host"].strip("[]"), port=port)
    match = _SERIAL.fullmatch(text)
    if match:
        baud = int(match["baud"]) if match["baud"] else 115200
        if baud <= 0:
            raise HarnessError(f"rig address {text!r}: baud rate must be positive")
        return Address("serial", device=match["device"], baud=baud)
    raise HarnessError(f"malformed rig address {text!r}: expected {ADDRESS_FORMS}")
