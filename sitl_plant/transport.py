"""The emulator's one MAVLink link over a socket (udpin:, udpout: or tcpin:): `Transport`.

It receives datagrams or TCP chunks (with their udpin senders), routes each outgoing frame to
the ground stations that should hear it (`sitl_plant/routing.py`) and sends a burst's frames in
shared datagrams. It neither parses nor frames MAVLink (`sitl_plant.endpoint` does).
"""

from __future__ import annotations

import contextlib
import selectors
import socket
import time

from sitl_plant.emulator_config import EmulatorError, parse_url
from sitl_plant.routing import PeerTable

DATAGRAM_MAX_BYTES = 1472
"""A burst's frames share UDP datagrams of whole frames up to this size (Ethernet's MTU minus
the IP and UDP headers), as ArduPilot SITL's UDP ports do (`libraries/AP_HAL_SITL/
UARTDriver.cpp`: `mavlink_packetise`, "keep as a single UDP packet"): one send per burst
instead of one per frame (issue 18). Receivers parse byte streams, so frames are unchanged."""


class Transport:
    """One MAVLink link over a socket; `poll` returns received chunks, `send` writes bytes."""

    def __init__(self, url: str) -> None:
        self.scheme, host, port = parse_url(url)
        self.host = host
        self._peer: tuple[str, int] | None = None
        self._peers = PeerTable()  # udpin: every ground station that has sent us something
        self._client: socket.socket | None = None
        self._queued: list[tuple[tuple[tuple[str, int], ...], bytearray]] = []
        self.sel = selectors.DefaultSelector()
        try:
            if self.scheme == "tcpin":
                self.sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
                self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
                self.sock.bind((host, port))
                self.sock.listen(1)
            else:
                self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
                self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
                if self.scheme == "udpin":
                    self.sock.bind((host, port))
                else:
                    self.sock.bind(
                        ("0.0.0.0" if host not in ("127.0.0.1", "localhost") else host, 0)
                    )
                    self._peer = (host, port)
        except OSError as exc:
            raise EmulatorError(f"listen URL {url!r}: {exc.strerror or exc}") from None
        self.sock.setblocking(False)
        self.sel.register(self.sock, selectors.EVENT_READ)
        bound_port = self.sock.getsockname()[1] if self.scheme != "udpout" else port
        self.url = f"{self.scheme}:{host}:{bound_port}"

    def poll(self, timeout_s: float) -> list[tuple[bytes, tuple[str, int] | None]]:
        """(datagram or TCP chunk, its sender for udpin, else None) received within timeout."""
        chunks: list[tuple[bytes, tuple[str, int] | None]] = []
        for key, _ in self.sel.select(max(0.0, timeout_s)):
            sock = key.fileobj
            assert isinstance(sock, socket.socket)
            if sock is self.sock and self.scheme == "tcpin":
                self._accept()
                continue
            self._drain(sock, chunks)
        return chunks

    def _accept(self) -> None:
        try:
            client, _ = self.sock.accept()
        except OSError:
            return
        if self._client is not None:
            self._close_client()
        client.setblocking(False)
        client.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self._client = client
        self.sel.register(client, selectors.EVENT_READ)

    def _close_client(self) -> None:
        if self._client is not None:
            with contextlib.suppress(Exception):
                self.sel.unregister(self._client)
            with contextlib.suppress(OSError):
                self._client.close()
            self._client = None

    def adopt(self, addr: tuple[str, int] | None, datagram: bytes) -> None:
        """udpin: `addr` (the sender of an accepted datagram) is a ground station from now on:
        the latest peer, and a channel of the routing table, which learns the system ids it
        sends from (`sitl_plant/routing.py`)."""
        if addr is not None and self.scheme == "udpin":
            self._peer = addr
            self._peers.heard(addr, datagram, time.monotonic())

    def _drain(
        self, sock: socket.socket, chunks: list[tuple[bytes, tuple[str, int] | None]]
    ) -> None:
        for _ in range(1000):
            addr: tuple[str, int] | None = None
            try:
                if self.scheme == "tcpin":
                    data = sock.recv(65536)
                    if not data:
                        self._close_client()
                        return
                else:
                    data, addr = sock.recvfrom(65536)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                if self.scheme == "tcpin":
                    self._close_client()
                return  # e.g. ICMP port unreachable surfacing on UDP: keep serving
            chunks.append((data, addr))

    def send(self, data: bytes) -> None:
        """Queue one frame for its peers (decided now: the routing of this moment); it goes out
        with the rest of the burst at `flush`."""
        if self.scheme == "udpin":
            # Several ground stations: routed as ArduPilot does (sitl_plant/routing.py).
            dests = tuple(self._peers.destinations(data, time.monotonic()))
        elif self.scheme == "udpout":
            dests = () if self._peer is None else (self._peer,)
        else:
            dests = ()  # tcpin: the one client at flush
        queued = self._queued
        if (
            queued
            and queued[-1][0] == dests
            and len(queued[-1][1]) + len(data)
            <= (DATAGRAM_MAX_BYTES if self.scheme != "tcpin" else 1 << 16)
        ):
            queued[-1][1].extend(data)
        else:
            queued.append((dests, bytearray(data)))

    def flush(self) -> None:
        """Write the queued frames: consecutive frames for the same peers share a datagram
        (whole frames, at most DATAGRAM_MAX_BYTES); a full socket buffer or a vanished peer
        drops that datagram only, like a radio would."""
        queued, self._queued = self._queued, []
        for dests, data in queued:
            try:
                if self.scheme == "tcpin":
                    if self._client is not None:
                        self._client.sendall(data)
                else:
                    for addr in dests:
                        self._sendto(data, addr)
            except (BlockingIOError, InterruptedError):
                pass
            except OSError:
                self._close_client()

    def _sendto(self, data: bytes | bytearray, addr: tuple[str, int]) -> None:
        """One datagram to one peer; a full buffer or a vanished peer drops only this one."""
        with contextlib.suppress(BlockingIOError, InterruptedError, OSError):
            self.sock.sendto(data, addr)

    def close(self) -> None:
        self._close_client()
        with contextlib.suppress(Exception):
            self.sel.unregister(self.sock)
        self.sock.close()
        self.sel.close()
