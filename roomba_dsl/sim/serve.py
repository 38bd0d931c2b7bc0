"""Serving a virtual Roomba (:mod:`roomba_dsl.sim.device`) to a client over a
pseudo-terminal or TCP, paced by the wall clock.

:func:`serve` runs a device on a pty (:class:`PtyEndpoint`) or a TCP port
(:class:`TcpEndpoint`), pacing simulated time at ``time_scale`` times the wall clock;
:func:`start_in_thread` does that in a background thread (``roomba-dsl run --sim``),
and ``roomba-dsl sim-robot`` in its own process.
"""

from __future__ import annotations

import contextlib
import fcntl
import math
import os
import select
import socket
import struct
import termios
import threading
import time
import tty
from collections.abc import Callable
from dataclasses import dataclass
from types import TracebackType
from typing import Protocol

from roomba_dsl.errors import UsageError
from roomba_dsl.robot import oi
from roomba_dsl.robot.oi import OIMode
from roomba_dsl.sim.device import PERIOD_S, VirtualRoomba
from roomba_dsl.sim.floor import WheelCommand
from roomba_dsl.sim.pace import MAX_TIME_SCALE

BACKLOG_FRAMES = 4
"""Faster than real time, the device waits for a reader this many frames behind."""
MAX_BURST_TICKS = 20
"""Ticks run back to back at most before the device gives up catching up with the clock."""
ANSWER_WAIT_S = 0.1
"""Faster than real time, a moving robot waits this long (wall time) at most for the
client's answer to a frame before it simulates the next one."""
MAX_OWED = 8
"""Unanswered frames counted at most (a client that fell silent owes no more)."""
ANSWER_PATIENCE = 3
"""Waits that run out in a row before the device stops waiting for a client's answers
(until it answers a frame again)."""
DRAIN_READS = 16
"""Reads of client bytes at most after a stop (a goodbye is a few bytes; this bounds it)."""


class Endpoint(Protocol):
    """Where a served device's bytes go: a pty master or a TCP connection."""

    url: str
    """What a client passes to ``serial.serial_for_url``."""

    def wait(self, timeout_s: float) -> bool:
        """Wait up to ``timeout_s`` for client bytes (or a new client); True if any came."""
        ...

    def receive(self) -> bytes:
        """Bytes from the client, after :meth:`wait` said they came."""
        ...

    def send(self, data: bytes) -> None:
        """Bytes to the client; dropped (as by a UART) when nobody reads them."""
        ...

    def backlog(self) -> int:
        """Bytes sent but not yet read by the client (0 when unknown)."""
        ...

    def close(self) -> None: ...


class PtyEndpoint:
    """A pseudo-terminal: the device holds the master; clients open :attr:`url`.

    The device also keeps the slave open, so a client may close and reopen the port
    (as a real serial port) without the pty vanishing, and so that it can see how much
    the client has not read yet. The slave is put in raw mode: 19 is XOFF and 3 is
    Ctrl-C to a terminal's line discipline, and both occur in OI frames.
    """

    def __init__(self) -> None:
        self._master, self._slave = os.openpty()
        tty.setraw(self._slave)
        flags = fcntl.fcntl(self._master, fcntl.F_GETFL)
        fcntl.fcntl(self._master, fcntl.F_SETFL, flags | os.O_NONBLOCK)
        self.url = os.ttyname(self._slave)
        self.dropped_bytes = 0

    def fileno(self) -> int:
        return self._master

    def wait(self, timeout_s: float) -> bool:
        return _readable(self.fileno(), timeout_s)

    def receive(self) -> bytes:
        try:
            return os.read(self._master, 4096)
        except (BlockingIOError, InterruptedError):
            return b""

    def send(self, data: bytes) -> None:
        try:
            sent = os.write(self._master, data)
        except BlockingIOError:
            sent = 0
        self.dropped_bytes += len(data) - sent

    def backlog(self) -> int:
        raw = fcntl.ioctl(self._slave, termios.FIONREAD, b"\0\0\0\0")
        count: int = struct.unpack("i", raw)[0]
        return count

    def close(self) -> None:
        for fd in (self._master, self._slave):
            with contextlib.suppress(OSError):
                os.close(fd)


