"""A virtual Khepera: the firmware's side of the serial protocol, backed by any Body (a SimBody).

:class:`EmulatedKhepera` is the core: ``handle(line) -> reply`` for one command line, and
``step()`` for one control step of simulated time with the last ``D`` speeds. It answers an
unknown or malformed command the way the K-Team firmware does, with ``z,Protocol error`` (the
text of later K-Team firmware by the Khepera's firmware author, and of the KiKS emulator; the
Khepera I manual's wording could not be checked), so the bridge's tolerance of error lines can be
tested.

The servers are thin adapters: :func:`serve_pty` on a pseudo-terminal (``os.openpty``; pyserial
opens the slave path like any serial device) and :func:`serve_tcp` on a socket
(``socket://host:port``), one client at a time. :class:`Stepper` advances simulated time in real
time, one ``dt`` per ``dt / speedup`` seconds, in a thread.
"""

from __future__ import annotations

import contextlib
import os
import select
import signal
import socket
import threading
import time
import tty
from collections import deque
from collections.abc import Callable, Iterator
from typing import TextIO

import numpy as np

from ens3.common.world import World
from ens3.worker.body import Body
from ens3.worker.robot.protocol import (
    MAX_LINE,
    SENSOR,
    SPEED,
    ProtocolError,
    encode_error,
    encode_reply,
    parse_command,
)

VERSION = ("5.02", "ens3-emulator")
PULSES_PER_UNIT_SECOND = 100.0  # a speed unit is 1 pulse per 10 ms
POLL = 0.05  # seconds between checks of the stop flag


class EmulatedKhepera:
    """A Khepera's firmware over ``body``. Thread-safe: a lock guards the body and the state.

    ``speed_log`` keeps the last D commands as (unix time, left, right); ``log`` (a text file)
    gets one line per D command, ``<unix time> D <left> <right>``, flushed at once so that a test
    can read it after the process died.
    """

    def __init__(self, body: Body, log: TextIO | None = None, latency: float = 0.0,
                 drop_every: int = 0, lockstep: bool = False) -> None:
        self.body = body
        # lockstep: every D command is one control step (the world advances one dt after it),
        # not the clock: a client late on a loaded machine then drives the robot it was evolved
        # for, instead of one that moved several dt between its readings (docs/robot.md).
        self.lockstep = lockstep
        self.latency = latency  # seconds before every reply (a slow robot, a slow cable)
        self.drop_every = drop_every  # lose the reply to every n-th command (0: never)
        self.commands = 0
        self.wait: Callable[[float], None] = time.sleep  # how latency passes (virtual time: steps)
        self.log = log
        self.speed = (0, 0)
        self.position = [0.0, 0.0]  # wheel counters, pulses
        self.leds = [0, 0]
        self.steps = 0
        self.speed_log: deque[tuple[float, int, int]] = deque(maxlen=100_000)
        self._lock = threading.Lock()

    @property
    def last_speed(self) -> tuple[int, int]:
        """The speeds of the last D command (0, 0 before any)."""
        return self.speed

    def handle(self, line: bytes) -> bytes:
        """The reply to one command line (its LF/CR included or not); b"" for a reply lost on
        purpose (``drop_every``: the command was carried out, its answer never arrives)."""
        self.commands += 1
        if self.latency:
            self.wait(self.latency)
        try:
            letter, args = parse_command(line)
        except ProtocolError:
            return encode_error()
        with self._lock:
            fields = getattr(self, f"_command_{letter}")(*args)
        if self.lockstep and letter == "D":
            self.step()
        if self.drop_every and self.commands % self.drop_every == 0:
            return b""
        return encode_reply(letter, fields)

    def step(self) -> None:
        """One control step: drive the body at the last D speeds, advance it, count pulses."""
        with self._lock:
            left, right = self.speed
            top = self.body.config.max_speed
            self.body.set_wheel_speeds(left / top, right / top)
            self.body.advance()
            pulses = PULSES_PER_UNIT_SECOND * self.body.config.dt
            self.position[0] += left * pulses
            self.position[1] += right * pulses
            self.steps += 1

    # --- one method per command letter; each returns the reply fields ---

    def _command_B(self) -> tuple[str, ...]:
        return VERSION

    def _command_D(self, left: int, right: int) -> tuple[int, ...]:
        self.speed = (left, right)
        now = time.time()
        self.speed_log.append((now, left, right))
        if self.log is not None:
            self.log.write(f"{now:.6f} D {left} {right}\n")
            self.log.flush()
        return ()

    def _command_E(self) -> tuple[int, ...]:
        return self.speed

    def _command_G(self, left: int, right: int) -> tuple[int, ...]:
        self.position = [float(left), float(right)]
        return ()

    def _command_H(self) -> tuple[int, ...]:
        return tuple((round(p) + 2**31) % 2**32 - 2**31 for p in self.position)  # 32-bit wrap

    def _command_L(self, number: int, action: int) -> tuple[int, ...]:
        self.leds[number] = 1 - self.leds[number] if action == 2 else action
        return ()

    def _command_N(self) -> tuple[int, ...]:
        return _readings(self.body.read_proximity())

    def _command_O(self) -> tuple[int, ...]:
        return _readings(self.body.read_light())


