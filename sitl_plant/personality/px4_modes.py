"""PX4's mode numbers (custom_mode = main << 16 | sub << 24), the modes the emulator flies, their
display names, and the failsafe actions COM_OBL_RC_ACT / NAV_DLL_ACT select
(`src/modules/commander/px4_custom_mode.h`, commander's parameter definitions)."""

from __future__ import annotations

MAIN_MANUAL, MAIN_ALTCTL, MAIN_POSCTL, MAIN_AUTO = 1, 2, 3, 4
MAIN_ACRO, MAIN_OFFBOARD, MAIN_STABILIZED = 5, 6, 7
SUB_READY, SUB_TAKEOFF, SUB_LOITER, SUB_MISSION, SUB_RTL, SUB_LAND = 1, 2, 3, 4, 5, 6

# Internal mode name -> (main, sub)
PX4_MODES: dict[str, tuple[int, int]] = {
    "POSCTL": (MAIN_POSCTL, 0),
    "OFFBOARD": (MAIN_OFFBOARD, 0),
    "TAKEOFF": (MAIN_AUTO, SUB_TAKEOFF),
    "HOLD": (MAIN_AUTO, SUB_LOITER),
    "RTL": (MAIN_AUTO, SUB_RTL),
    "LAND": (MAIN_AUTO, SUB_LAND),
}
BY_CODE = {code: name for name, code in PX4_MODES.items()}
DISPLAY = {
    "POSCTL": "Position",
    "OFFBOARD": "Offboard",
    "TAKEOFF": "Takeoff",
    "HOLD": "Hold",
    "RTL": "Return",
    "LAND": "Land",
}

# COM_OBL_RC_ACT: 0 Position, 1 Altitude, 2 Manual, 3 Return, 4 Land, 5 Hold, 6 Terminate,
# 7 Disarm. Without RC the emulator flies Position/Altitude as position hold (sticks centred)
# and Manual as Hold.
OBL_ACTIONS = {0: "POSCTL", 1: "POSCTL", 2: "HOLD", 3: "RTL", 4: "LAND", 5: "HOLD"}
# NAV_DLL_ACT: 0 disabled, 1 Hold, 2 Return, 3 Land, 5 Terminate, 6 Disarm.
DLL_ACTIONS = {1: "HOLD", 2: "RTL", 3: "LAND"}

__all__ = [
    "BY_CODE",
    "DISPLAY",
    "DLL_ACTIONS",
    "MAIN_ACRO",
    "MAIN_ALTCTL",
    "MAIN_AUTO",
    "MAIN_MANUAL",
    "MAIN_OFFBOARD",
    "MAIN_POSCTL",
    "MAIN_STABILIZED",
    "OBL_ACTIONS",
    "PX4_MODES",
    "SUB_LAND",
    "SUB_LOITER",
    "SUB_MISSION",
    "SUB_READY",
    "SUB_RTL",
    "SUB_TAKEOFF",
]