class TcpEndpoint:
    """A TCP server for one client at a time (``socket://host:port`` in pyserial).

    A client that leaves is replaced by the next one to connect; the robot keeps its
    state, as a real one does when its cable is re-plugged. No flow control is known
    over TCP, so :meth:`backlog` is 0.
    """

    def __init__(self, host: str = "127.0.0.1", port: int = 0) -> None:
        self._server = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self._server.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            self._server.bind((host, port))
        except OSError as exc:
            self._server.close()
            raise UsageError(
                f"cannot listen on {host}:{port}: {exc.strerror or exc}",
                hint="pick another port, or 0 for any free one",
            ) from exc
        self._server.listen(1)
        self._client: socket.socket | None = None
        bound_host, bound_port = self._server.getsockname()[:2]
        self.url = f"socket://{bound_host}:{bound_port}"
        self.dropped_bytes = 0

    def fileno(self) -> int:
        return (self._client or self._server).fileno()

    def wait(self, timeout_s: float) -> bool:
        return _readable(self.fileno(), timeout_s)

    def receive(self) -> bytes:
        if self._client is None:
            self._client, _ = self._server.accept()
            self._client.setblocking(False)
            self._client.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            return b""
        try:
            data = self._client.recv(4096)
        except (BlockingIOError, InterruptedError):
            return b""
        except OSError:
            data = b""
        if not data:  # the client left
            self._client.close()
            self._client = None
        return data

    def send(self, data: bytes) -> None:
        if self._client is None:
            self.dropped_bytes += len(data)
            return
        try:
            sent = self._client.send(data)
        except BlockingIOError:
            sent = 0
        except OSError:
            sent = 0
        self.dropped_bytes += len(data) - sent

    def backlog(self) -> int:
        return 0

    def close(self) -> None:
        if self._client is not None:
            self._client.close()
        self._server.close()


def _readable(fd: int, timeout_s: float) -> bool:
    readable, _, _ = select.select([fd], [], [], timeout_s)
    return bool(readable)


@dataclass(frozen=True, slots=True)
class ServeSummary:
    """How a served run went."""

    simulated_s: float
    wall_s: float
    frames_sent: int
    port_closed: bool
    """True when a close_port fault ended the run."""

    @property
    def time_scale(self) -> float:
        return self.simulated_s / self.wall_s if self.wall_s > 0 else math.inf


def serve(
    device: VirtualRoomba,
    endpoint: Endpoint,
    *,
    time_scale: float = 1.0,
    stop: threading.Event | None = None,
    clock: Callable[[], float] = time.monotonic,
    ready: Callable[[str], None] | None = None,
) -> ServeSummary:
    """Run ``device`` on ``endpoint`` until ``stop`` is set or the port closes by a fault.

    Simulated time advances one tick per 15 ms / ``time_scale`` of ``clock``, from the
    client's first Start on (sim: an OI that is Off has nothing to simulate, so a
    scenario's times do not depend on how long a client takes to open the port). Faster than
    real time, the device also waits while the client is more than
    :data:`BACKLOG_FRAMES` frames behind in reading (where the endpoint can tell), so a
    slow client meets a slower robot rather than a runaway one; if the device itself
    cannot keep up, it runs at most :data:`MAX_BURST_TICKS` ticks at once and then lets
    simulated time fall behind. Waiting is the endpoint's :meth:`~Endpoint.wait`
    (``select`` on the port) with a timeout until the next tick: client bytes are
    handled as soon as they arrive.

    Faster than real time, while its wheels turn, the device does not simulate a frame
    until the client has answered the frames before it, one command a frame (what a
    closed loop sends), waiting up to :data:`ANSWER_WAIT_S` at a time (sim: a real
    robot's 15 ms leave a Pi ample time to answer; at 50x a loaded machine may not
    answer within one 0.3 ms tick, and a robot that drives on without its commands
    overshoots the tape). A stopped robot never waits. After :data:`ANSWER_PATIENCE`
    waits in a row without a command it stops waiting until the next command, so a
    client that sets the wheels once and only reads costs those waits once.

    ``ready`` is called with the endpoint's URL once ``time_scale`` is accepted, before
    the first tick. The endpoint is closed on return (also on KeyboardInterrupt and
    when ``time_scale`` is refused).

    Raises:
        UsageError: ``time_scale`` is not above 0 and at most :data:`MAX_TIME_SCALE`.
    """
    try:
        _check_time_scale(time_scale)
    except UsageError:
        endpoint.close()
        raise
    if ready is not None:
        ready(endpoint.url)
    tick_wall_s = PERIOD_S / time_scale
    start = clock()
    origin = start  # wall time of tick 0; moved forward when the device waits
    done = 0
    answers = _Answers(device)
    stopped = WheelCommand()
    try:
        while not device.closed and not (stop is not None and stop.is_set()):
            now = clock()
            due = math.floor((now - origin) / tick_wall_s) - done
            if due > 0:
                frame_bytes = oi.frame_length(device.stream_ids) if device.stream_ids else 0
                if (
                    time_scale > 1
                    and frame_bytes
                    and endpoint.backlog() > BACKLOG_FRAMES * frame_bytes
                ):
                    due = 0
                if device.mode is OIMode.OFF:
                    due = 0  # nothing to simulate before Start: scenario times count from it
                if due > MAX_BURST_TICKS or due == 0:
                    origin = now - done * tick_wall_s  # let simulated time fall behind
                    due = min(due, MAX_BURST_TICKS)
                throttle = time_scale > 1 and frame_bytes > 0
                for i in range(due):
                    if i:
                        # Catching up: the client's commands come first, and a client
                        # that falls behind in reading holds the device back (a closed
                        # loop must not see its commands applied many ticks late).
                        _handle_client(device, endpoint, 0.0)
                        if throttle and endpoint.backlog() > BACKLOG_FRAMES * frame_bytes:
                            origin = clock() - done * tick_wall_s
                            break
                    if throttle and device.wheels != stopped:
                        # No new origin: the ticks due stay due (a burst, each one
                        # waiting for its answer, catches up, as far as it may).
                        answers.await_all(endpoint)
                    out = device.tick()
                    done += 1
                    if out:
                        endpoint.send(out)
                        answers.frame_sent()
                    if device.closed:
                        break
                if device.closed:
                    break
            wait = origin + (done + 1) * tick_wall_s - clock()
            _handle_client(device, endpoint, max(0.0, wait))
        # Told to stop: what the client wrote before it let go (its goodbye: wheels
        # stop, Start -> Passive) still reaches the device, as it would a robot's UART.
        for _ in range(DRAIN_READS):
            if device.closed or not _handle_client(device, endpoint, 0.0):
                break
    finally:
        endpoint.close()
    return ServeSummary(device.time_s, clock() - start, device.frames_sent, device.closed)


