"""The Khepera I/II ASCII serial protocol: a pure codec, and a link that speaks it over pyserial.

Sources: K-Team's manuals ("Serial communication protocol" in the Khepera and Khepera II user
manuals; the Khepera III manual's appendix A restates the format) and K-Team's Khepera II FAQ
(line settings 8N2, the ``B`` reply ``b,5.02,5.01``); docs/robot.md says which details could not
be checked against the Khepera I manual itself. A command is an upper-case letter, then
comma-separated integer arguments, ended by a line feed (the firmware also takes a carriage
return). The reply starts with the same letter in lower case, then comma-separated fields, ended
by CR LF. An unrecognised or malformed command is answered by an error line starting with ``z``
(``z,Protocol error``, as K-Team's firmware and the KiKS emulator send it).

The codec (``encode_command``, ``parse_reply`` and the emulator's ``parse_command``,
``encode_reply``) is strict: a wrong letter, a wrong field count, a non-integer or an
out-of-range value is a :class:`ProtocolError` that quotes the offending bytes. The link retries a
garbled, mismatched or missing reply (a noisy cable, a stale line from an interrupted exchange, a
reply whose final line feed was lost) and turns a dead port, or a robot silent on every try, into
:class:`LinkError`.
"""

from __future__ import annotations

import contextlib
import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Literal, Protocol, TypeVar

import serial
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator

from ens3.common.errors import Ens3Error

Range = tuple[int, int]

SPEED: Range = (-127, 127)  # pulses / 10 ms; 1 unit = 8 mm/s, 127 ≈ 1 m/s (manual, "Motors")
POSITION: Range = (-(2**31), 2**31 - 1)  # pulses of 0.08 mm; 32-bit counters
SENSOR: Range = (0, 1023)  # 10-bit A/D converter
LED: Range = (0, 1)  # Khepera I has two user LEDs
LED_ACTION: Range = (0, 2)  # 0 off, 1 on, 2 toggle
ERROR_LETTER = "z"
MAX_LINE = 256  # bytes; the longest reply (N) is under 50, so more is line noise
BAUDRATES = (9600, 19200, 38400, 57600, 115200)  # Khepera I: up to 38400; Khepera II: 115200

_INTEGER = re.compile(r"-?[0-9]{1,11}")
_T = TypeVar("_T")


class ProtocolError(Ens3Error):
    """A command or reply that breaks the protocol; the message quotes the bytes."""


class LinkError(Ens3Error):
    """The robot cannot be reached: no reply in time, a dead port, or replies garbled every try."""


@dataclass(frozen=True)
class Command:
    """One protocol command: the range of each argument and of each reply field."""

    letter: str
    args: tuple[Range, ...]
    reply: tuple[Range, ...] | None  # None: free-text fields (the version)
    doc: str


COMMANDS: dict[str, Command] = {
    c.letter: c
    for c in (
        Command("B", (), None, "read the software version"),
        Command("D", (SPEED, SPEED), (), "set the wheel speeds"),
        Command("E", (), (SPEED, SPEED), "read the wheel speeds"),
        Command("G", (POSITION, POSITION), (), "set the position counters"),
        Command("H", (), (POSITION, POSITION), "read the position counters"),
        Command("L", (LED, LED_ACTION), (), "set an LED"),
        Command("N", (), (SENSOR,) * 8, "read the 8 proximity sensors"),
        Command("O", (), (SENSOR,) * 8, "read the 8 ambient light sensors"),
    )
}


def _command(letter: str) -> Command:
    try:
        return COMMANDS[letter]
    except KeyError:
        raise ProtocolError(f"unknown command letter {letter!r}") from None


def _check_range(value: int, bounds: Range, what: str, raw: bytes) -> int:
    lo, hi = bounds
    if not lo <= value <= hi:
        raise ProtocolError(f"{what} {value} out of range [{lo}, {hi}] in {raw!r}")
    return value


def _integers(fields: Sequence[str], ranges: tuple[Range, ...], raw: bytes) -> tuple[int, ...]:
    """Check the count, the form and the range of each integer field."""
    if len(fields) != len(ranges):
        raise ProtocolError(f"expected {len(ranges)} fields, got {len(fields)} in {raw!r}")
    values = []
    for i, (text, bounds) in enumerate(zip(fields, ranges, strict=True)):
        if not _INTEGER.fullmatch(text):
            raise ProtocolError(f"field {i + 1} {text!r} is not an integer in {raw!r}")
        values.append(_check_range(int(text), bounds, f"field {i + 1}", raw))
    return tuple(values)


def _text(raw: bytes) -> str:
    try:
        return raw.decode("ascii")
    except UnicodeDecodeError as exc:
        raise ProtocolError(f"non-ASCII byte at {exc.start} in {raw!r}") from None


def _split(line: str) -> tuple[str, list[str]]:
    head, *fields = line.split(",")
    return head, fields


# --- the host side -------------------------------------------------------------------------