def _readings(values: np.ndarray) -> tuple[int, ...]:
    """Sensor values as the firmware's 10-bit integers."""
    clipped = np.clip(np.rint(np.asarray(values, dtype=float)), *SENSOR)
    return tuple(int(v) for v in clipped)


class LineSplitter:
    """Cuts a byte stream into command lines at LF or CR; overlong junk becomes one bad line."""

    def __init__(self) -> None:
        self._buffer = b""

    def feed(self, data: bytes) -> Iterator[bytes]:
        """The complete, non-empty lines in what has arrived so far."""
        self._buffer += data
        while True:
            cut = min((i for i in (self._buffer.find(b"\n"), self._buffer.find(b"\r")) if i >= 0),
                      default=-1)  # fmt: skip
            if cut < 0:
                break
            line, self._buffer = self._buffer[:cut], self._buffer[cut + 1 :]
            if line:
                yield line
        if len(self._buffer) > MAX_LINE:
            yield self._buffer  # no terminator in sight: answer it as garbage and start afresh
            self._buffer = b""


class Stepper(threading.Thread):
    """Advances the emulator one ``dt`` every ``dt / speedup`` seconds until ``stop`` is set.

    A late tick is not made up with a burst: the schedule restarts from now, as on the robot.
    """

    def __init__(self, emulator: EmulatedKhepera, stop: threading.Event, speedup: float = 1.0):
        super().__init__(name="emulator-stepper", daemon=True)
        if speedup <= 0:
            raise ValueError(f"speedup must be > 0, got {speedup}")
        self.emulator = emulator
        self.stop = stop
        self.period = emulator.body.config.dt / speedup

    def run(self) -> None:
        deadline = time.monotonic() + self.period
        while not self.stop.wait(max(0.0, deadline - time.monotonic())):
            self.emulator.step()
            deadline = max(deadline + self.period, time.monotonic())


def _answer(emulator: EmulatedKhepera, splitter: LineSplitter, data: bytes) -> bytes:
    return b"".join(emulator.handle(line) for line in splitter.feed(data))


def serve_pty(
    emulator: EmulatedKhepera, stop: threading.Event, announce: Callable[[str], None]
) -> None:
    """Serve on a new pseudo-terminal until ``stop``; ``announce`` gets the slave's path.

    The emulator keeps the slave open too, so a client may close and reopen the device.
    """
    master, slave = os.openpty()
    try:
        tty.setraw(slave)  # no echo, no line editing, no CR/LF translation: a plain wire
        announce(os.ttyname(slave))
        splitter = LineSplitter()
        while not stop.is_set():
            if select.select([master], [], [], POLL)[0]:
                reply = _answer(emulator, splitter, os.read(master, 4096))
                if reply:
                    os.write(master, reply)
    finally:
        os.close(master)
        os.close(slave)


