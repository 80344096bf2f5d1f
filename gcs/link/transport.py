"""Byte transports under the MAVLink link: a real one over pymavlink's sockets/serial, and an
in-memory mock for unit tests (in the spirit of httpx's MockTransport).

A transport moves raw bytes only; framing, parsing and logging happen in `MavlinkLink`, so the
same link code runs against a socket and against a test handler.
"""

from __future__ import annotations

import contextlib
import os
import select
import socket
import sys
import time
from collections import deque
from collections.abc import Callable, Iterable
from typing import Any, Protocol

from gcs.errors import UserError


class LinkError(UserError):
    """The link failed: unreachable endpoint, no heartbeat, no answer (exit code 3)."""

    exit_code = 3


class Clock(Protocol):
    """A monotonic nanosecond clock (injectable so tests run without waiting)."""

    def monotonic_ns(self) -> int: ...


class SystemClock:
    """The host's monotonic clock."""

    def monotonic_ns(self) -> int:
        return time.monotonic_ns()


class FakeClock:
    """A clock that only moves when told to (mock transports advance it on idle waits)."""

    def __init__(self, start_ns: int = 1_000_000_000) -> None:
        self.now_ns = start_ns

    def monotonic_ns(self) -> int:
        return self.now_ns

    def advance(self, dt_ns: int) -> None:
        self.now_ns += max(0, int(dt_ns))


class LockstepClock(FakeClock):
    """The ground station's clock in lockstep: it advances one control period per tick sent
    (setpoint or SYSTEM_TIME), exactly as the vehicle's does, so TIMESYNC, timeouts and
    telemetry ages are all in vehicle time and a run is independent of CPU speed."""


class Transport(Protocol):
    """Raw byte pipe to one MAVLink peer."""

    def write(self, data: bytes) -> None: ...

    def read(self, timeout_s: float) -> bytes:
        """Bytes received within `timeout_s` (b"" if none); 0 means do not block."""
        ...

    def close(self) -> None: ...


class PymavlinkTransport:
    """A transport over `pymavlink.mavutil.mavlink_connection` (udpin:, udpout:, udp:, tcpin:,
    serial). Only pymavlink's socket/serial handling is used; its own parser is bypassed.

    pymavlink prints diagnostics to stdout; while it opens the endpoint they go to stderr, so
    stdout stays the command's output (one JSON object under --json). `tcp:` goes through
    `TcpTransport` instead (pymavlink's TCP client retries with "sleeping" prints).
    """

    def __init__(self, url: str, baud: int = 57600) -> None:
        os.environ.setdefault("MAVLINK20", "1")
        from pymavlink import mavutil

        self.url = url
        try:
            with contextlib.redirect_stdout(sys.stderr):
                self._conn: Any = mavutil.mavlink_connection(
                    url,
                    baud=baud,
                    source_system=255,
                    source_component=190,
                    autoreconnect=False,
                    retries=0,
                )
        except Exception as exc:  # OSError, ValueError, and pymavlink's bare Exceptions
            raise LinkError(f"cannot open {url}: {exc}") from None

    def write(self, data: bytes) -> None:
        try:
            self._conn.write(data)
        except OSError as exc:
            raise LinkError(f"{self.url}: write failed: {exc}") from None

    def read(self, timeout_s: float) -> bytes:
        fd = getattr(self._conn, "fd", None)
        if fd is not None and timeout_s > 0:
            ready, _, _ = select.select([fd], [], [], timeout_s)
            if not ready:
                return b""
        try:
            data = self._conn.recv()
        except OSError as exc:
            raise LinkError(f"{self.url}: read failed: {exc}") from None
        if fd is None and not data and timeout_s > 0:
            time.sleep(min(timeout_s, 0.001))
        if isinstance(data, str):
            return data.encode("latin-1")
        return bytes(data) if data else b""

    def close(self) -> None:
        with contextlib.suppress(OSError):
            self._conn.close()


class UdpTransport:
    """`udpin:`/`udp:` (bind, answer every peer heard from) and `udpout:` (send to HOST:PORT)
    on a plain socket, with pymavlink's `mavudp` semantics (a write error drops the datagram,
    a refused or empty read is no data) but without `mavutil`: one `recvfrom` per read, no
    per-call wrappers, and no 0.1 s import of both pymavlink dialects on the flight path."""

    def __init__(self, scheme: str, host: str, port: int) -> None:
        os.environ.setdefault("MAVLINK20", "1")  # as PymavlinkTransport, for later mavutil use
        self.url = f"{scheme}:{host}:{port}"
        self._server = scheme != "udpout"
        self._dest: tuple[str, int] = (host, port)
        self._resolved: str | None = None
        self._clients: dict[tuple[str, int], None] = {}  # insertion-ordered set
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            if self._server:
                self._sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
                self._sock.bind((host, port))
        except OSError as exc:
            self._sock.close()
            raise LinkError(f"cannot open {self.url}: {exc}") from None
        self._sock.setblocking(False)

    def write(self, data: bytes) -> None:
        sock = self._sock
        try:
            if self._server:
                for address in self._clients:
                    sock.sendto(data, address)
            else:
                if self._resolved is None:
                    self._dest = (socket.gethostbyname(self._dest[0]), self._dest[1])
                    self._resolved = self._dest[0]
                sock.sendto(data, self._dest)
        except OSError:
            pass  # as mavudp: a datagram that cannot be sent is lost, like on a radio

    def read(self, timeout_s: float) -> bytes:
        sock = self._sock
        if timeout_s > 0:
            ready, _, _ = select.select([sock], [], [], timeout_s)
            if not ready:
                return b""
        try:
            data, addr = sock.recvfrom(_UDP_MAX_PACKET_LEN)
        except (BlockingIOError, InterruptedError, ConnectionRefusedError):
            return b""
        except OSError as exc:
            raise LinkError(f"{self.url}: read failed: {exc}") from None
        if self._server and addr not in self._clients:
            self._clients[addr] = None
        return data

    def close(self) -> None:
        with contextlib.suppress(OSError):
            self._sock.close()


