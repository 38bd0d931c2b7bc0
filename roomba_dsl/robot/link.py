"""The serial link to a Roomba's Open Interface: the only module that imports pyserial.

Stage: the I/O edge of the robot. Input: a port URL (``/dev/ttyUSB0``, a pty path,
``socket://host:port``, ``loop://``, ``spy://...``: anything ``serial.serial_for_url``
opens) and commands; output: validated sensor :class:`~roomba_dsl.robot.oi.Frame` values.

Lifecycle (explicit, nothing happens in the constructor)::

    with Link("/dev/ttyUSB0") as link:          # connect(): open, Start, Full
        link.start_stream(SENSOR_PACKETS)
        for frame in link.frames():             # validated frames, watchdog running
            link.drive(left_mm_s=200, right_mm_s=180)
    # close(): wheels stopped, stream paused, Start (Passive), port closed --
    # also on Ctrl-C (KeyboardInterrupt) and on any other exception.

Safety: a **watchdog** stops the wheels when no valid frame has arrived for
``watchdog_frames`` (14) frame periods, about 200 ms: counted on the injected clock,
scaled by ``time_scale`` for a virtual robot that runs faster than real time, and also
counted in bytes (14 frames' worth of bytes without a valid frame), which holds at any
speed. No valid frame for ``frame_timeout_s`` (the profile's ``link.frame_timeout_s``,
2 s), whether the robot is silent or sends bytes that never make a frame, raises
:class:`~roomba_dsl.errors.LinkError` after stopping the wheels; so does a port that
vanishes. pyserial's exceptions never leave this module.
"""

from __future__ import annotations

import contextlib
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from types import TracebackType
from typing import NoReturn, Protocol

import serial

from roomba_dsl.errors import LinkError, PortError, ProtocolError
from roomba_dsl.robot import oi
from roomba_dsl.robot.oi import Frame, OIMode

SENSOR_PACKETS: tuple[int, ...] = (7, 28, 29, 30, 31, 35, 43, 44, 45, 106)
"""What a line follower streams: bumps, the four cliff signals, the mode, the encoders,
the light bumper and its six signals (group 106). 40 bytes a frame."""

WATCHDOG_FRAMES = 14
"""No valid frame for this many frame periods (about 200 ms) stops the wheels."""


class SerialPort(Protocol):
    """What the link needs of a port: pyserial's ``Serial`` has it, and so do fakes."""

    def read(self, size: int = 1) -> bytes: ...

    def write(self, data: bytes, /) -> int | None: ...

    def close(self) -> None: ...

    def reset_input_buffer(self) -> None: ...

    @property
    def in_waiting(self) -> int: ...


Opener = Callable[[str, float], SerialPort]
"""Opens a port URL with a read timeout in seconds."""


def open_serial(url: str, read_timeout_s: float) -> SerialPort:
    """Open ``url`` at 115200 baud, 8N1, no flow control (the OI's settings).

    Raises:
        PortError: the port does not exist, is busy or cannot be configured.
    """
    try:
        port: SerialPort = serial.serial_for_url(
            url,
            baudrate=oi.BAUD_RATE,
            bytesize=serial.EIGHTBITS,
            parity=serial.PARITY_NONE,
            stopbits=serial.STOPBITS_ONE,
            timeout=read_timeout_s,
            xonxoff=False,  # 19 is XOFF and starts every stream frame
            rtscts=False,
            dsrdtr=False,
        )
    except (serial.SerialException, OSError, ValueError) as exc:
        raise PortError(f"cannot open the robot's port {url}: {exc}") from exc
    return port


@dataclass(frozen=True, slots=True)
class LinkStats:
    """What the link has seen since connect."""

    frames: int
    skipped_bytes: int
    bad_checksums: int
    watchdog_stops: int