def encode_command(letter: str, *args: int) -> bytes:
    """``encode_command("D", 3, -3) == b"D,3,-3\\n"``; checks the letter, count and ranges."""
    spec = _command(letter)
    raw = ",".join([letter, *map(str, args)]).encode("ascii")
    if len(args) != len(spec.args):
        raise ProtocolError(f"command {letter} takes {len(spec.args)} arguments, got {raw!r}")
    for i, (value, bounds) in enumerate(zip(args, spec.args, strict=True)):
        if isinstance(value, bool) or not isinstance(value, int):
            raise ProtocolError(f"argument {i + 1} of {raw!r} is not an integer")
        _check_range(value, bounds, f"argument {i + 1}", raw)
    return raw + b"\n"


def _reply_fields(letter: str, raw: bytes) -> list[str]:
    """Check the terminator and the letter of a reply; return its fields."""
    if not raw.endswith(b"\r\n"):
        raise ProtocolError(f"truncated reply to {letter} (no CR LF): {raw!r}")
    head, fields = _split(_text(raw)[:-2])
    if head == ERROR_LETTER:
        raise ProtocolError(f"the robot answered {letter} with an error: {raw!r}")
    if head != letter.lower():
        raise ProtocolError(f"reply to {letter} should start with {letter.lower()!r}: {raw!r}")
    return fields


def parse_reply(letter: str, raw: bytes) -> tuple[int, ...]:
    """The integer fields of the reply ``raw`` (with its CR LF) to command ``letter``."""
    spec = _command(letter)
    if spec.reply is None:
        raise ProtocolError(f"command {letter} has a text reply: use parse_text_reply")
    return _integers(_reply_fields(letter, raw), spec.reply, raw)


def parse_text_reply(letter: str, raw: bytes) -> tuple[str, ...]:
    """The text fields of a free-text reply (``B`` → ``b,5.02,5.01``); at least one field."""
    fields = _reply_fields(letter, raw)
    if not fields or not all(fields):
        raise ProtocolError(f"reply to {letter} has an empty field: {raw!r}")
    return tuple(fields)


# --- the robot side (the emulator) ----------------------------------------------------------


def parse_command(raw: bytes) -> tuple[str, tuple[int, ...]]:
    """Letter and arguments of one command line; LF, CR or CR LF may end it."""
    line = _text(raw).rstrip("\r\n")
    letter, fields = _split(line)
    spec = _command(letter)
    return letter, _integers(fields, spec.args, raw)


def encode_reply(letter: str, fields: Sequence[int | str] = ()) -> bytes:
    """``encode_reply("E", [3, -3]) == b"e,3,-3\\r\\n"``; ``letter`` is the command's."""
    return ",".join([letter.lower(), *map(str, fields)]).encode("ascii") + b"\r\n"


def encode_error(message: str = "Protocol error") -> bytes:
    """The firmware's answer to a command it cannot parse."""
    return f"{ERROR_LETTER},{message}".encode("ascii") + b"\r\n"


# --- the link -------------------------------------------------------------------------------


class SerialPort(Protocol):
    """What the link needs of a pyserial port (and what a test fake provides)."""

    def write(self, data: bytes, /) -> int | None: ...

    def read_until(self, expected: bytes = b"\n", size: int | None = None) -> bytes: ...

    def reset_input_buffer(self) -> None: ...

    def close(self) -> None: ...