_UDP_MAX_PACKET_LEN = 65535  # pymavlink's UDP_MAX_PACKET_LEN


class TcpTransport:
    """A TCP client (`tcp:HOST:PORT`, e.g. ArduPilot SITL's 5760): one connection attempt
    bounded by `connect_timeout_s`, no silent reconnects; a closed peer is a LinkError."""

    def __init__(self, host: str, port: int, connect_timeout_s: float) -> None:
        self.url = f"tcp:{host}:{port}"
        try:
            self._sock = socket.create_connection((host, port), timeout=connect_timeout_s)
        except OSError as exc:
            raise LinkError(f"cannot connect to {self.url}: {exc}") from None
        # reads wait in select(); a write blocks at most WRITE_TIMEOUT_S (a full send buffer
        # means the peer stopped reading: a link failure, not a frame silently cut in half)
        self._sock.settimeout(self.WRITE_TIMEOUT_S)
        self._sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)

    WRITE_TIMEOUT_S = 1.0

    def write(self, data: bytes) -> None:
        try:
            self._sock.sendall(data)
        except OSError as exc:
            raise LinkError(f"{self.url}: write failed: {exc}") from None

    def read(self, timeout_s: float) -> bytes:
        ready, _, _ = select.select([self._sock], [], [], max(timeout_s, 0.0))
        if not ready:
            return b""
        try:
            data = self._sock.recv(65536)
        except OSError as exc:
            raise LinkError(f"{self.url}: read failed: {exc}") from None
        if not data:
            raise LinkError(f"{self.url}: the vehicle closed the connection")
        return data

    def close(self) -> None:
        with contextlib.suppress(OSError):
            self._sock.close()


def open_transport(url: str, connect_timeout_s: float) -> Transport:
    """The transport for a `--connect` URL, validated first (UserError, exit 2, when malformed;
    LinkError, exit 3, when it cannot be opened)."""
    from gcs.link.url import parse_connect_url

    parsed = parse_connect_url(url)
    if parsed.scheme == "tcp":
        return TcpTransport(parsed.host, parsed.port, connect_timeout_s)
    if parsed.scheme in ("udpin", "udp", "udpout"):
        return UdpTransport(parsed.scheme, parsed.host, parsed.port)
    return PymavlinkTransport(parsed.pymavlink_url, baud=parsed.baud)


Handler = Callable[[Any], Iterable[Any]]
"""Mock vehicle: takes each decoded message the GCS sent, returns messages to answer with."""


class MockTransport:
    """An in-memory vehicle for unit tests: decodes what the GCS writes, hands each message to
    `handler`, and queues the handler's answers (encoded as MAVLink 2 from sysid 1, compid 1).

    On a read with nothing queued it advances the fake clock by the timeout instead of waiting,
    so retry/timeout logic is tested instantly.
    """

    def __init__(
        self,
        handler: Handler | None = None,
        clock: FakeClock | None = None,
        system_id: int = 1,
        component_id: int = 1,
    ) -> None:
        from pymavlink.dialects.v20 import ardupilotmega as mavlink2

        self.handler = handler
        self.clock = clock
        self.sent: list[Any] = []
        self.raw_sent: list[bytes] = []
        self._queue: deque[bytes] = deque()
        self._parser: Any = mavlink2.MAVLink(None, srcSystem=system_id, srcComponent=component_id)
        self._parser.robust_parsing = True
        self.closed = False

    def push(self, msg: Any) -> None:
        """Queue a message as if the vehicle had sent it."""
        self._queue.append(bytes(msg.pack(self._parser)))
        self._parser.seq = (self._parser.seq + 1) % 256

    def push_bytes(self, data: bytes) -> None:
        self._queue.append(data)

    def write(self, data: bytes) -> None:
        self.raw_sent.append(data)
        msgs = self._parser.parse_buffer(data) or []
        for msg in msgs:
            if msg.get_type() == "BAD_DATA":
                continue
            self.sent.append(msg)
            if self.handler is not None:
                for answer in self.handler(msg):
                    self.push(answer)

    def read(self, timeout_s: float) -> bytes:
        if self._queue:
            return self._queue.popleft()
        if self.clock is not None:
            self.clock.advance(int(timeout_s * 1e9))
        return b""

    def close(self) -> None:
        self.closed = True

    def sent_of_type(self, name: str) -> list[Any]:
        return [m for m in self.sent if m.get_type() == name]
