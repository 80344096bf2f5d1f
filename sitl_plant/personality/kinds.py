"""Names the personalities share: what a setpoint commands, what the navigator is doing.

String enums (`StrEnum`), so logs and reprs read as before and a comparison with the old string
still holds; code uses the members.
"""

from __future__ import annotations

from enum import StrEnum


class SetpointKind(StrEnum):
    """What an `InnerSetpoint` commands."""

    ATTITUDE = "attitude"  # q + thrust (or climb rate), body/yaw-rate feed-forward
    RATES = "rates"  # body rates + thrust (or climb rate)
    TORQUE = "torque"  # normalised torques + thrust (emulator extension)
    POSITION = "position"  # position / velocity / acceleration target


class Navigator(StrEnum):
    """Which navigator a mode runs (`Personality.nav_mode_for`)."""

    HOLD = "hold"
    TAKEOFF = "takeoff"
    LAND = "land"
    RTL = "rtl"
    IDLE = "idle"


class NavKind(StrEnum):
    """What the emulator's own navigator is doing now (`NavState.kind`)."""

    HOLD = "hold"
    TAKEOFF = "takeoff"
    LAND = "land"
    RTL_CLIMB = "rtl_climb"
    RTL_RETURN = "rtl_return"
    RTL_LAND = "rtl_land"
    OFFBOARD = "offboard"  # flying an offboard/guided position setpoint