class SerialSettings(BaseModel):
    """How to reach the robot. The Khepera default is 9600 baud, 8 data bits, no parity, 2 stop."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    port: str = Field(min_length=1, description="device or pyserial URL: /dev/ttyUSB0, socket://")
    baudrate: int = Field(9600, description="set on the robot by its running mode")
    bytesize: Literal[5, 6, 7, 8] = 8
    parity: Literal["N", "E", "O", "M", "S"] = "N"
    stopbits: float = Field(2, description="1, 1.5 or 2")
    timeout: float = Field(0.5, gt=0, le=60, description="seconds to wait for one reply")
    retries: int = Field(3, ge=0, le=20, description="re-sends after a garbled or lost reply")

    @field_validator("baudrate")
    @classmethod
    def _known_rate(cls, value: int) -> int:
        if value not in BAUDRATES:
            rates = ", ".join(map(str, BAUDRATES))
            raise ValueError(f"{value} is not a Khepera baud rate ({rates})")
        return value

    @field_validator("stopbits")
    @classmethod
    def _known_stopbits(cls, value: float) -> float:
        if value not in (1, 1.5, 2):
            raise ValueError(f"{value} stop bits: must be 1, 1.5 or 2")
        return value

    @classmethod
    def build(cls, **values: object) -> SerialSettings:
        """Validate, turning a pydantic error into one Ens3Error line naming the field."""
        try:
            return cls.model_validate(values)
        except ValidationError as exc:
            first = exc.errors()[0]
            field = ".".join(map(str, first["loc"])) or "settings"
            message = first["msg"].removeprefix("Value error, ")
            raise Ens3Error(f"serial settings: {field}: {message}") from None


class KheperaLink:
    """Commands to one Khepera over a serial port. Not thread-safe: one owner at a time.

    Each request is sent, its reply read and checked; a garbled, truncated, mismatched, error
    or missing reply is retried ``retries`` times (input flushed first, so a stale line cannot
    answer the re-sent command). Every try failing, or an I/O error, is a LinkError.
    """

    def __init__(self, port: SerialPort, retries: int = 3, name: str = "robot") -> None:
        self.port = port
        self.retries = retries
        self.name = name

    @classmethod
    def open(
        cls,
        url: str,
        baudrate: int = 9600,
        bytesize: int = 8,
        parity: str = "N",
        stopbits: float = 2,
        timeout: float = 0.5,
        retries: int = 3,
    ) -> KheperaLink:
        """Open ``/dev/ttyUSB0``, ``socket://host:port`` or ``loop://`` (any pyserial URL)."""
        settings = SerialSettings.build(
            port=url, baudrate=baudrate, bytesize=bytesize, parity=parity,
            stopbits=stopbits, timeout=timeout, retries=retries,
        )  # fmt: skip
        return cls.from_settings(settings)

    @classmethod
    def from_settings(cls, settings: SerialSettings) -> KheperaLink:
        """Open the port the settings describe."""
        try:
            port = serial.serial_for_url(
                settings.port, baudrate=settings.baudrate, bytesize=settings.bytesize,
                parity=settings.parity, stopbits=settings.stopbits,
                timeout=settings.timeout, write_timeout=settings.timeout,
            )  # fmt: skip
        except (serial.SerialException, OSError, ValueError) as exc:
            raise LinkError(f"cannot open {settings.port}: {exc}") from None
        return cls(port, retries=settings.retries, name=settings.port)

    def close(self) -> None:
        """Close the port; closing twice is harmless."""
        with contextlib.suppress(serial.SerialException, OSError):
            self.port.close()

    def __enter__(self) -> KheperaLink:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # --- the commands ---

    def set_speed(self, left: int, right: int) -> None:
        """``D,l,r``: wheel speeds in pulses per 10 ms (1 unit = 8 mm/s)."""
        self.request("D", (left, right), parse_reply)

    def read_speed(self) -> tuple[int, int]:
        """``E``: the wheel speeds the controller measures."""
        left, right = self.request("E", (), parse_reply)
        return left, right

    def set_position(self, left: int, right: int) -> None:
        """``G,l,r``: set the wheel position counters (pulses of 0.08 mm)."""
        self.request("G", (left, right), parse_reply)

    def read_position(self) -> tuple[int, int]:
        """``H``: the wheel position counters."""
        left, right = self.request("H", (), parse_reply)
        return left, right

    def read_proximity(self) -> tuple[int, ...]:
        """``N``: 8 IR proximity readings, 0..1023, higher = nearer."""
        return self.request("N", (), parse_reply)

    def read_light(self) -> tuple[int, ...]:
        """``O``: 8 ambient light readings, lower = brighter (about 50..500)."""
        return self.request("O", (), parse_reply)

    def version(self) -> tuple[str, ...]:
        """``B``: firmware version fields, e.g. ``("5.02", "5.01")``."""
        return self.request("B", (), parse_text_reply)

    def led(self, number: int, state: int) -> None:
        """``L,n,s``: LED ``n`` off (0) or on (1). The firmware's toggle (2) is never sent: a
        re-sent toggle whose first copy did arrive would undo itself (docs/robot.md)."""
        if state not in (0, 1):
            raise ProtocolError(f"LED state {state}: the link sends 0 (off) or 1 (on) only")
        self.request("L", (number, state), parse_reply)

    # --- the exchange ---

    def request(
        self, letter: str, args: tuple[int, ...], parse: Callable[[str, bytes], _T]
    ) -> _T:
        """Send a command and return its parsed reply. A garbled reply and no reply at all are
        treated alike: flush the input, send again, up to ``retries`` more times; only when
        every try fails is it a LinkError (so a dead link fails within about
        ``timeout × (retries + 1)``). Re-sending is safe for every command (docs/robot.md)."""
        command = encode_command(letter, *args)
        failures: list[str] = []
        for attempt in range(self.retries + 1):
            if attempt:
                self._flush()
            self._send(command)
            raw = self._receive(command)
            if not raw:
                failures.append("no reply")
                continue
            try:
                return parse(letter, raw)
            except ProtocolError as exc:
                failures.append(str(exc))
        tries = len(failures)
        if all(f == "no reply" for f in failures):
            raise LinkError(f"{self.name}: no reply to {command!r} in {tries} tries (timeout)")
        raise LinkError(f"{self.name}: {tries} tries of {command!r} failed: {failures[-1]}")

    def _send(self, command: bytes) -> None:
        try:
            self.port.write(command)
        except (serial.SerialException, OSError) as exc:
            raise LinkError(f"{self.name}: writing {command!r} failed: {exc}") from None

    def _receive(self, command: bytes) -> bytes:
        """One reply line, or b"" if none came within the timeout."""
        try:
            return self.port.read_until(b"\n", MAX_LINE)
        except (serial.SerialException, OSError) as exc:
            raise LinkError(f"{self.name}: reading the reply to {command!r}: {exc}") from None

    def _flush(self) -> None:
        try:
            self.port.reset_input_buffer()
        except (serial.SerialException, OSError) as exc:
            raise LinkError(f"{self.name}: flushing the input failed: {exc}") from None
