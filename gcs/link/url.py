"""`--connect` URLs checked before anything is opened, so a typo is a one-line input error
(exit 2), not a Python message from deep inside pymavlink.

Accepted: udpin:HOST:PORT, udpout:HOST:PORT, udp:HOST:PORT (= udpin), tcp:HOST:PORT,
tcpin:HOST:PORT, and a serial device path with an optional baud rate (/dev/ttyUSB0,57600;
COM3,115200). Pure: no I/O.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from gcs.errors import UserError

NETWORK_SCHEMES = ("udpin", "udpout", "udp", "tcp", "tcpin")
DEFAULT_SERIAL_BAUD = 57600
_HOST = re.compile(r"^[A-Za-z0-9]([A-Za-z0-9.\-]*[A-Za-z0-9])?$")
_COLON_BAUD = re.compile(r":[0-9]+$")
_WINDOWS_COM = re.compile(r"^COM[0-9]+$", re.IGNORECASE)
EXAMPLES = "udpin:0.0.0.0:14540, udpout:127.0.0.1:14580, tcp:127.0.0.1:5760, /dev/ttyUSB0,57600"


@dataclass(frozen=True)
class ConnectUrl:
    """A validated `--connect` URL: scheme ("serial" for a device), host/port or device/baud."""

    scheme: str
    host: str = ""
    port: int = 0
    device: str = ""
    baud: int = DEFAULT_SERIAL_BAUD

    @property
    def pymavlink_url(self) -> str:
        """The string pymavlink's mavlink_connection understands (serial: the bare device)."""
        if self.scheme == "serial":
            return self.device
        return f"{self.scheme}:{self.host}:{self.port}"


def parse_connect_url(url: str) -> ConnectUrl:
    """Validate `url`; UserError (one line, naming the value) when it is not usable."""
    bad = f"--connect {url!r}:"
    text = url.strip()
    scheme, sep, rest = text.partition(":")
    if sep and scheme.lower() in NETWORK_SCHEMES:
        host, sep2, port_text = rest.rpartition(":")
        if not sep2 or not host:
            raise UserError(f"{bad} expected {scheme}:HOST:PORT (e.g. {scheme}:127.0.0.1:14540)")
        if not _HOST.match(host):
            raise UserError(f"{bad} {host!r} is not a host name or IPv4 address")
        if not port_text.isdigit() or not 1 <= int(port_text) <= 65535:
            raise UserError(f"{bad} port {port_text!r} must be an integer in 1..65535")
        return ConnectUrl(scheme=scheme.lower(), host=host, port=int(port_text))
    device, comma, baud_text = text.partition(",")
    if device.startswith("/") or _WINDOWS_COM.match(device):
        baud = DEFAULT_SERIAL_BAUD
        if comma:
            if not baud_text.isdigit() or int(baud_text) <= 0:
                raise UserError(f"{bad} baud rate {baud_text!r} must be a positive integer")
            baud = int(baud_text)
        if _COLON_BAUD.search(device):
            raise UserError(f"{bad} write the baud rate after a comma: DEVICE,BAUD")
        return ConnectUrl(scheme="serial", device=device, baud=baud)
    raise UserError(
        f"{bad} unknown kind of endpoint; use udpin:, udpout:, udp:, tcp:, tcpin: HOST:PORT "
        f"or a serial device[,baud] (e.g. {EXAMPLES})"
    )
