"""The link budget of a flight (issue 12 item 10): what the telemetry, the setpoints, the
heartbeats and TIMESYNC need in bytes per second each way, against what the link carries, and
the rates that fit.

A serial radio of N baud carries N / 10 bytes/s each way (8 data bits + start + stop). At 57600
baud (5760 B/s) PX4's default streams alone (~9 kB/s) do not fit, nor do 100 Hz setpoints
(SET_ATTITUDE_TARGET is 51 bytes on the wire: 5.1 kB/s). Frame sizes: MAVLink 2 framing (10
header bytes + payload + 2 checksum bytes, unsigned) around the dialect's full payload length
(pymavlink's message definitions, extensions included): an upper bound, since MAVLink 2 drops
trailing zero bytes. The plan keeps HEADROOM of the capacity free (bursts, command traffic,
the radio's own framing) and lowers, in this order, the emulator's SIM_TRUTH stream (a
debugging aid: off first), then the state and setpoint rates together (each a whole divisor
of the loop's tick rate, so samples fall on ticks; at each rate PX4's ODOMETRY, 245 bytes,
before LOCAL_POSITION_NED + ATTITUDE_QUATERNION, 100 bytes); it refuses when even MIN_RATE_HZ
does not fit.

Pure: numbers in, a plan out (the dialect is only read for its message lengths).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cache

MAVLINK2_FRAMING_BYTES = 12  # 10 header + 2 checksum (no signature)
HEADROOM = 0.85  # share of the capacity the plan may use
MIN_RATE_HZ = 20.0  # the slowest state and setpoint stream gcs flies with
TEXT_RESERVE_BYTES_S = 60.0  # STATUSTEXTs, COMMAND_ACKs, PARAM_VALUEs now and then

# vehicle -> GCS, besides the state: (message, Hz) gcs requests or the autopilot sends anyway
STATUS_DOWN = (
    ("HEARTBEAT", 1.0),
    ("EXTENDED_SYS_STATE", 5.0),
    ("GLOBAL_POSITION_INT", 2.0),
    ("SYS_STATUS", 1.0),
    ("GPS_RAW_INT", 1.0),
    ("GPS_GLOBAL_ORIGIN", 1.0),
    ("HOME_POSITION", 0.5),
    ("TIMESYNC", 1.0),
)
# GCS -> vehicle, besides the setpoints
STATUS_UP = (("HEARTBEAT", 1.0), ("TIMESYNC", 1.0))
STATE_ODOMETRY = ("ODOMETRY",)
STATE_PAIR = ("LOCAL_POSITION_NED", "ATTITUDE_QUATERNION")


class LinkBudgetError(ValueError):
    """Even the minimum rates do not fit the link (the message says what it needs)."""


@cache
def frame_bytes(message: str) -> int:
    """Bytes of one MAVLink 2 frame of `message` (full payload: an upper bound)."""
    from pymavlink.dialects.v20 import ardupilotmega as mavlink2

    cls = getattr(mavlink2, f"MAVLink_{message.lower()}_message")
    return int(cls.unpacker.size) + MAVLINK2_FRAMING_BYTES


def _sum(items: tuple[tuple[str, float], ...]) -> float:
    return sum(frame_bytes(name) * hz for name, hz in items)


@dataclass(frozen=True)
class LinkPlan:
    """The streams of one flight. Rates in Hz; `setpoint_every`: ticks per setpoint;
    `state_every`: ticks per state sample; bytes/s each way as planned."""

    tick_rate_hz: float
    state_messages: tuple[str, ...]
    state_every: int
    setpoint_every: int
    truth_rate_hz: float
    down_bytes_s: float
    up_bytes_s: float
    capacity_bytes_s: float | None

    @property
    def state_rate_hz(self) -> float:
        return self.tick_rate_hz / self.state_every

    @property
    def setpoint_rate_hz(self) -> float:
        return self.tick_rate_hz / self.setpoint_every

    @property
    def lowered(self) -> bool:
        return self.state_every > 1 or self.setpoint_every > 1

    def describe(self) -> str:
        cap = "" if self.capacity_bytes_s is None else f" of {self.capacity_bytes_s:.0f} B/s"
        return (
            f"link budget: state {'+'.join(self.state_messages)} at {self.state_rate_hz:.1f} Hz, "
            f"setpoints at {self.setpoint_rate_hz:.1f} Hz, truth at {self.truth_rate_hz:.1f} Hz; "
            f"down {self.down_bytes_s:.0f}, up {self.up_bytes_s:.0f} B/s{cap}"
        )


def plan_link(
    tick_rate_hz: float,
    capacity_bytes_s: float | None,
    *,
    setpoint_message: str = "SET_ATTITUDE_TARGET",
    odometry: bool = True,
    pair: bool = True,
    lockstep: bool = False,
    truth: bool = False,
) -> LinkPlan:
    """The rates that fit `capacity_bytes_s` each way (None: unlimited, everything at the tick
    rate). `odometry`: the autopilot streams ODOMETRY (PX4; ArduPilot has none); `pair`: the
    port can take LOCAL_POSITION_NED + ATTITUDE_QUATERNION instead (MAVSDK cannot); `lockstep`:
    the vehicle's SYSTEM_TIME end-of-tick marker and our SYSTEM_TIME ticks travel too; `truth`:
    the emulator's SIM_TRUTH is wanted. Raises LinkBudgetError naming the minimum's needs."""
    full_state = STATE_ODOMETRY if odometry else STATE_PAIR
    truth_hz = tick_rate_hz if truth else 0.0
    if capacity_bytes_s is None:
        return _plan(tick_rate_hz, full_state, 1, 1, truth_hz, None, setpoint_message, lockstep)
    budget = HEADROOM * capacity_bytes_s
    choices = ((STATE_ODOMETRY,) if odometry else ()) + ((STATE_PAIR,) if pair or not odometry
                                                         else ())  # fmt: skip
    smallest = min(choices, key=lambda s: sum(map(frame_bytes, s)))
    slowest = max(1, math.floor(tick_rate_hz / MIN_RATE_HZ))
    for every in range(1, slowest + 1):  # the highest rate first, the full state first
        for state in dict.fromkeys((full_state, smallest)):
            plan = _plan(tick_rate_hz, state, every, every, 0.0, capacity_bytes_s,
                         setpoint_message, lockstep)  # fmt: skip
            if plan.down_bytes_s <= budget and plan.up_bytes_s <= budget:
                return _with_truth(plan, budget, truth_hz, setpoint_message, lockstep)
    worst = _plan(tick_rate_hz, smallest, slowest, slowest, 0.0, capacity_bytes_s,
                  setpoint_message, lockstep)  # fmt: skip
    raise LinkBudgetError(
        f"link budget: {capacity_bytes_s:.0f} B/s each way ({HEADROOM:.0%} usable: "
        f"{budget:.0f}) cannot carry the minimum: state {'+'.join(smallest)} and setpoints at "
        f"{worst.state_rate_hz:.1f} Hz with the status streams need {worst.down_bytes_s:.0f} "
        f"B/s down and {worst.up_bytes_s:.0f} B/s up: use a faster link (--baud) or a lower "
        "--rate"
    )


def _with_truth(plan: LinkPlan, budget: float, truth_hz: float, setpoint_message: str,
                lockstep: bool) -> LinkPlan:  # fmt: skip
    """The truth stream at the state's rate when it fits, else off."""
    if truth_hz <= 0.0:
        return plan
    rate = min(truth_hz, plan.state_rate_hz)
    if plan.down_bytes_s + frame_bytes("DEBUG_FLOAT_ARRAY") * rate > budget:
        return plan
    return _plan(plan.tick_rate_hz, plan.state_messages, plan.state_every, plan.setpoint_every,
                 rate, plan.capacity_bytes_s, setpoint_message, lockstep)  # fmt: skip


def _plan(tick_hz: float, state: tuple[str, ...], state_every: int, setpoint_every: int,
          truth_hz: float, capacity: float | None, setpoint_message: str,
          lockstep: bool) -> LinkPlan:  # fmt: skip
    state_hz = tick_hz / state_every
    sp_hz = tick_hz / setpoint_every
    down = (
        sum(map(frame_bytes, state)) * state_hz
        + _sum(STATUS_DOWN)
        + frame_bytes("DEBUG_FLOAT_ARRAY") * truth_hz
        + TEXT_RESERVE_BYTES_S
        + (frame_bytes("SYSTEM_TIME") * tick_hz if lockstep else 0.0)
    )
    up = frame_bytes(setpoint_message) * sp_hz + _sum(STATUS_UP) + TEXT_RESERVE_BYTES_S
    if lockstep:
        up += frame_bytes("SYSTEM_TIME") * (tick_hz - sp_hz)  # the ticks between setpoints
    return LinkPlan(tick_hz, state, state_every, setpoint_every, truth_hz, down, up, capacity)
