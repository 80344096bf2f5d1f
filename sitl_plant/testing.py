"""A small pymavlink client for driving the emulator from tests and benchmarks (loopback only).

It plays a GCS (sysid 255 unless told otherwise): sends commands, setpoints and lockstep ticks,
and collects what the vehicle answers. Not part of the flight loop; `gcs` has its own link layer.
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterable
from typing import Any

from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mav


class PlantClient:
    """GCS-side helper around a pymavlink connection to a running emulator."""

    def __init__(
        self, vehicle_url: str, *, timeout_s: float = 5.0, source_system: int = 255
    ) -> None:
        scheme, _, rest = vehicle_url.partition(":")
        if scheme == "udpin":
            url = "udpout:" + rest
        elif scheme == "tcpin":
            url = "tcp:" + rest
        else:
            raise ValueError(f"client for {vehicle_url!r} not supported")
        self.conn: Any = mavutil.mavlink_connection(
            url, source_system=source_system, source_component=190, dialect="common"
        )
        self.conn.mav.robust_parsing = True
        self.timeout_s = timeout_s
        self.received: list[Any] = []
        self.last_time_usec = 0  # vehicle time of the last step the caller waited for

    def close(self) -> None:
        self.conn.close()

    @property
    def mav(self) -> Any:
        return self.conn.mav

    def heartbeat(self) -> None:
        self.mav.heartbeat_send(mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID, 0, 0, 0)

    def recv(self, types: str | Iterable[str] | None = None, timeout_s: float | None = None,
             condition: Any = None) -> Any:  # fmt: skip
        """Next message of `types` (optionally satisfying `condition`), or None on timeout."""
        wanted = {types} if isinstance(types, str) else (set(types) if types else None)
        deadline = time.monotonic() + (self.timeout_s if timeout_s is None else timeout_s)
        while True:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                return None
            msg = self.conn.recv_match(blocking=True, timeout=min(remaining, 0.2))
            if msg is None:
                continue
            self.received.append(msg)
            if wanted is not None and msg.get_type() not in wanted:
                continue
            if condition is not None and not condition(msg):
                continue
            return msg

    def seen(self, msg_type: str, condition: Any = None, timeout_s: float = 1.0) -> Any:
        """A `msg_type` already received (or arriving within `timeout_s`) meeting `condition`."""
        for msg in self.received:
            if msg.get_type() == msg_type and (condition is None or condition(msg)):
                return msg
        return self.recv(msg_type, timeout_s, condition=condition)

    def drain(self) -> list[Any]:
        out = []
        while (msg := self.conn.recv_match(blocking=False)) is not None:
            out.append(msg)
        self.received.extend(out)
        return out

    def command(self, command: int, *params: float, timeout_s: float | None = None) -> Any:
        """COMMAND_LONG and wait for its COMMAND_ACK (returns the ACK or None)."""
        p = list(params) + [0.0] * (7 - len(params))
        self.mav.command_long_send(1, 1, command, 0, *p)
        return self.recv("COMMAND_ACK", timeout_s, condition=lambda m: m.command == command)

    def set_interval(self, msg_id: int, rate_hz: float) -> Any:
        return self.command(mav.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, 1e6 / rate_hz)

    def attitude_target(
        self, q: Iterable[float] = (1.0, 0.0, 0.0, 0.0), thrust: float = 0.5,
        type_mask: int = 0b111, rates: tuple[float, float, float] = (0.0, 0.0, 0.0),
        boot_ms: int = 0,
    ) -> None:  # fmt: skip
        self.mav.set_attitude_target_send(boot_ms, 1, 1, type_mask, list(q), *rates, thrust)

    def tick(self) -> None:
        """An explicit lockstep tick (SYSTEM_TIME)."""
        self.mav.system_time_send(0, 0)

    def wait_time(self, min_usec: int, msg_type: str = "ODOMETRY",
                  timeout_s: float | None = None) -> Any:  # fmt: skip
        """The first `msg_type` stamped at or after `min_usec` vehicle time."""
        return self.recv(msg_type, timeout_s, condition=lambda m: m.time_usec >= min_usec)

    def param_value(self, name: str, timeout_s: float | None = None) -> Any:
        return self.recv("PARAM_VALUE", timeout_s, condition=lambda m: _pid(m.param_id) == name)


def _pid(raw: Any) -> str:
    if isinstance(raw, bytes):
        raw = raw.decode("ascii", "replace")
    return str(raw).split("\x00", 1)[0]


def px4_mode(main: int, sub: int = 0) -> int:
    return (main << 16) | (sub << 24)


def finite(*values: float) -> bool:
    return all(math.isfinite(v) for v in values)