def serve_tcp(
    emulator: EmulatedKhepera,
    stop: threading.Event,
    announce: Callable[[str], None],
    port: int = 0,
    host: str = "127.0.0.1",
) -> None:
    """Serve on ``host:port`` (0: any free port) until ``stop``; one client at a time.

    ``announce`` gets the pyserial URL, ``socket://host:port``.
    """
    with socket.create_server((host, port)) as server:
        announce(f"socket://{host}:{server.getsockname()[1]}")
        while not stop.is_set():
            if select.select([server], [], [], POLL)[0]:
                client, _ = server.accept()
                with client:
                    _serve_client(emulator, stop, client)


def _serve_client(emulator: EmulatedKhepera, stop: threading.Event, client: socket.socket) -> None:
    splitter = LineSplitter()
    while not stop.is_set():
        if not select.select([client], [], [], POLL)[0]:
            continue
        try:
            data = client.recv(4096)
            client.sendall(_answer(emulator, splitter, data))
        except ConnectionError:
            return
        if not data:
            return  # the client hung up: wait for the next one


def run_emulator(
    world_name: str = "simple",
    tcp: int | None = None,
    speedup: float = 1.0,
    log_path: str | None = None,
    seed: int = 0,
    announce: Callable[[str], None] = print,
    host: str = "127.0.0.1",
    robot_path: str | None = None,
    start: tuple[float, float, float] | None = None,
    lockstep: bool = False,
) -> None:
    """Run a virtual Khepera in ``world_name`` until SIGINT/SIGTERM (the CLI's body).

    The simulated robot takes the firmware's whole speed range (±127 units of 8 mm/s), so the
    emulator's max_speed is 127 whatever a controller's RobotConfig says. ``robot_path``: a
    robot file whose fields and ``[emulator]`` table (the hidden truth) the robot plays;
    ``start``: x mm, y mm, theta rad (default: drawn from the world). ``lockstep``: one
    ``dt`` per D command and no clock (``speedup`` unused).
    """
    from ens3.common.world import load_world

    body, latency, drop = emulated_body(load_world(world_name), robot_path, seed, start)
    stop = threading.Event()
    with contextlib.ExitStack() as stack:
        log = stack.enter_context(open(log_path, "a", encoding="utf-8")) if log_path else None
        emulator = EmulatedKhepera(body, log=log, latency=latency, drop_every=drop,
                                   lockstep=lockstep)
        stack.enter_context(_stop_on_signals(stop))
        if not lockstep:
            stepper = Stepper(emulator, stop, speedup)
            stepper.start()
            stack.callback(stepper.join, 5.0)
        stack.callback(stop.set)
        if tcp is None:
            serve_pty(emulator, stop, announce)
        else:
            serve_tcp(emulator, stop, announce, port=tcp, host=host)


def emulated_body(world: World, robot_path: str | None, seed: int,
                  start: tuple[float, float, float] | None = None) -> tuple[Body, float, int]:
    """The emulator's body in ``world`` (the file's robot and realities, or the default
    model's), its reply latency and its drop_every."""
    from ens3.common.robot import RobotConfig
    from ens3.worker.robot.reality import EmulatedReality, RealBody, load_emulated_robot
    from ens3.worker.sim.khepera import SimBody

    robot, reality = (RobotConfig(), EmulatedReality()) if robot_path is None \
        else load_emulated_robot(robot_path)
    robot = robot.model_copy(update={"max_speed": float(SPEED[1])})
    body = RealBody(SimBody(world, robot, np.random.default_rng(seed), start), reality)
    return body, reality.latency, reality.drop_every


@contextlib.contextmanager
def _stop_on_signals(stop: threading.Event) -> Iterator[None]:
    """SIGINT and SIGTERM set ``stop`` (the serving loops notice within POLL); restored after."""
    previous = {s: signal.signal(s, lambda *_: stop.set()) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)
