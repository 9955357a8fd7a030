"""The Khepera serial codec and the retrying link (ens3/worker/robot/protocol.py)."""

from __future__ import annotations

import os
import select
import threading

import pytest
import serial
from hypothesis import given
from hypothesis import strategies as st

from ens3.common.errors import Ens3Error
from ens3.worker.robot.emulator import EmulatedKhepera
from ens3.worker.robot.protocol import (
    COMMANDS,
    KheperaLink,
    LinkError,
    ProtocolError,
    SerialSettings,
    encode_command,
    encode_error,
    encode_reply,
    parse_command,
    parse_reply,
    parse_text_reply,
)
from tests.worker.robot.fakes import ScriptedPort
from tests.worker.robot.test_emulator import FakeBody

# --- codec ----------------------------------------------------------------------------------


def test_encode_command_examples() -> None:
    """A command is the letter and comma-separated integers, ended by LF."""
    assert encode_command("D", 3, -3) == b"D,3,-3\n"
    assert encode_command("N") == b"N\n"
    assert encode_command("L", 1, 2) == b"L,1,2\n"


def test_encode_reply_examples() -> None:
    """A reply is the lower-case letter and its fields, ended by CR LF."""
    assert encode_reply("D") == b"d\r\n"
    assert encode_reply("E", [5, -5]) == b"e,5,-5\r\n"
    assert encode_error() == b"z,Protocol error\r\n"


def _args_for(letter: str) -> st.SearchStrategy[tuple[int, ...]]:
    spec = COMMANDS[letter]
    return st.tuples(*(st.integers(lo, hi) for lo, hi in spec.args))


@given(st.sampled_from(sorted(COMMANDS)).flatmap(lambda c: st.tuples(st.just(c), _args_for(c))))
def test_command_round_trip(case: tuple[str, tuple[int, ...]]) -> None:
    """parse_command(encode_command(c, *args)) gives back the letter and the arguments."""
    letter, args = case
    assert parse_command(encode_command(letter, *args)) == (letter, args)


def _reply_for(letter: str) -> st.SearchStrategy[tuple[int, ...]]:
    spec = COMMANDS[letter]
    assert spec.reply is not None
    return st.tuples(*(st.integers(lo, hi) for lo, hi in spec.reply))


_INT_REPLIES = sorted(c for c, spec in COMMANDS.items() if spec.reply is not None)


@given(st.sampled_from(_INT_REPLIES).flatmap(lambda c: st.tuples(st.just(c), _reply_for(c))))
def test_reply_round_trip(case: tuple[str, tuple[int, ...]]) -> None:
    """parse_reply(c, encode_reply(c, fields)) gives back the integer fields, in range."""
    letter, fields = case
    assert parse_reply(letter, encode_reply(letter, fields)) == fields


@given(st.binary(max_size=60))
def test_parse_reply_rejects_only_with_protocol_error(raw: bytes) -> None:
    """Any bytes at all either parse to 8 in-range readings or raise ProtocolError."""
    try:
        values = parse_reply("N", raw)
    except ProtocolError:
        return
    assert len(values) == 8 and all(0 <= v <= 1023 for v in values)


@pytest.mark.parametrize(
    ("letter", "raw", "words"),
    [
        ("E", b"n,1,2\r\n", "should start with 'e'"),
        ("E", b"e,1\r\n", "expected 2 fields, got 1"),
        ("E", b"e,1,2,3\r\n", "expected 2 fields, got 3"),
        ("E", b"e,1,x\r\n", "field 2 'x' is not an integer"),
        ("E", b"e,1, 2\r\n", "is not an integer"),
        ("E", b"e,1,128\r\n", "field 2 128 out of range"),
        ("N", b"n,1,2,3,4,5,6,7,1024\r\n", "out of range [0, 1023]"),
        ("N", b"n,1,2,3,4,5,6,7,8\n", "truncated"),
        ("N", b"n,1,2,3,4", "truncated"),
        ("N", b"", "truncated"),
        ("D", b"z,Protocol error\r\n", "error"),
        ("D", b"d\xff\r\n", "non-ASCII"),
    ],
)
def test_parse_reply_is_strict(letter: str, raw: bytes, words: str) -> None:
    """Wrong letter, field count, non-integers, ranges, truncation and errors are rejected,
    and the message quotes the bytes."""
    with pytest.raises(ProtocolError) as info:
        parse_reply(letter, raw)
    assert words in str(info.value)
    assert repr(raw) in str(info.value)


@pytest.mark.parametrize(
    ("args", "words"),
    [(("D", 1), "takes 2 arguments"), (("D", 1, 200), "out of range"), (("Q",), "unknown")],
)
def test_encode_command_is_strict(args: tuple, words: str) -> None:
    """A command with a wrong argument count, an out-of-range value or an unknown letter is
    never sent."""
    with pytest.raises(ProtocolError, match=words):
        encode_command(*args)