class _Answers:
    """Which stream frames the client has answered: one command a frame, as a closed
    loop sends its wheel speeds after each (sim pacing faster than real time)."""

    def __init__(self, device: VirtualRoomba) -> None:
        self._device = device
        self._heard = device.commands_received
        self.owed = 0
        """Frames sent that no command has answered yet (at most MAX_OWED)."""
        self.patience = 0
        """Waits still granted; none before the client's first command."""

    def frame_sent(self) -> None:
        self._update()
        self.owed = min(self.owed + 1, MAX_OWED)

    def await_all(self, endpoint: Endpoint) -> None:
        """Wait until every frame sent is answered, or the patience runs out."""
        self._update()
        while self.owed and self.patience:
            before = self._heard
            _handle_client(self._device, endpoint, ANSWER_WAIT_S)
            self._update()
            if self._heard == before:  # no command within the wait
                self.patience -= 1

    def _update(self) -> None:
        new = self._device.commands_received - self._heard
        if new:
            self._heard += new
            self.owed = max(0, self.owed - new)
            self.patience = ANSWER_PATIENCE


def _handle_client(device: VirtualRoomba, endpoint: Endpoint, wait_s: float) -> bool:
    """Wait up to ``wait_s`` for client bytes; hand them to the device, send its reply.

    Returns whether any bytes came.
    """
    if not endpoint.wait(wait_s):
        return False
    data = endpoint.receive()
    if not data:
        return False
    reply = device.receive(data)
    if reply:
        endpoint.send(reply)
    return True


class RunningRoomba:
    """A virtual Roomba served from a background thread; a context manager.

    ``url`` is what a client opens; ``device`` is the live device (read its ``state``
    for ground truth). :meth:`stop` ends the thread and closes the port.
    """

    def __init__(self, device: VirtualRoomba, endpoint: Endpoint, time_scale: float) -> None:
        self.device = device
        self.url = endpoint.url
        self._stop = threading.Event()
        self.summary: ServeSummary | None = None
        self.error: BaseException | None = None

        def run() -> None:
            try:
                self.summary = serve(device, endpoint, time_scale=time_scale, stop=self._stop)
            except BaseException as exc:  # handed to the owner in stop()
                self.error = exc

        self._thread = threading.Thread(target=run, name="virtual-roomba", daemon=True)
        self._thread.start()

    def stop(self, timeout_s: float = 5.0) -> ServeSummary | None:
        """Stop serving; returns the summary (None if the thread did not end in time)."""
        self._stop.set()
        self._thread.join(timeout_s)
        if self.error is not None:
            raise self.error
        return self.summary

    def __enter__(self) -> RunningRoomba:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.stop()


def _check_time_scale(time_scale: float) -> None:
    # The one check of a served time scale, whichever command asked for it.
    if not 0 < time_scale <= MAX_TIME_SCALE:  # also refuses NaN
        raise UsageError(
            f"speed {time_scale:g}: simulated time per wall time must be above 0 and "
            f"at most {MAX_TIME_SCALE:g}",
            hint="--speed 20 runs twenty times faster than real time",
        )


def start_in_thread(
    device: VirtualRoomba, *, time_scale: float = 1.0, transport: str = "pty", port: int = 0
) -> RunningRoomba:
    """Serve ``device`` from a background thread on a new pty (or ``transport="tcp"``).

    Raises:
        UsageError: ``time_scale`` is not above 0 and at most :data:`MAX_TIME_SCALE` (before any
            thread or port exists).
    """
    _check_time_scale(time_scale)
    endpoint: Endpoint = PtyEndpoint() if transport == "pty" else TcpEndpoint("127.0.0.1", port)
    return RunningRoomba(device, endpoint, time_scale)
