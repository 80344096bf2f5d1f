"""Per-autopilot facts (PX4, ArduPilot Copter): mode encodings, which modes hold and land,
which parameters matter, and how a thrust force becomes the autopilot's thrust number.

Pure: no I/O. Sources: DESIGN §4 (verified in the autopilots' sources) and the MAVLink spec.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import StrEnum

from flightdefs.mavlink_ids import (
    MAV_AUTOPILOT_ARDUPILOTMEGA,
    MAV_AUTOPILOT_PX4,
    MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
    MAV_MODE_FLAG_SAFETY_ARMED,
    MAV_PARAM_TYPE_INT8,
    MAV_PARAM_TYPE_INT32,
)
from gcs.errors import UserError

GUID_OPTIONS_THRUST_BIT = 8  # ArduPilot: SET_ATTITUDE_TARGET thrust is thrust, not climb rate


class AutopilotKind(StrEnum):
    PX4 = "px4"
    ARDUPILOT = "ardupilot"


class Mode(StrEnum):
    """The modes the supervisor reasons about (anything else is OTHER)."""

    OFFBOARD = "offboard"  # PX4 OFFBOARD; ArduPilot GUIDED / GUIDED_NOGPS
    HOLD = "hold"  # PX4 AUTO.LOITER; ArduPilot LOITER
    LAND = "land"
    TAKEOFF = "takeoff"  # PX4 AUTO.TAKEOFF (ArduPilot takes off inside GUIDED)
    RTL = "rtl"
    MANUAL = "manual"  # any pilot mode (PX4 POSCTL/ALTCTL/..., ArduPilot STABILIZE/ALT_HOLD/...)
    OTHER = "other"


_PX4_MAIN = {1: "MANUAL", 2: "ALTCTL", 3: "POSCTL", 4: "AUTO", 5: "ACRO", 6: "OFFBOARD",
             7: "STABILIZED", 8: "RATTITUDE"}  # fmt: skip
_PX4_AUTO_SUB = {1: "READY", 2: "TAKEOFF", 3: "LOITER", 4: "MISSION", 5: "RTL", 6: "LAND",
                 8: "FOLLOW_TARGET", 9: "PRECLAND"}  # fmt: skip
_ARDU_MODES = {0: "STABILIZE", 1: "ACRO", 2: "ALT_HOLD", 3: "AUTO", 4: "GUIDED", 5: "LOITER",
               6: "RTL", 7: "CIRCLE", 9: "LAND", 11: "DRIFT", 13: "SPORT", 16: "POSHOLD",
               17: "BRAKE", 20: "GUIDED_NOGPS", 21: "SMART_RTL"}  # fmt: skip


@dataclass(frozen=True)
class ThrustMap:
    """Collective thrust force -> the autopilot's normalised thrust command in [0, 1].

    The command t produces F = F_max * c(t) with c(t) = (1-k) t + k t^2 (PX4's THR_MDL_FAC
    model; k = 0 is linear). F_max is not known on a real vehicle, but the hover command is:
    c(t_hover) * F_max = m g. So F / (m g) = c(t) / c(t_hover), inverted for t.
    """

    hover_thrust_norm: float
    hover_thrust_n: float
    curve_factor: float = 0.0

    def __post_init__(self) -> None:
        if not 0.0 < self.hover_thrust_norm < 1.0 or not math.isfinite(self.hover_thrust_norm):
            raise UserError(f"hover thrust {self.hover_thrust_norm!r} must be in (0, 1)")
        if not 0.0 <= self.curve_factor <= 1.0:
            raise UserError(f"thrust curve factor {self.curve_factor!r} must be in [0, 1]")
        if not self.hover_thrust_n > 0.0:
            raise UserError(f"hover thrust force {self.hover_thrust_n!r} N must be positive")

    def _curve(self, t: float) -> float:
        k = self.curve_factor
        return (1.0 - k) * t + k * t * t

    def norm_from_force(self, thrust_n: float) -> float:
        """Command for a force (unclamped: the caller clamps and records it)."""
        ratio = max(thrust_n, 0.0) / self.hover_thrust_n * self._curve(self.hover_thrust_norm)
        k = self.curve_factor
        if k <= 1e-9:
            return ratio
        return (-(1.0 - k) + math.sqrt((1.0 - k) ** 2 + 4.0 * k * ratio)) / (2.0 * k)

    def force_from_norm(self, t: float) -> float:
        return self.hover_thrust_n * self._curve(t) / self._curve(self.hover_thrust_norm)


@dataclass(frozen=True)
class ParamChange:
    """A parameter value gcs needs before it flies: set with --yes, else a refusal."""

    name: str
    current: float
    wanted: float
    param_type: int  # MAV_PARAM_TYPE_* of the parameter
    why: str

    def describe(self) -> str:
        return f"{self.name}={self.current:g} -> {self.wanted:g} ({self.why})"


@dataclass(frozen=True)
class ModeRequest:
    """MAV_CMD_DO_SET_MODE parameters 1..3 for one mode."""

    base_mode: int
    custom_main: int
    custom_sub: int = 0

    def params(self) -> list[float]:
        return [float(self.base_mode), float(self.custom_main), float(self.custom_sub)]


class AutopilotFacts:
    """What differs between PX4 and ArduPilot, behind one interface."""

    kind: AutopilotKind
    # parameters the preflight reads (missing ones are reported, not fatal unless needed)
    params: tuple[str, ...]
    hover_param: str
    needs_prestream: bool

    def decode_mode(self, custom_mode: int) -> tuple[Mode, str]:
        raise NotImplementedError

    def mode_request(self, mode: Mode) -> ModeRequest:
        raise NotImplementedError

    def offboard_timeout_s(self, params: dict[str, float]) -> float | None:
        raise NotImplementedError

    def takeoff_params(self, altitude_m: float, home_amsl_m: float | None) -> list[float]:
        raise NotImplementedError

    def thrust_map(
        self, params: dict[str, float], hover_thrust_n: float, hover_override: float | None = None
    ) -> ThrustMap:
        """The force -> command map. The hover command is the autopilot's parameter; only when
        it could not be read, `hover_override` (`--hover-thrust`); neither: UserError, since a
        guessed hover thrust on a real vehicle climbs or drops at full authority."""
        raise NotImplementedError

    def hover_norm(self, params: dict[str, float], hover_override: float | None) -> float:
        value = params.get(self.hover_param)
        if value is not None:
            return value
        if hover_override is not None:
            return hover_override
        raise UserError(
            f"{self.kind.value}: parameter {self.hover_param} could not be read; refusing to "
            "guess the hover thrust: pass --hover-thrust T (the vehicle's hover command, 0..1)"
        )

    def thrust_is_climb_rate(self, params: dict[str, float]) -> bool:
        return False

    def required_changes(self, params: dict[str, float], attitude_law: bool) -> list[ParamChange]:
        """Parameters whose value makes the setpoints mean something else than gcs sends."""
        return []

    def flies_without_gps(self, gps_present: bool | None) -> bool:
        """Switch to the no-GPS offboard mode (ArduPilot GUIDED_NOGPS) for this vehicle."""
        return False

    def use_nogps(self) -> None:
        """Fly the no-GPS offboard mode from now on (only where `flies_without_gps`)."""
        raise NotImplementedError

    def offboard_mode_name(self) -> str:
        raise NotImplementedError


class Px4Facts(AutopilotFacts):
    """PX4: custom_mode = main << 16 | sub << 24; OFFBOARD needs > 1 s of setpoints first."""

    # the same facts as ArduPilotFacts, laid out alike on purpose (tests/unit/test_autopilot.py)
    kind = AutopilotKind.PX4
    params = ("MPC_THR_HOVER", "THR_MDL_FAC", "COM_OF_LOSS_T", "COM_OBL_RC_ACT", "MIS_TAKEOFF_ALT")
    hover_param = "MPC_THR_HOVER"
    needs_prestream = True

    def __init__(self, invert_thr_mdl_fac: bool = False) -> None:
        # PX4's mixer (FunctionMotors) already inverts THR_MDL_FAC on the motor outputs, so the
        # collective command is linear in thrust: t = F / (m g) * MPC_THR_HOVER. Invert it here
        # only for a setup whose command is not compensated downstream (--invert-thr-mdl-fac,
        # see docs/guide_px4_sitl.md).
        self.invert_thr_mdl_fac = invert_thr_mdl_fac

    def decode_mode(self, custom_mode: int) -> tuple[Mode, str]:
        main = (custom_mode >> 16) & 0xFF
        sub = (custom_mode >> 24) & 0xFF
        name = _PX4_MAIN.get(main, f"MAIN{main}")
        if main == 4:
            subname = _PX4_AUTO_SUB.get(sub, f"SUB{sub}")
            name = f"AUTO.{subname}"
            mode = {
                2: Mode.TAKEOFF,
                3: Mode.HOLD,
                5: Mode.RTL,
                6: Mode.LAND,
                9: Mode.LAND,
            }.get(sub, Mode.OTHER)
            return mode, name
        if main == 6:
            return Mode.OFFBOARD, name
        if main in _PX4_MAIN:
            return Mode.MANUAL, name
        return Mode.OTHER, name

    def mode_request(self, mode: Mode) -> ModeRequest:
        base = MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | MAV_MODE_FLAG_SAFETY_ARMED
        table = {
            Mode.OFFBOARD: (6, 0),
            Mode.HOLD: (4, 3),
            Mode.LAND: (4, 6),
            Mode.TAKEOFF: (4, 2),
            Mode.RTL: (4, 5),
        }
        if mode not in table:
            raise ValueError(f"PX4: no mode request for {mode}")
        main, sub = table[mode]
        return ModeRequest(base, main, sub)

    def offboard_timeout_s(self, params: dict[str, float]) -> float | None:
        return params.get("COM_OF_LOSS_T")

    def offboard_mode_name(self) -> str:
        return "OFFBOARD"

    def takeoff_params(self, altitude_m: float, home_amsl_m: float | None) -> list[float]:
        # param7 is AMSL; NaN makes PX4 use MIS_TAKEOFF_ALT
        alt = math.nan if home_amsl_m is None else home_amsl_m + altitude_m
        return [-1.0, 0.0, 0.0, math.nan, math.nan, math.nan, alt]

    def thrust_map(
        self, params: dict[str, float], hover_thrust_n: float, hover_override: float | None = None
    ) -> ThrustMap:
        hover = self.hover_norm(params, hover_override)
        k = params.get("THR_MDL_FAC", 0.0) if self.invert_thr_mdl_fac else 0.0
        return ThrustMap(hover, hover_thrust_n, k)


class ArduPilotFacts(AutopilotFacts):
    """ArduPilot Copter: custom_mode is the mode number; SET_ATTITUDE_TARGET works in GUIDED
    and GUIDED_NOGPS; thrust is a climb rate unless GUID_OPTIONS bit 3 (8) is set."""

    # the same facts as Px4Facts, laid out alike on purpose (tests/unit/test_autopilot.py)
    kind = AutopilotKind.ARDUPILOT
    params = ("MOT_THST_HOVER", "GUID_OPTIONS", "GUID_TIMEOUT", "FS_GCS_ENABLE", "ATC_ANGLE_BOOST")
    hover_param = "MOT_THST_HOVER"
    needs_prestream = False

    def __init__(self, nogps: bool = False) -> None:
        self.nogps = nogps

    def decode_mode(self, custom_mode: int) -> tuple[Mode, str]:
        name = _ARDU_MODES.get(custom_mode, f"MODE{custom_mode}")
        mode = {4: Mode.OFFBOARD, 20: Mode.OFFBOARD, 5: Mode.HOLD, 9: Mode.LAND, 6: Mode.RTL}.get(
            custom_mode
        )
        if mode is None:
            mode = Mode.MANUAL if custom_mode in _ARDU_MODES else Mode.OTHER
        return mode, name

    def mode_request(self, mode: Mode) -> ModeRequest:
        base = MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        table = {
            Mode.OFFBOARD: 20 if self.nogps else 4,
            Mode.TAKEOFF: 4,  # ArduPilot takes off in GUIDED
            Mode.HOLD: 9 if self.nogps else 5,  # LOITER needs a position estimate
            Mode.LAND: 9,
            Mode.RTL: 6,
        }
        if mode not in table:
            raise ValueError(f"ArduPilot: no mode request for {mode}")
        return ModeRequest(base, table[mode])

    def offboard_timeout_s(self, params: dict[str, float]) -> float | None:
        return params.get("GUID_TIMEOUT")

    def use_nogps(self) -> None:
        self.nogps = True

    def offboard_mode_name(self) -> str:
        return "GUIDED_NOGPS" if self.nogps else "GUIDED"

    def takeoff_params(self, altitude_m: float, home_amsl_m: float | None) -> list[float]:
        return [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, altitude_m]  # param7: relative altitude

    def thrust_map(
        self, params: dict[str, float], hover_thrust_n: float, hover_override: float | None = None
    ) -> ThrustMap:
        # ArduPilot linearises its motors itself (MOT_THST_EXPO): linear around MOT_THST_HOVER
        return ThrustMap(self.hover_norm(params, hover_override), hover_thrust_n, 0.0)

    def thrust_is_climb_rate(self, params: dict[str, float]) -> bool:
        return not guid_options_thrust_ok(params.get("GUID_OPTIONS", 0.0))

    def required_changes(self, params: dict[str, float], attitude_law: bool) -> list[ParamChange]:
        """GUID_OPTIONS bit 3 (SET_ATTITUDE_TARGET thrust is thrust, not a climb rate) and
        ATC_ANGLE_BOOST = 0: with GUID_OPTIONS bit 3 ArduCopter passes the thrust through
        `set_throttle_out(thrust, apply_angle_boost=true)` (`mode_guided.cpp`
        `angle_control_run`), and with ATC_ANGLE_BOOST = 1 (the default) divides it by the
        cosine of the current lean (`AC_AttitudeControl_Multi::get_throttle_boosted`), on top
        of the law, which already sends the thrust for its lean: a double compensation. gcs
        requires it off rather than pre-dividing by the measured lean (which would cancel the
        boost only as far as the telemetry's lean is the one ArduCopter applies, a few ms
        later)."""
        if not attitude_law:
            return []
        out = []
        guid = params.get("GUID_OPTIONS", 0.0)
        if not guid_options_thrust_ok(guid):
            out.append(ParamChange("GUID_OPTIONS", guid, float(guid_options_with_thrust(guid)),
                                   MAV_PARAM_TYPE_INT32, "thrust, not a climb rate"))  # fmt: skip
        boost = params.get("ATC_ANGLE_BOOST")
        if boost is not None and boost != 0.0:
            out.append(ParamChange("ATC_ANGLE_BOOST", boost, 0.0, MAV_PARAM_TYPE_INT8,
                                   "no division of the thrust by the lean's cosine"))  # fmt: skip
        return out

    def flies_without_gps(self, gps_present: bool | None) -> bool:
        """No GPS receiver in SYS_STATUS (a motion-capture vehicle). GUIDED requires an
        absolute position (`Mode::requires_GPS`: an EKF origin and a position), which such a
        vehicle has only once an origin is set; GUIDED_NOGPS (`mode_guided_nogps.cpp`) flies
        the attitude targets gcs sends with none, so gcs flies GUIDED_NOGPS there, with LAND
        as its hold (LOITER, like GUIDED, needs the absolute position)."""
        return gps_present is False


def guid_options_thrust_ok(value: float) -> bool:
    """True when ArduPilot reads SET_ATTITUDE_TARGET thrust as thrust (bit 3 set)."""
    return bool(int(value) & GUID_OPTIONS_THRUST_BIT)


def guid_options_with_thrust(value: float) -> int:
    return int(value) | GUID_OPTIONS_THRUST_BIT


def facts_for(kind: AutopilotKind | str, **options: bool) -> AutopilotFacts:
    kind = AutopilotKind(kind)
    if kind is AutopilotKind.PX4:
        return Px4Facts(invert_thr_mdl_fac=options.get("invert_thr_mdl_fac", False))
    return ArduPilotFacts(nogps=options.get("nogps", False))


def kind_from_heartbeat_autopilot(autopilot: int) -> AutopilotKind | None:
    """MAV_AUTOPILOT_PX4 (12) / MAV_AUTOPILOT_ARDUPILOTMEGA (3); None for anything else."""
    return {MAV_AUTOPILOT_PX4: AutopilotKind.PX4,
            MAV_AUTOPILOT_ARDUPILOTMEGA: AutopilotKind.ARDUPILOT}.get(autopilot)  # fmt: skip


def is_armed(base_mode: int) -> bool:
    return bool(base_mode & MAV_MODE_FLAG_SAFETY_ARMED)