def test_encode_command_rejects_non_integers() -> None:
    """Floats and booleans are not integers on the wire."""
    with pytest.raises(ProtocolError, match="not an integer"):
        encode_command("D", 1.5, 0)  # type: ignore[arg-type]
    with pytest.raises(ProtocolError, match="not an integer"):
        encode_command("D", True, 0)


@pytest.mark.parametrize("end", [b"\n", b"\r", b"\r\n"])
def test_parse_command_takes_any_line_end(end: bytes) -> None:
    """The firmware takes a command ended by LF, CR or both."""
    assert parse_command(b"D,1,-1" + end) == ("D", (1, -1))


@pytest.mark.parametrize("raw", [b"X\n", b"d,1,1\n", b"D,1\n", b"D,a,b\n", b"N,1\n", b"\n"])
def test_parse_command_rejects_bad_commands(raw: bytes) -> None:
    """Unknown letters, lower-case letters and wrong arguments are protocol errors."""
    with pytest.raises(ProtocolError):
        parse_command(raw)


def test_text_reply() -> None:
    """The version reply has text fields; an empty one is rejected."""
    assert parse_text_reply("B", b"b,5.02,5.01\r\n") == ("5.02", "5.01")
    with pytest.raises(ProtocolError, match="empty field"):
        parse_text_reply("B", b"b\r\n")
    with pytest.raises(ProtocolError, match="text reply"):
        parse_reply("B", b"b,5.02\r\n")


# --- link -----------------------------------------------------------------------------------


def test_link_commands_and_replies() -> None:
    """Each method sends its command and returns the parsed fields."""
    port = ScriptedPort(
        [b"d\r\n", b"e,3,-3\r\n", b"g\r\n", b"h,10,-20\r\n", b"n,1,2,3,4,5,6,7,8\r\n",
         b"o,500,499,498,497,496,495,494,493\r\n", b"b,5.02,5.01\r\n", b"l\r\n"]
    )  # fmt: skip
    link = KheperaLink(port)
    link.set_speed(3, -3)
    assert link.read_speed() == (3, -3)
    link.set_position(0, 0)
    assert link.read_position() == (10, -20)
    assert link.read_proximity() == (1, 2, 3, 4, 5, 6, 7, 8)
    assert link.read_light()[0] == 500
    assert link.version() == ("5.02", "5.01")
    link.led(0, 1)
    assert port.written == [
        b"D,3,-3\n", b"E\n", b"G,0,0\n", b"H\n", b"N\n", b"O\n", b"B\n", b"L,0,1\n"
    ]  # fmt: skip


def test_mismatched_reply_is_retried_after_a_flush() -> None:
    """A reply with the wrong letter (a stale line) is dropped: flush, re-send, succeed."""
    port = ScriptedPort([b"n,1,2,3,4,5,6,7,8\r\n", b"e,1,1\r\n"])
    assert KheperaLink(port).read_speed() == (1, 1)
    assert port.written == [b"E\n", b"E\n"]
    assert port.flushes == 1


def test_error_and_garbled_replies_are_retried() -> None:
    """The firmware's z-error line and line noise count as garbled: retried up to `retries`."""
    port = ScriptedPort([b"z,Protocol error\r\n", b"e,1\x00\r\n", b"e,1,", b"e,2,2\r\n"])
    assert KheperaLink(port, retries=3).read_speed() == (2, 2)
    assert len(port.written) == 4


def test_too_many_failures_is_a_link_error() -> None:
    """With retries=2, three garbled replies in a row raise LinkError naming the command."""
    port = ScriptedPort([b"x\r\n"] * 3 + [b"e,1,1\r\n"])
    with pytest.raises(LinkError, match=r"3 tries of b'E\\n' failed"):
        KheperaLink(port, retries=2).read_speed()
    assert len(port.written) == 3


def test_the_link_never_sends_a_toggle() -> None:
    """L,n,2 would undo itself if a lost reply made the link send it twice: refused, unsent."""
    port = ScriptedPort([b"l\r\n"])
    with pytest.raises(ProtocolError, match="0 \\(off\\) or 1 \\(on\\)"):
        KheperaLink(port).led(0, 2)
    assert port.written == []


def test_one_lost_reply_is_re_sent() -> None:
    """No reply within the timeout is treated like a garbled one: flush, send again, succeed."""
    port = ScriptedPort([b"", b"e,1,1\r\n"])
    assert KheperaLink(port).read_speed() == (1, 1)
    assert port.written == [b"E\n", b"E\n"] and port.flushes == 1


def test_a_reply_that_lost_its_line_feed_is_re_sent() -> None:
    """A corrupted final LF leaves the reply unterminated when the timeout ends the read: it is
    dropped, the command sent again."""
    port = ScriptedPort([b"n,1,2,3,4,5,6,7,8\r", b"n,8,7,6,5,4,3,2,1\r\n"])
    assert KheperaLink(port).read_proximity() == (8, 7, 6, 5, 4, 3, 2, 1)
    assert len(port.written) == 2