class Link:
    """A connection to one robot's OI; see the module docstring.

    Args:
        url: the port, for ``serial.serial_for_url``.
        mode: the mode :meth:`connect` puts the robot in (Full: a line follower crosses
            tape that Safe mode takes for a cliff).
        clock: seconds, monotonic; injected so tests need no real time.
        opener: opens the port (default :func:`open_serial`); tests pass fakes.
        time_scale: how much faster than real time the robot runs (a virtual one); scales
            the watchdog's and the stall timeout's clock.
        watchdog_frames: frame periods without a valid frame before the wheels stop.
        watchdog_min_s: the watchdog's window in wall seconds at least, however fast
            the robot runs (a virtual one at 50x would otherwise stop its wheels on
            every 4 ms stall of a busy machine: a hiccup, not a dead link).
        frame_timeout_s: robot seconds without a valid frame before :meth:`poll`
            raises LinkError: the robot is off, asleep or unplugged (nothing comes), or
            what comes is not its stream (a wrong baud rate, another device, noise).
        read_timeout_s: how long one read may wait for the first byte.
    """

    def __init__(
        self,
        url: str,
        *,
        mode: OIMode = OIMode.FULL,
        clock: Callable[[], float] = time.monotonic,
        opener: Opener = open_serial,
        time_scale: float = 1.0,
        watchdog_frames: int = WATCHDOG_FRAMES,
        watchdog_min_s: float = 0.0,
        frame_timeout_s: float = 2.0,
        read_timeout_s: float = 0.05,
    ) -> None:
        if mode is OIMode.OFF:
            raise ValueError("a link cannot put the robot in Off mode")
        self.url = url
        self.mode = mode
        self._clock = clock
        self._opener = opener
        self._time_scale = time_scale
        self._watchdog_frames = watchdog_frames
        self._watchdog_min_s = watchdog_min_s
        self._frame_timeout_s = frame_timeout_s
        self._read_timeout_s = read_timeout_s
        self._port: SerialPort | None = None
        self._parser: oi.StreamParser | None = None
        self._streaming = False
        self._moving = False
        self._last_frame_at = 0.0
        self._bytes_since_frame = 0
        self._watchdog_stops = 0

    # -- lifecycle --------------------------------------------------------------

    @property
    def is_connected(self) -> bool:
        return self._port is not None

    def connect(self) -> None:
        """Open the port and send Start and the mode command.

        Raises:
            LinkError: the port cannot be opened or written.
        """
        if self._port is not None:
            return
        self._port = self._opener(self.url, self._read_timeout_s)
        try:
            self._port.reset_input_buffer()
        except (serial.SerialException, OSError) as exc:
            self._vanished(exc)
        commands: list[oi.Command] = [oi.START]
        if self.mode is not OIMode.PASSIVE:
            commands.append(oi.mode_command(self.mode))
        self._write(oi.encode_all(commands))

    def close(self) -> None:
        """Stop the wheels, pause the stream, return the robot to Passive, close the port.

        Safe to call twice and after the port vanished; never raises for the port.
        """
        port, self._port = self._port, None
        if port is None:
            return
        goodbye: list[oi.Command] = [oi.STOP_WHEELS]
        if self._streaming:
            goodbye.append(oi.PauseResume(False))
        goodbye.append(oi.START)  # OI spec: Start -> Passive, so it charges and sleeps
        with contextlib.suppress(serial.SerialException, OSError):
            port.write(oi.encode_all(goodbye))
        with contextlib.suppress(serial.SerialException, OSError):
            port.close()
        self._streaming = False
        self._moving = False

    def __enter__(self) -> Link:
        self.connect()
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        # Ctrl-C and every other exception end here too: the wheels stop.
        self.close()

    # -- sending ----------------------------------------------------------------

    def send(self, command: oi.Command) -> None:
        """Send one command.

        Raises:
            LinkError: not connected, or the port vanished (after trying to stop).
            ValueError: the command's values are outside the OI's ranges.
        """
        self._write(oi.encode(command))

    def drive(self, left_mm_s: float, right_mm_s: float) -> None:
        """Set the wheel speeds (rounded, limited to +-500 mm/s; Drive Direct)."""
        left, right = oi.clamp_speed(left_mm_s), oi.clamp_speed(right_mm_s)
        self.send(oi.DriveDirect(left_mm_s=left, right_mm_s=right))
        self._moving = left != 0 or right != 0

    def stop(self) -> None:
        """Stop both wheels."""
        self.drive(0, 0)

    def start_stream(self, packet_ids: Sequence[int] = SENSOR_PACKETS) -> None:
        """Ask for a frame of ``packet_ids`` every 15 ms; :meth:`frames` then yields them.

        Raises:
            ProtocolError: the frame would not fit in 15 ms at 115200 baud.
            ValueError: an unknown packet id.
        """
        ids = tuple(packet_ids)
        length = oi.frame_length(ids)
        if length > oi.MAX_FRAME_BYTES:
            raise ProtocolError(
                f"a stream of packets {list(ids)} needs {length} bytes a frame; "
                f"115200 baud carries about {oi.MAX_FRAME_BYTES} in 15 ms"
            )
        self._parser = oi.StreamParser(ids)
        self.send(oi.Stream(ids))
        self._streaming = True
        now = self._clock()
        self._last_frame_at = now
        self._bytes_since_frame = 0

    def pause_stream(self) -> None:
        """Pause the stream (the robot keeps the list)."""
        self.send(oi.PauseResume(False))
        self._streaming = False

    def resume_stream(self) -> None:
        """Resume a paused stream."""
        if self._parser is None:
            raise ProtocolError("no stream to resume: call start_stream first")
        self.send(oi.PauseResume(True))
        self._streaming = True
        self._last_frame_at = self._clock()
        self._bytes_since_frame = 0

    # -- receiving --------------------------------------------------------------

    def poll(self) -> list[Frame]:
        """Read what has arrived (waiting up to the read timeout); return its frames.

        Runs the watchdog: too long, or too many bytes, without a valid frame stops
        the wheels (once; the next drive command re-arms it).

        Raises:
            ProtocolError: no stream was started.
            LinkError: the port vanished, or no valid frame came for
                ``frame_timeout_s`` while streaming (silence or garbage).
        """
        parser = self._parser
        if parser is None or not self._streaming:
            raise ProtocolError("no stream is running: call start_stream first")
        port = self._require_port()
        # At least the rest of the frame being received: pyserial's socket:// says only
        # whether bytes wait (in_waiting is 0 or 1), and one byte a read cannot keep up
        # with a virtual robot at 50x (40 reads a frame: about 20x real time at most).
        wanted = max(port.in_waiting, parser.frame_length - parser.pending, 1)
        try:
            chunk = port.read(wanted)
        except (serial.SerialException, OSError) as exc:
            self._vanished(exc)
        now = self._clock()
        frames = parser.feed(chunk) if chunk else []
        if frames:
            self._last_frame_at = now
            self._bytes_since_frame = 0
        else:
            self._bytes_since_frame += len(chunk)
            self._watchdog(now, parser.frame_length)
            if (now - self._last_frame_at) * self._time_scale >= self._frame_timeout_s:
                self._stop_quietly()
                raise LinkError(self._no_frame_message())
        return frames

    def frames(self) -> Iterator[Frame]:
        """Validated stream frames as they arrive, forever (until an error or a break)."""
        while True:
            yield from self.poll()

    def query(self, packet_ids: Sequence[int], timeout_s: float = 0.5) -> dict[int, int]:
        """Ask for packets once (Query List) and wait for the reply; not while streaming.

        Raises:
            ProtocolError: a stream is running, or no whole reply came in ``timeout_s``.
            LinkError: the port vanished.
        """
        if self._streaming:
            raise ProtocolError("pause the stream before a Query List: the replies would mix")
        ids = tuple(packet_ids)
        size = oi.reply_size(ids)
        self.send(oi.QueryList(ids))
        port = self._require_port()
        reply = b""
        deadline = self._clock() + timeout_s / self._time_scale
        while len(reply) < size:
            try:
                reply += port.read(size - len(reply))
            except (serial.SerialException, OSError) as exc:
                self._vanished(exc)
            if len(reply) < size and self._clock() >= deadline:
                raise ProtocolError(
                    f"no reply to a Query List of {list(ids)} within {timeout_s:g} s "
                    f"({len(reply)} of {size} bytes)"
                )
        return oi.decode_reply(ids, reply)

    def stats(self) -> LinkStats:
        parser_stats = self._parser.stats if self._parser else oi.ParserStats()
        return LinkStats(
            parser_stats.frames,
            parser_stats.skipped_bytes,
            parser_stats.bad_checksums,
            self._watchdog_stops,
        )

    # -- internals --------------------------------------------------------------

    def _watchdog(self, now: float, frame_length: int) -> None:
        if not self._moving:
            return
        window_s = max(
            self._watchdog_frames * oi.STREAM_PERIOD_S / self._time_scale, self._watchdog_min_s
        )
        late = now - self._last_frame_at >= window_s
        garbled = self._bytes_since_frame >= self._watchdog_frames * frame_length
        if late or garbled:
            self._watchdog_stops += 1
            self.stop()

    def _no_frame_message(self) -> str:
        seconds = f"{self._frame_timeout_s:g} s"
        if not self._bytes_since_frame:
            return (
                f"{self.url}: the robot sent nothing for {seconds}; is it on, awake and "
                "connected? (a sleeping Roomba answers nothing until its Clean button or "
                "the BRC pin wakes it)"
            )
        return (
            f"{self.url}: no valid stream frame for {seconds}, though "
            f"{self._bytes_since_frame} bytes came; is this a Roomba's Open Interface at "
            f"{oi.BAUD_RATE} baud? (a wrong baud rate, another device on the port or a bad "
            "cable garbles the stream)"
        )

    def _require_port(self) -> SerialPort:
        if self._port is None:
            raise LinkError(f"{self.url}: not connected (call connect() or use `with`)")
        return self._port

    def _write(self, data: bytes) -> None:
        port = self._require_port()
        try:
            port.write(data)
        except (serial.SerialException, OSError) as exc:
            self._vanished(exc)

    def _stop_quietly(self) -> None:
        if self._port is not None:
            with contextlib.suppress(serial.SerialException, OSError):
                self._port.write(oi.encode(oi.STOP_WHEELS))
        self._moving = False

    def _vanished(self, exc: BaseException) -> NoReturn:
        """Try to stop the wheels, close, and raise LinkError: the port is gone."""
        self._stop_quietly()
        port, self._port = self._port, None
        if port is not None:
            with contextlib.suppress(serial.SerialException, OSError):
                port.close()
        self._streaming = False
        raise LinkError(f"{self.url}: the serial port vanished ({exc})") from exc