def test_silence_on_every_try_is_a_link_error() -> None:
    """A robot silent on all retries + 1 tries is a LinkError saying so; nothing more is sent."""
    port = ScriptedPort([b""] * 10)
    with pytest.raises(LinkError, match=r"no reply to b'D,0,0\\n' in 4 tries \(timeout\)"):
        KheperaLink(port, retries=3).set_speed(0, 0)
    assert port.written == [b"D,0,0\n"] * 4


def test_io_errors_are_link_errors() -> None:
    """A port that fails on write (a pulled cable) raises LinkError, not SerialException."""
    port = ScriptedPort([serial.SerialException("device disconnected")])
    with pytest.raises(LinkError, match="device disconnected"):
        KheperaLink(port).read_proximity()


def test_loop_url_echo_is_garbled() -> None:
    """On loop:// the command comes back as its own reply: never accepted, a LinkError."""
    with (
        KheperaLink.open("loop://", timeout=0.05, retries=1) as link,
        pytest.raises(LinkError, match="2 tries"),
    ):
        link.read_proximity()


class PtyKhepera:
    """An emulated Khepera answering on the master side of a real pty, in a thread; the replies
    to the commands numbered in ``drop`` (0-based; ``None``: all) are never sent."""

    def __init__(self, drop: set[int] | None) -> None:
        self.master, self.slave = os.openpty()
        self.drop = drop
        self.seen: list[bytes] = []
        self.emu = EmulatedKhepera(FakeBody())
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._serve, daemon=True)
        self._thread.start()

    @property
    def device(self) -> str:
        return os.ttyname(self.slave)

    def _serve(self) -> None:
        pending = b""
        while not self._stop.is_set():
            if not select.select([self.master], [], [], 0.02)[0]:
                continue
            pending += os.read(self.master, 256)
            while b"\n" in pending:
                line, pending = pending.split(b"\n", 1)
                number = len(self.seen)
                self.seen.append(line + b"\n")
                if self.drop is not None and number not in self.drop:
                    os.write(self.master, self.emu.handle(line + b"\n"))

    def close(self) -> None:
        self._stop.set()
        self._thread.join()
        os.close(self.master)
        os.close(self.slave)


def test_a_lost_reply_on_a_real_pty_is_re_sent() -> None:
    """Through a real pty to an emulated Khepera that drops its reply to the second command:
    that command is sent twice and every call returns what the robot says."""
    robot = PtyKhepera(drop={1})
    try:
        with KheperaLink.open(robot.device, timeout=0.1, retries=2) as link:
            link.set_speed(3, -3)
            assert link.read_speed() == (3, -3)
            link.set_speed(0, 0)
        assert robot.seen == [b"D,3,-3\n", b"E\n", b"E\n", b"D,0,0\n"]
    finally:
        robot.close()


def test_a_dead_link_on_a_real_pty_fails_after_every_try() -> None:
    """A real pty whose robot never answers: retries + 1 sends, then LinkError."""
    robot = PtyKhepera(drop=None)
    try:
        with (
            KheperaLink.open(robot.device, timeout=0.05, retries=2) as link,
            pytest.raises(LinkError, match=r"no reply .* in 3 tries"),
        ):
            link.read_light()
        assert robot.seen == [b"O\n"] * 3
    finally:
        robot.close()


def test_opening_a_missing_device_is_a_link_error() -> None:
    """A device that does not exist gives one line naming it."""
    with pytest.raises(LinkError, match="/dev/ttyNOPE"):
        KheperaLink.open("/dev/ttyNOPE")


# --- settings -------------------------------------------------------------------------------


def test_settings_defaults_are_9600_8n2() -> None:
    """The Khepera's default link: 9600 baud, 8 data bits, no parity, 2 stop bits."""
    s = SerialSettings.build(port="/dev/ttyUSB0")
    assert (s.baudrate, s.bytesize, s.parity, s.stopbits, s.retries) == (9600, 8, "N", 2, 3)
    assert SerialSettings.build(port="/dev/ttyUSB0", baudrate=38400).baudrate == 38400


@pytest.mark.parametrize(
    ("values", "words"),
    [
        ({"baudrate": 12345}, "baudrate: 12345 is not a Khepera baud rate"),
        ({"parity": "X"}, "parity"),
        ({"stopbits": 3}, "stopbits"),
        ({"timeout": 0}, "timeout"),
        ({"retries": -1}, "retries"),
        ({"port": ""}, "port"),
        ({"speed": 1}, "speed"),
    ],
)
def test_settings_errors_name_the_field(values: dict, words: str) -> None:
    """A bad setting is one Ens3Error line that names the field."""
    with pytest.raises(Ens3Error, match=words):
        SerialSettings.build(**{"port": "/dev/ttyUSB0", **values})
