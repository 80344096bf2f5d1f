"""What both autopilot personalities share: arming, navigation modes flown by the emulator's
own position controller, setpoint bookkeeping, commands, parameters and telemetry.

A personality is the autopilot half of the emulator. It receives decoded MAVLink messages
(`handle`), is ticked at the autopilot's control rate (`on_time`), drives the simulator through
its command interface and queues outgoing MAVLink messages in `outbox`. It reads no clock and
opens no socket: the endpoint owns time and transport, so a lockstep run is deterministic.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
from pymavlink.dialects.v20 import common as mav

from sitl_plant.estimator import (
    Estimator,
    EstimatorConfig,
    EstimatorFlags,
    EstimatorStatus,
    yaw_rotated,
)
from sitl_plant.params import PlantParams
from sitl_plant.params_store import (
    MAV_PARAM_TYPE_INT32,
    MAV_PARAM_TYPE_REAL32,
    ParamError,
    ParamSpec,
    ParamStore,
)
from sitl_plant.personality.telemetry import (
    GPS_FIELD_LLA,
    HOME_ALT_AMSL_M,
    MSG_ID_DEBUG_FLOAT_ARRAY,
    Telemetry,
    lat_lon_alt,
)
from sitl_plant.position_control import (
    PositionControlConfig,
    PositionController,
    PositionTarget,
)
from sitl_plant.simulator import Measurement
from trajectories.rotations import FloatArray, quat_from_euler, rotmat_from_quat

__all__ = ["HOME_ALT_AMSL_M", "MSG_ID_DEBUG_FLOAT_ARRAY", "lat_lon_alt"]

CONTROL_PERIOD_NS = 4_000_000  # autopilot navigation/failsafe loop: 250 Hz
MIN_MESSAGE_INTERVAL_US = 1000  # SET_MESSAGE_INTERVAL honoured up to 1 kHz
SETPOINT_STREAM_GAP_NS = 500_000_000  # a gap > 0.5 s (below 2 Hz) breaks a setpoint stream
STATUSTEXT_REPEAT_NS = 1_000_000_000  # same rejection reason at most once per vehicle second

TICK_MESSAGES = frozenset(
    {"SET_ATTITUDE_TARGET", "SET_POSITION_TARGET_LOCAL_NED", "SET_ACTUATOR_CONTROL_TARGET"}
)
"""Setpoint messages; with SYSTEM_TIME they are the lockstep clock ticks."""


class SimulatorLike(Protocol):
    """The part of `sitl_plant.simulator.Simulator` a personality drives."""

    @property
    def t_ns(self) -> int: ...

    def measure(self) -> Measurement: ...

    def command_torque(self, thrust_n: float, torque_frd_nm: FloatArray) -> None: ...

    def command_attitude(
        self, q_ned_frd: FloatArray, thrust_n: float, omega_ff_frd_rad_s: FloatArray | None = None
    ) -> None: ...

    def command_rates(self, omega_frd_rad_s: FloatArray, thrust_n: float) -> None: ...

    def command_motors_off(self) -> None: ...

    def freeze_rate_integrators(self, frozen: bool | None) -> None: ...

    @property
    def landed(self) -> bool: ...

    @property
    def truth(self) -> Any: ...


@dataclass(frozen=True, eq=False)
class InnerSetpoint:
    """A validated offboard/guided setpoint, in the emulator's units.

    kind: "attitude" (q + yaw-rate/body-rate feed-forward), "rates", "torque", "position".
    Exactly one of thrust_norm / climb_rate_up_m_s is finite for attitude and rates.
    """

    kind: str
    q_ned_frd: FloatArray | None = None
    omega_frd_rad_s: FloatArray = field(default_factory=lambda: np.zeros(3))
    thrust_norm: float = math.nan
    climb_rate_up_m_s: float = math.nan
    torque_norm_frd: FloatArray | None = None
    position: PositionTarget | None = None
    # PX4: yaw-rate feed-forward about the WORLD z axis (AttitudeControl.cpp), mapped into the
    # body with the current attitude every control tick; 0 = none.
    yaw_rate_world_rad_s: float = 0.0


@dataclass
class NavState:
    """What the emulator's own navigator is doing in a position-controlled mode."""

    kind: str  # "hold", "takeoff", "land", "rtl_climb", "rtl_return", "rtl_land", "velocity"
    target: PositionTarget
    done: bool = False


@dataclass
class Stream:
    interval_ns: int
    next_due_ns: int


def _finite(*values: float) -> bool:
    return all(math.isfinite(v) for v in values)


class Personality(Telemetry):
    """Common autopilot behaviour; PX4 and ArduPilot subclasses fill in the differences."""

    AUTOPILOT_ID: int = mav.MAV_AUTOPILOT_GENERIC
    NAME: str = "generic"
    PARAM_ENCODING: str = "px4"
    HOVER_PARAM: str = ""
    """The autopilot's hover-thrust parameter (MPC_THR_HOVER / MOT_THST_HOVER), "" = none."""
    EKF_NOT_READY_TEXT: str = "Arming denied: estimator not ready"

    def __init__(
        self,
        sim: SimulatorLike,
        truth: PlantParams,
        *,
        sysid: int = 1,
        compid: int = 1,
        param_overrides: dict[str, float] | None = None,
        emulator_params: list[ParamSpec] | None = None,
        estimator: Estimator | None = None,
    ) -> None:
        self.sim = sim
        self.truth = truth
        self.sysid = sysid
        self.compid = compid
        self.outbox: list[Any] = []
        overrides = dict(param_overrides or {})
        # The vehicle file's nominal mass: the truth is (1 + SIM_MASS_PCT/100) times it.
        self._mass_scale = 1.0 + overrides.get("SIM_MASS_PCT", 0.0) / 100.0
        self.params = ParamStore(
            self.param_specs()
            + (emulator_param_specs() if emulator_params is None else list(emulator_params)),
            "px4" if self.PARAM_ENCODING == "px4" else "ardupilot",
        )
        for name, value in overrides.items():
            try:
                self.params.set(name, value, force=True)
            except ParamError as exc:
                raise ValueError(f"--param {name}={value:g}: {exc}") from None
        if (
            self.HOVER_PARAM in self.params
            and self.params.get_int("SIM_HOVER_TRUE") == 1
            and self.HOVER_PARAM not in overrides
        ):
            # Publish the true (perturbed) hover thrust instead of the configured one.
            self.params.set(self.HOVER_PARAM, round(self.truth_hover_norm(), 4), force=True)
        self.param_listeners: list[Callable[[str, float], None]] = []
        self.params.on_change(self._param_changed)

        self._init_state(estimator)
        self.pos_ctrl = PositionController(
            PositionControlConfig(
                hover_thrust_norm=self.hover_norm(), gravity_m_s2=truth.gravity_m_s2
            )
        )
        self.streams: dict[int, Stream] = {}
        for msg_id, rate_hz in self.default_streams().items():
            self._set_stream(msg_id, rate_hz)
        self.update_estimator_state()
        self.enter_mode(self.mode, announce=False)

    def _init_state(self, estimator: Estimator | None) -> None:
        """Mode, arming, clock, estimator, home and setpoint bookkeeping at start-up."""
        sim = self.sim
        self.armed = False
        self.mode = self.boot_mode()
        self.failsafe = False
        self.t_ns = sim.t_ns
        self.t_start_ns = sim.t_ns  # vehicle time when the emulator started
        self.estimator = estimator or Estimator(EstimatorConfig(), sim.t_ns, GPS_FIELD_LLA)
        self.est: EstimatorStatus = self.estimator.status(self.t_ns)
        self._texts_done: set[str] = set()
        self._origin_texts_done = False
        if self.estimator.config.warmup_s <= 0.0:  # converged before the emulator started
            self._texts_done = set(self.estimator.milestones_s())
            self._origin_texts_done = self.estimator.config.gps
        self._meas: Any = sim.measure()
        self.home_ned_m = np.array(self._meas.pos_ned_m, dtype=float)
        self.home_set = False
        self._armed_at_ns = 0
        self._armed_time_ns = 0  # total armed time (battery sag)
        self._flew_since_arm = False
        self._landed_since_ns: int | None = None
        self._next_control_ns = self.t_ns
        self._last_setpoint_ns: int | None = None
        self._stream_start_ns: int | None = None
        self._setpoint: InnerSetpoint | None = None
        self._setpoint_type = ""
        self._last_gcs_heartbeat_ns: int | None = None
        self._gcs_lost = False
        self._text_last: dict[str, int] = {}
        self._nav: NavState | None = None
        self._last_hb_ns: int | None = None
        self.gcs_sysid = 255
        self.gcs_compid = 190
        self._last_attitude_target: tuple[FloatArray, FloatArray, float] | None = None
        self._last_thrust_cmd = 0.0  # collective command last handed to the motors (0..1)
        self._climb_int = 0.0
        self._applied: InnerSetpoint | None = None

    # ------------------------------------------------------------------ subclass hooks
    def param_specs(self) -> list[ParamSpec]:
        return []

    def boot_mode(self) -> str:
        raise NotImplementedError

    def default_streams(self) -> dict[int, float]:
        return {}

    def custom_mode(self) -> int:
        raise NotImplementedError

    def base_mode_flags(self) -> int:
        return int(mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED)

    def handle_set_mode(self, base_mode: int, custom: float, sub: float) -> int:
        raise NotImplementedError

    def handle_takeoff(self, msg: Any) -> int:
        raise NotImplementedError

    def parse_attitude_target(self, msg: Any) -> InnerSetpoint | None:
        raise NotImplementedError

    def parse_position_target(self, msg: Any) -> InnerSetpoint | None:
        return self._position_target_common(msg)

    def setpoint_allowed_mode(self) -> bool:
        """True when a received setpoint is applied (OFFBOARD / GUIDED)."""
        raise NotImplementedError

    def setpoint_loss_check(self) -> None:
        """Offboard/guided timeout failsafe, run every control tick."""

    def gcs_loss_action(self) -> None:
        """GCS heartbeat-loss failsafe action (when enabled)."""

    # GCS-loss failsafe parameters: an integer action (0 = failsafe off) and a timeout in seconds.
    GCS_LOSS_ACTION_PARAM: str | None = None
    GCS_LOSS_TIMEOUT_PARAM: str | None = None

    def gcs_loss_timeout_ns(self) -> int | None:
        """How long without GCS heartbeats before `gcs_loss_action` (None = failsafe off)."""
        action, timeout = self.GCS_LOSS_ACTION_PARAM, self.GCS_LOSS_TIMEOUT_PARAM
        if action is None or timeout is None or self.params.get_int(action) == 0:
            return None
        return int(self.params.get(timeout) * 1e9)

    def arming_check(self) -> str | None:
        """None if arming is allowed, else the STATUSTEXT reason."""
        return None

    def estimator_texts(self) -> dict[str, list[str]]:
        """STATUSTEXTs the autopilot sends when the estimator reaches a warm-up milestone
        ("attitude", "gps_detected", "gps_fix", "position", "origin"); none by default."""
        return {}

    def disarm_delay_ns(self) -> int | None:
        """Auto-disarm after this long landed (None = never)."""
        return None

    def mode_name(self) -> str:
        return self.mode

    def nav_mode_for(self, mode: str) -> str | None:
        """Which navigator a mode uses: "hold", "takeoff", "land", "rtl", "idle" or None."""
        return None

    def flight_sw_version(self) -> int:
        return 0

    def capabilities(self) -> int:
        return int(
            mav.MAV_PROTOCOL_CAPABILITY_MAVLINK2
            | mav.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
            | mav.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
            | mav.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET
            | mav.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
        )

    def ardupilot_stream_groups(self) -> dict[int, tuple[int, ...]]:
        return {}

    # ------------------------------------------------------------------ helpers
    def hover_norm(self) -> float:
        """The hover thrust the autopilot believes in: its hover parameter, else the truth."""
        if self.HOVER_PARAM and self.HOVER_PARAM in self.params:
            return self.params.get(self.HOVER_PARAM)
        return self.truth_hover_norm()

    def truth_hover_norm(self) -> float:
        """Collective command that hovers the (possibly perturbed) truth vehicle.

        Linear, because both autopilots linearise the motor thrust curve downstream of the
        collective command (PX4 FunctionMotors inverts THR_MDL_FAC, ArduPilot's
        Thrust_Linearization inverts MOT_THST_EXPO), so command = F / F_max.
        """
        return self.truth.hover_thrust_n / self.truth.max_collective_thrust_n

    def configured_hover_norm(self) -> float:
        """The hover thrust of the vehicle as configured (the vehicle file's nominal mass): what
        MPC_THR_HOVER / MOT_THST_HOVER say on a freshly set-up vehicle."""
        return self.truth_hover_norm() / self._mass_scale

    def thrust_n(self, thrust_norm: float) -> float:
        """Collective thrust for a normalised command: F = F_max * t * battery, t clipped to
        [0, 1]. The battery factor (SIM_BAT_SAG) is not compensated: neither autopilot does by
        default (PX4 MC_BAT_SCALE_EN = 0, ArduPilot MOT_BAT_VOLT_MAX = 0)."""
        t = min(1.0, max(0.0, float(thrust_norm)))
        return t * self.truth.max_collective_thrust_n * self.battery_fraction()

    def battery_fraction(self) -> float:
        """Thrust per command left after SIM_BAT_SAG %/min over the total armed time."""
        sag = self.params.get("SIM_BAT_SAG") if "SIM_BAT_SAG" in self.params else 0.0
        minutes = self._armed_time_ns / 60e9
        return max(0.0, 1.0 - sag / 100.0 * minutes)

    @property
    def measurement(self) -> Any:
        return self._meas

    def send(self, msg: Any) -> None:
        self.outbox.append(msg)

    def statustext(self, severity: int, text: str, *, key: str | None = None) -> None:
        """Queue a STATUSTEXT; with `key`, the same reason repeats at most once a second."""
        if key is not None:
            last = self._text_last.get(key)
            if last is not None and self.t_ns - last < STATUSTEXT_REPEAT_NS:
                return
            self._text_last[key] = self.t_ns
        raw = text.encode("ascii", "replace")
        if len(raw) <= 50:
            self.send(mav.MAVLink_statustext_message(severity, raw))
            return
        # Longer texts go out in 50-byte chunks sharing a non-zero id (MAVLink STATUSTEXT
        # id / chunk_seq, as PX4 and ArduPilot send them); a final shorter chunk ends it.
        self._text_id = self._text_id % 65535 + 1
        chunks = [raw[i : i + 50] for i in range(0, len(raw), 50)]
        if len(chunks[-1]) == 50:
            chunks.append(b"")
        for seq, chunk in enumerate(chunks):
            self.send(mav.MAVLink_statustext_message(severity, chunk, self._text_id, seq))

    _text_id = 0

    def ack(self, command: int, result: int) -> None:
        self.send(
            mav.MAVLink_command_ack_message(command, result, 0, 0, self.gcs_sysid, self.gcs_compid)
        )

    def _param_changed(self, name: str, value: float) -> None:
        for listener in self.param_listeners:
            listener(name, value)
        self.on_param_changed(name, value)

    def on_param_changed(self, name: str, value: float) -> None:
        """React to a parameter change: the hover parameter retunes the position controller."""
        if name == self.HOVER_PARAM and hasattr(self, "pos_ctrl"):
            self.pos_ctrl.config = self.pos_ctrl.config.with_hover(value)

    def estimator_not_ready(self) -> bool:
        """Legacy arming knobs: SIM_EKF_OK = 0, or less than SIM_ARM_DELAY s of vehicle time
        since the emulator started (the estimator model proper is `self.est`)."""
        return (
            self.params.get_int("SIM_EKF_OK") == 0
            or self.t_ns - self.t_start_ns < self.params.get("SIM_ARM_DELAY") * 1e9
        )

    @property
    def landed(self) -> bool:
        """What the autopilot believes: its land detector (personalities), by default the
        physical ground contact."""
        return self.land_detected()

    def land_detected(self) -> bool:
        return bool(self._meas.landed)

    # ------------------------------------------------------------------ estimator
    def update_estimator_state(self) -> None:
        """Refresh `est` and react to warm-up milestones: texts, home, origin."""
        est = self.estimator.status(self.t_ns)
        self.est = est
        elapsed = self.estimator.elapsed_s(self.t_ns)
        due = [
            key
            for key, at_s in self.estimator.milestones_s().items()
            if key not in self._texts_done and elapsed >= at_s
        ]
        if est.origin_lla is not None and not self._origin_texts_done:
            self._origin_texts_done = True
            due.insert(due.index("position") if "position" in due else len(due), "origin")
            self.on_origin_set()
        texts = self.estimator_texts() if due else {}
        for key in due:
            self._texts_done.add(key)
            for text in texts.get(key, []):
                self.statustext(mav.MAV_SEVERITY_INFO, text)
        if not self.home_set and not self.armed and self.home_allowed():
            self.set_home_here()

    def home_allowed(self) -> bool:
        """Whether the autopilot can set home now (both need a global position)."""
        return self.est.global_position

    def set_home_here(self) -> None:
        self.home_ned_m = np.array(self._meas.pos_ned_m, dtype=float)
        self.home_set = True

    def on_origin_set(self) -> None:
        """The EKF origin has just been set (GPS fusion started, or SET_GPS_GLOBAL_ORIGIN)."""

    def position_ok(self) -> bool:
        """Horizontal position usable for position-controlled flight."""
        return self.est.local_position

    # ------------------------------------------------------------------ output stage
    def sim_attitude(self, q_est: FloatArray) -> FloatArray:
        """An attitude setpoint in the autopilot's (estimated) frame as the truth tracks it:
        turned back by the estimator's heading error."""
        return yaw_rotated(q_est, -self.estimator.heading_bias_rad)

    def out_attitude(self, q: FloatArray, thrust_norm: float, omega_ff: FloatArray) -> None:
        """Hand an attitude + thrust command to the motors (personalities shape it)."""
        self._last_thrust_cmd = min(max(float(thrust_norm), 0.0), 1.0)
        self.sim.command_attitude(self.sim_attitude(q), self.thrust_n(thrust_norm), omega_ff)

    def out_rates(self, omega: FloatArray, thrust_norm: float) -> None:
        self._last_thrust_cmd = min(max(float(thrust_norm), 0.0), 1.0)
        self.sim.command_rates(omega, self.thrust_n(thrust_norm))

    def out_torque(self, thrust_norm: float, torque_frd_nm: FloatArray) -> None:
        self._last_thrust_cmd = min(max(float(thrust_norm), 0.0), 1.0)
        self.sim.command_torque(self.thrust_n(thrust_norm), torque_frd_nm)

    def out_motors_off(self) -> None:
        self._last_thrust_cmd = 0.0
        self.sim.command_motors_off()

    def setpoint_stream_age_ns(self) -> int | None:
        """How long setpoints have been streaming without a gap, None if not streaming."""
        if self._last_setpoint_ns is None or self._stream_start_ns is None:
            return None
        if self.t_ns - self._last_setpoint_ns > SETPOINT_STREAM_GAP_NS:
            return None
        return self.t_ns - self._stream_start_ns

    def setpoint_silence_ns(self) -> int | None:
        if self._last_setpoint_ns is None:
            return None
        return self.t_ns - self._last_setpoint_ns

    # ------------------------------------------------------------------ modes & navigation
    def enter_mode(
        self,
        mode: str,
        *,
        announce: bool = True,
        reason: str = "",
        hold_at: PositionTarget | None = None,
    ) -> None:
        """Switch mode, start its navigator, say so in a STATUSTEXT.

        `hold_at` (hold modes only) keeps the position controller running toward that target
        instead of resetting it and holding the current position (PX4 takeoff -> loiter).
        """
        previous = self.mode
        self.mode = mode
        nav = self.nav_mode_for(mode)
        pos = np.array(self._meas.pos_ned_m, dtype=float)
        yaw = self.yaw_rad()
        if nav in ("hold", "takeoff", "land", "rtl", "idle") and not (
            nav == "hold" and hold_at is not None
        ):
            self.pos_ctrl.reset(yaw)
        if nav == "hold":
            self._nav = NavState("hold", hold_at or PositionTarget.hold(pos, yaw))
        elif nav == "land":
            self._nav = NavState("land", self._land_target(pos, yaw))
        elif nav == "rtl":
            self._nav = NavState("rtl_climb", PositionTarget.hold(pos, yaw))
        elif nav == "takeoff":
            pass  # the takeoff command sets _nav itself
        else:
            self._nav = None
        if announce and (previous != mode or reason):
            text = f"{reason}: {self.mode_name()}" if reason else f"Mode {self.mode_name()}"
            self.statustext(mav.MAV_SEVERITY_INFO, text)

    def _land_target(self, pos: FloatArray, yaw: float) -> PositionTarget:
        return PositionTarget(
            np.array([pos[0], pos[1], math.nan]),
            np.array([0.0, 0.0, self.land_speed_m_s()]),
            np.zeros(3),
            yaw,
        )

    def land_speed_m_s(self) -> float:
        return 0.7

    def takeoff_speed_m_s(self) -> float:
        return 1.5

    def rtl_altitude_m(self) -> float:
        return 10.0

    def rtl_speed_m_s(self) -> float:
        return 5.0

    def start_takeoff(self, altitude_rel_m: float) -> None:
        pos = np.array(self._meas.pos_ned_m, dtype=float)
        target_z = self.home_ned_m[2] - altitude_rel_m
        self.pos_ctrl.reset(self.yaw_rad())
        target = PositionTarget(
            np.array([pos[0], pos[1], target_z]),
            np.zeros(3),
            np.zeros(3),
            self.yaw_rad(),
            vel_max_up_m_s=self.takeoff_speed_m_s(),
        )
        self._nav = NavState("takeoff", target)

    def takeoff_reached(self) -> None:
        """Called once when a takeoff reaches its altitude."""

    def takeoff_acceptance_m(self) -> float:
        """Altitude error below which a takeoff counts as complete."""
        return 0.15

    def _step_navigator(self, dt_s: float) -> None:
        nav = self._nav
        if nav is None:
            return
        pos = self._meas.pos_ned_m
        if nav.kind == "takeoff" and not nav.done:
            if abs(pos[2] - nav.target.pos_ned_m[2]) < self.takeoff_acceptance_m():
                nav.done = True
                self.takeoff_reached()
        elif nav.kind == "rtl_climb":
            climb_z = min(pos[2], self.home_ned_m[2] - self.rtl_altitude_m())
            if nav.target.pos_ned_m[2] != climb_z and not math.isnan(nav.target.pos_ned_m[2]):
                nav.target = PositionTarget.hold(
                    np.array([pos[0], pos[1], climb_z]), self.yaw_rad()
                )
            if abs(pos[2] - climb_z) < 0.3:
                self._nav = NavState(
                    "rtl_return",
                    PositionTarget(
                        np.array([self.home_ned_m[0], self.home_ned_m[1], climb_z]),
                        np.zeros(3),
                        np.zeros(3),
                        nav.target.yaw_rad,
                        vel_max_xy_m_s=self.rtl_speed_m_s(),
                    ),
                )
        elif (
            nav.kind == "rtl_return"
            and math.hypot(pos[0] - self.home_ned_m[0], pos[1] - self.home_ned_m[1]) < 0.5
        ):
            self._nav = NavState(
                "rtl_land", self._land_target(np.array(self.home_ned_m), self.yaw_rad())
            )

    def nav_wants_up(self) -> bool:
        """The navigator target asks to climb (a take-off, or a target well above)."""
        nav = self._nav
        if nav is None:
            return False
        target, meas = nav.target, self._meas
        if nav.kind == "takeoff" and not nav.done:
            return True
        if math.isnan(target.pos_ned_m[2]):
            return bool(target.vel_ff_ned_m_s[2] < -0.05)
        return bool(target.pos_ned_m[2] < meas.pos_ned_m[2] - 0.3)

    def nav_wants_down(self) -> bool:
        """The navigator target asks to descend (landing, or a target below)."""
        nav = self._nav
        if nav is None:
            return False
        target, meas = nav.target, self._meas
        if math.isnan(target.pos_ned_m[2]):
            return bool(target.vel_ff_ned_m_s[2] > 0.05)
        return bool(target.pos_ned_m[2] > meas.pos_ned_m[2] + 0.05)

    def ground_idle(self, wants_up: bool) -> bool:
        """Position modes: idle on the ground instead of flying (personalities: land detector)."""
        return bool(self._meas.landed) and not wants_up

    def shape_position_output(self, q: FloatArray, thrust_norm: float) -> tuple[FloatArray, float]:
        """What the autopilot does to its own position controller's output (on the ground)."""
        return q, thrust_norm

    def _fly_position(self, dt_s: float) -> None:
        """Run the position controller toward the navigator target (or idle on the ground)."""
        nav = self._nav
        if nav is None:
            return
        meas = self._meas
        if self.ground_idle(self.nav_wants_up()):
            self._idle_on_ground()
            self.pos_ctrl.reset(self.yaw_rad())
            return
        cmd = self.pos_ctrl.update(dt_s, meas.pos_ned_m, meas.vel_ned_m_s, nav.target)
        q, thrust = self.shape_position_output(cmd.q_ned_frd, cmd.thrust_norm)
        self.out_attitude(q, thrust, np.array([0.0, 0.0, cmd.yaw_rate_ff_rad_s]))
        self._last_attitude_target = (q, np.zeros(3), thrust)

    def _idle_on_ground(self) -> None:
        """Motors at idle, attitude held level: no thrust (idle is thrust 0 for both)."""
        q = quat_from_euler(0.0, 0.0, self.yaw_rad())
        self.out_attitude(q, 0.0, np.zeros(3))

    def _fly_setpoint(self, sp: InnerSetpoint, dt_s: float) -> None:
        """Apply an offboard/guided setpoint to the simulator."""
        self._applied = sp
        if sp.kind == "position" and sp.position is not None:
            if self._nav is None or self._nav.kind != "offboard":
                self.pos_ctrl.reset(self.yaw_rad())
                self._nav = NavState("offboard", sp.position)
            self._nav.target = sp.position
            self._fly_position(dt_s)
            return
        if sp.kind == "torque" and sp.torque_norm_frd is not None:
            torque = sp.torque_norm_frd * np.asarray(self.truth.max_torque_frd_nm, dtype=float)
            self.out_torque(sp.thrust_norm, torque)
            return
        thrust_norm = sp.thrust_norm
        if not math.isfinite(thrust_norm):
            thrust_norm = self._climb_rate_thrust(sp, dt_s)
        if sp.kind == "rates":
            self.out_rates(sp.omega_frd_rad_s, thrust_norm)
        elif sp.q_ned_frd is not None:
            omega_ff = sp.omega_frd_rad_s
            if sp.yaw_rate_world_rad_s != 0.0:
                # rate_sp += q.inversed().dcm_z() * yawspeed: world z in body axes, current q.
                e_z_frd = rotmat_from_quat(self._meas.q_ned_frd)[2, :]
                omega_ff = omega_ff + e_z_frd * sp.yaw_rate_world_rad_s
            self.out_attitude(sp.q_ned_frd, thrust_norm, omega_ff)
            self._last_attitude_target = (sp.q_ned_frd, omega_ff, thrust_norm)

    def _climb_rate_thrust(self, sp: InnerSetpoint, dt_s: float) -> float:
        """Vertical velocity PI loop (ArduPilot guided angle mode): climb rate -> thrust."""
        meas = self._meas
        vz_err = -sp.climb_rate_up_m_s - float(meas.vel_ned_m_s[2])
        if dt_s > 0.0:
            self._climb_int = min(max(self._climb_int + 2.0 * vz_err * dt_s, -5.0), 5.0)
        acc_z = 4.0 * vz_err + self._climb_int
        q = sp.q_ned_frd if sp.q_ned_frd is not None else meas.q_ned_frd
        cos_tilt = max(float(rotmat_from_quat(q)[2, 2]), 0.5)
        g = self.truth.gravity_m_s2
        thrust = self.hover_norm() * (g - acc_z) / (g * cos_tilt)
        return min(max(thrust, 0.0), 1.0)

    # ------------------------------------------------------------------ time
    def next_event_ns(self) -> int:
        nxt = self._next_control_ns
        for stream in self.streams.values():
            if stream.interval_ns > 0 and stream.next_due_ns < nxt:
                nxt = stream.next_due_ns
        return nxt

    def on_time(self, t_ns: int) -> None:
        """The vehicle clock reached `t_ns`: run due control ticks, then due telemetry."""
        self.t_ns = t_ns
        if t_ns >= self._next_control_ns:
            dt_s = CONTROL_PERIOD_NS * 1e-9
            self._refresh_measurement()
            self.update_estimator_state()
            self.control_tick(dt_s)
            self._next_control_ns += CONTROL_PERIOD_NS
            if self._next_control_ns <= t_ns:
                self._next_control_ns = t_ns + CONTROL_PERIOD_NS
        self._emit_due(t_ns)

    def _refresh_measurement(self) -> None:
        """Sense once per simulator time: control and telemetry at one instant agree. What the
        autopilot senses is its estimator's output (`Estimator.apply`), never the bare truth."""
        if self._meas.t_ns != self.sim.t_ns:
            flags = self.estimator_flags()
            self._meas = self.estimator.apply(self.sim.measure(), self.sim.t_ns, flags)

    AT_REST_THRUST = 0.02
    """At rest (no vibration) = landed with the collective command at most this (idle)."""

    def estimator_flags(self) -> EstimatorFlags:
        """What the land detector hands the EKF this loop (as PX4's `vehicle_land_detected`
        -> `Ekf::controlFusionModes`): at rest = disarmed, or landed with the motors idle (our
        reading of "no vibration"); in air = not landed; ground effect per personality."""
        landed = self.land_detected()
        return EstimatorFlags(
            at_rest=not self.armed or (landed and self._last_thrust_cmd <= self.AT_REST_THRUST),
            in_air=self.armed and not landed,
            ground_effect=self.armed and self.in_ground_effect(),
        )

    def in_ground_effect(self) -> bool:
        """The land detector expects baro ground effect (PX4 `in_ground_effect`); none here."""
        return False

    def control_tick(self, dt_s: float) -> None:
        """One autopilot loop: landing/disarm logic, failsafes, actuation, detectors."""
        if self.armed:
            self._armed_time_ns += CONTROL_PERIOD_NS
            self.auto_disarm_check()
        self.setpoint_loss_check()
        timeout = self.gcs_loss_timeout_ns()
        if (
            timeout is not None
            and self.armed
            and self._last_gcs_heartbeat_ns is not None
            and not self._gcs_lost
            and self.t_ns - self._last_gcs_heartbeat_ns > timeout
        ):
            self._gcs_lost = True
            self.gcs_loss_action()
        self.actuate(dt_s)
        self.after_actuate(dt_s)

    def after_actuate(self, dt_s: float) -> None:
        """Per-tick work after the motors got their command (land detectors, failure checks)."""

    def auto_disarm_check(self) -> None:
        """Disarm after `disarm_delay_ns` landed (the land detector), unless asked to climb."""
        if not self.landed:
            self._flew_since_arm = True
            self._landed_since_ns = None
            return
        if self._landed_since_ns is None:
            self._landed_since_ns = self.t_ns
        delay = self.disarm_delay_ns()
        if (
            delay is not None
            and self.t_ns - self._landed_since_ns >= delay
            and not self._wants_climb()
        ):
            self.disarm("Disarmed: landed" if self._flew_since_arm else "Disarmed: no takeoff")

    def _wants_climb(self) -> bool:
        nav = self._nav
        if self.setpoint_allowed_mode() and self._setpoint is not None:
            sp = self._setpoint
            if sp.kind in ("attitude", "rates", "torque"):
                if math.isfinite(sp.thrust_norm):
                    return sp.thrust_norm > 0.5 * self.hover_norm()
                return sp.climb_rate_up_m_s > 0.05
            return True
        return nav is not None and nav.kind == "takeoff"

    def actuate(self, dt_s: float) -> None:
        if not self.armed:
            self.out_motors_off()
            self._applied = None
            return
        if self.setpoint_allowed_mode() and self._setpoint is not None and self._nav_is_offboard():
            # Re-applied every tick: the output stage depends on the current state (lean,
            # battery, spool, estimator errors), not only on the setpoint.
            self._fly_setpoint(self._setpoint, dt_s)
            return
        self._applied = None
        self._step_navigator(dt_s)
        if self._nav is not None:
            self._fly_position(dt_s)
        else:
            self.fly_manual()

    def _nav_is_offboard(self) -> bool:
        return self._nav is None or self._nav.kind == "offboard"

    def fly_manual(self) -> None:
        """Modes without navigator and without setpoint (e.g. STABILIZE with sticks centred)."""
        self._idle_on_ground()

    # ------------------------------------------------------------------ arming
    def arm(self, force: bool) -> int:
        if self.armed:
            return int(mav.MAV_RESULT_ACCEPTED)
        if not force:
            reason = self.arming_check()
            if reason is not None:
                self.statustext(mav.MAV_SEVERITY_CRITICAL, reason)
                return int(mav.MAV_RESULT_TEMPORARILY_REJECTED)
        self.armed = True
        self._armed_at_ns = self.t_ns
        self._flew_since_arm = not self.landed
        self._landed_since_ns = None
        if self.home_allowed():
            self.set_home_here()  # both autopilots set home where they arm
        self.statustext(mav.MAV_SEVERITY_INFO, "Armed by GCS")
        self.on_armed()
        return int(mav.MAV_RESULT_ACCEPTED)

    def on_armed(self) -> None:
        pass

    def disarm(self, text: str = "Disarmed by GCS") -> None:
        if not self.armed:
            return
        self.armed = False
        self.failsafe = False
        self.out_motors_off()
        self.statustext(mav.MAV_SEVERITY_INFO, text)
        self.on_disarmed()

    def on_disarmed(self) -> None:
        pass

    def disarm_request(self, force: bool) -> int:
        if not self.armed:
            return int(mav.MAV_RESULT_ACCEPTED)
        if not self.landed and not force:
            self.statustext(mav.MAV_SEVERITY_CRITICAL, "Disarming denied: not landed")
            return int(mav.MAV_RESULT_DENIED)
        self.disarm()
        return int(mav.MAV_RESULT_ACCEPTED)

    # ------------------------------------------------------------------ message handling
    def handle(self, msg: Any, t_ns: int) -> None:
        """React to one decoded message from the GCS side (never raises on bad content)."""
        self.t_ns = t_ns
        name = msg.get_type()
        target_sys = getattr(msg, "target_system", 0)
        if target_sys not in (0, self.sysid) and name != "HEARTBEAT":
            return
        handler = getattr(self, "_on_" + name.lower(), None)
        if handler is not None:
            handler(msg)

    def _on_heartbeat(self, msg: Any) -> None:
        if msg.get_srcSystem() == self.params_gcs_sysid():
            self._last_gcs_heartbeat_ns = self.t_ns
            if self._gcs_lost:
                self._gcs_lost = False
                self.statustext(mav.MAV_SEVERITY_INFO, "GCS connection regained")

    def params_gcs_sysid(self) -> int:
        return self.gcs_sysid

    def _remember_sender(self, msg: Any) -> None:
        self.gcs_sysid = msg.get_srcSystem()
        self.gcs_compid = msg.get_srcComponent()

    def _on_command_long(self, msg: Any) -> None:
        if msg.target_component not in (0, self.compid):
            return
        self._remember_sender(msg)
        params = (
            msg.param1,
            msg.param2,
            msg.param3,
            msg.param4,
            msg.param5,
            msg.param6,
            msg.param7,
        )
        result = self.command(msg.command, params, msg)
        if result is not None:
            self.ack(msg.command, result)

    def _on_command_int(self, msg: Any) -> None:
        if msg.target_component not in (0, self.compid):
            return
        self._remember_sender(msg)
        natural = {
            mav.MAV_CMD_NAV_TAKEOFF,
            mav.MAV_CMD_NAV_LAND,
            mav.MAV_CMD_NAV_RETURN_TO_LAUNCH,
            mav.MAV_CMD_DO_SET_MODE,
            mav.MAV_CMD_SET_MESSAGE_INTERVAL,
            mav.MAV_CMD_REQUEST_MESSAGE,
            mav.MAV_CMD_COMPONENT_ARM_DISARM,
        }
        if msg.command not in natural:
            self.ack(msg.command, int(mav.MAV_RESULT_UNSUPPORTED))
            return
        params = (msg.param1, msg.param2, msg.param3, msg.param4, msg.x * 1e-7, msg.y * 1e-7, msg.z)
        result = self.command(msg.command, params, msg)
        if result is not None:
            self.ack(msg.command, result)

    def command(self, cmd: int, p: tuple[float, ...], msg: Any) -> int | None:
        """Dispatch a COMMAND_LONG/INT; return the MAV_RESULT to ACK (None: no ACK)."""
        if cmd == mav.MAV_CMD_COMPONENT_ARM_DISARM:
            force = _finite(p[1]) and round(p[1]) == 21196
            if not _finite(p[0]):
                return int(mav.MAV_RESULT_DENIED)
            return self.arm(force) if p[0] > 0.5 else self.disarm_request(force)
        if cmd == mav.MAV_CMD_DO_SET_MODE:
            if not _finite(p[0]):
                return int(mav.MAV_RESULT_DENIED)
            return self.handle_set_mode(round(p[0]), p[1], p[2])
        if cmd == mav.MAV_CMD_NAV_TAKEOFF:
            return self.handle_takeoff(p)
        if cmd == mav.MAV_CMD_NAV_LAND:
            return self.handle_land()
        if cmd == mav.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            return self.handle_rtl()
        if cmd == mav.MAV_CMD_SET_MESSAGE_INTERVAL:
            return self._cmd_message_interval(p[0], p[1])
        if cmd == mav.MAV_CMD_REQUEST_MESSAGE:
            return self._cmd_request_message(p[0], p[1])
        if cmd == mav.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            self.ack(cmd, int(mav.MAV_RESULT_ACCEPTED))
            self.send(self.msg_autopilot_version())
            return None
        if cmd == mav.MAV_CMD_GET_HOME_POSITION:
            home = self.msg_home_position()
            if home is None:  # no home yet (no global position)
                return int(mav.MAV_RESULT_FAILED)
            self.ack(cmd, int(mav.MAV_RESULT_ACCEPTED))
            self.send(home)
            return None
        return int(mav.MAV_RESULT_UNSUPPORTED)

    def handle_land(self) -> int:
        """MAV_CMD_NAV_LAND: both autopilots switch to their LAND mode from any mode."""
        self.enter_mode("LAND")
        return int(mav.MAV_RESULT_ACCEPTED)

    def handle_rtl(self) -> int:
        """MAV_CMD_NAV_RETURN_TO_LAUNCH: both autopilots switch to their RTL mode."""
        self.enter_mode("RTL")
        return int(mav.MAV_RESULT_ACCEPTED)

    def _cmd_message_interval(self, msg_id_f: float, interval_us: float) -> int:
        if not _finite(msg_id_f, interval_us):
            return int(mav.MAV_RESULT_DENIED)
        msg_id = round(msg_id_f)
        if not self.streamable(msg_id):
            return self.refuse_message_interval(msg_id)
        if interval_us < 0:
            self.streams.pop(msg_id, None)
            return int(mav.MAV_RESULT_ACCEPTED)
        if interval_us == 0:
            default = self.default_streams().get(msg_id, 0.0)
            if default <= 0:
                self.streams.pop(msg_id, None)
            else:
                self._set_stream(msg_id, default)
            return int(mav.MAV_RESULT_ACCEPTED)
        interval_us = max(float(interval_us), float(MIN_MESSAGE_INTERVAL_US))
        self._set_stream(msg_id, 1e6 / interval_us)
        return int(mav.MAV_RESULT_ACCEPTED)

    def streamable(self, msg_id: int) -> bool:
        """Whether SET_MESSAGE_INTERVAL can schedule this message on this autopilot."""
        return msg_id in self.MESSAGE_BUILDERS

    def refuse_message_interval(self, msg_id: int) -> int:
        """The answer to SET_MESSAGE_INTERVAL for a message the autopilot cannot stream."""
        return int(mav.MAV_RESULT_DENIED)

    def _cmd_request_message(self, msg_id_f: float, param2: float) -> int | None:
        if not _finite(msg_id_f):
            return int(mav.MAV_RESULT_DENIED)
        msg_id = round(msg_id_f)
        if msg_id == mav.MAVLINK_MSG_ID_PARAM_VALUE:
            return int(mav.MAV_RESULT_UNSUPPORTED)
        builder = self.MESSAGE_BUILDERS.get(msg_id)
        if builder is None or not self.streamable(msg_id):
            return int(mav.MAV_RESULT_DENIED)
        msg = getattr(self, builder)()
        if msg is None:  # not available now (no position, no home, no origin)
            return int(mav.MAV_RESULT_FAILED)
        self.ack(mav.MAV_CMD_REQUEST_MESSAGE, int(mav.MAV_RESULT_ACCEPTED))
        self.send(msg)
        return None

    def _set_stream(self, msg_id: int, rate_hz: float) -> None:
        if rate_hz <= 0:
            self.streams.pop(msg_id, None)
            return
        interval = max(round(1e9 / rate_hz), MIN_MESSAGE_INTERVAL_US * 1000)
        # Due times on the interval's grid counted from the emulator's start, so lockstep steps
        # (start + k periods) see exactly one per period whatever the vehicle's uptime.
        since = self.t_ns - self.t_start_ns
        first = self.t_start_ns + (since // interval + 1) * interval
        self.streams[msg_id] = Stream(interval, first)

    def _on_request_data_stream(self, msg: Any) -> None:
        groups = self.ardupilot_stream_groups()
        if not groups:
            return
        ids = groups.get(msg.req_stream_id, ())
        if msg.req_stream_id == mav.MAV_DATA_STREAM_ALL:
            ids = tuple(i for g in groups.values() for i in g)
        rate = float(msg.req_message_rate) if msg.start_stop else 0.0
        for msg_id in ids:
            self._set_stream(msg_id, rate)

    def _on_set_mode(self, msg: Any) -> None:
        result = self.handle_set_mode(msg.base_mode, float(msg.custom_mode), 0.0)
        self.ack(mav.MAVLINK_MSG_ID_SET_MODE, result)

    def _on_timesync(self, msg: Any) -> None:
        if msg.tc1 == 0:
            self.send(mav.MAVLink_timesync_message(self.t_ns, msg.ts1))

    def _on_set_gps_global_origin(self, msg: Any) -> None:
        """SET_GPS_GLOBAL_ORIGIN: the EKF origin for a vehicle without GPS (ArduPilot
        `GCS_Common.cpp` `handle_set_gps_global_origin` / `set_ekf_origin`: ignored once an
        origin exists; PX4 `mavlink_receiver.cpp` -> ekf2 `setEkfGlobalOrigin`: ignored while GPS
        is fused). Answered with GPS_GLOBAL_ORIGIN when taken."""
        if not self.origin_accepts_reset() and self.est.origin_lla is not None:
            return
        if not self.est.attitude:
            return  # the EKF has not started yet
        lat, lon, alt = msg.latitude * 1e-7, msg.longitude * 1e-7, msg.altitude * 1e-3
        if self.estimator.set_origin(lat, lon, alt):
            self._origin_texts_done = False
            self._texts_done.discard("origin")
            self.update_estimator_state()
            origin = self.msg_gps_global_origin()
            if origin is not None:
                self.send(origin)

    def origin_accepts_reset(self) -> bool:
        """Whether a second SET_GPS_GLOBAL_ORIGIN moves an existing EKF origin."""
        return False

    def _on_param_request_list(self, msg: Any) -> None:
        for name in self.params.names:
            self.send(self._param_value(name))

    def _on_param_request_read(self, msg: Any) -> None:
        try:
            if msg.param_index >= 0:
                name = self.params.name_at(msg.param_index)
            else:
                name = _param_id(msg.param_id)
            self.send(self._param_value(name))
        except ParamError:
            pass  # both autopilots stay silent on unknown parameters

    def _on_param_set(self, msg: Any) -> None:
        name = _param_id(msg.param_id)
        if name not in self.params:
            self.statustext(mav.MAV_SEVERITY_WARNING, f"Unknown parameter {name}", key="param")
            return
        try:
            value = self.params.decode(name, msg.param_value, msg.param_type)
            self.params.set(name, value)
        except ParamError as exc:
            self.statustext(mav.MAV_SEVERITY_WARNING, str(exc), key="param")
        self.send(self._param_value(name))  # echo the value now in force

    def _param_value(self, name: str) -> Any:
        value, ptype = self.params.encode(name)
        return mav.MAVLink_param_value_message(
            name.encode("ascii"), value, ptype, len(self.params), self.params.index(name)
        )

    # setpoints --------------------------------------------------------------
    def _note_setpoint(self, sp: InnerSetpoint, type_name: str) -> None:
        if (
            self._last_setpoint_ns is None
            or self.t_ns - self._last_setpoint_ns > SETPOINT_STREAM_GAP_NS
            or type_name != self._setpoint_type
        ):
            self._stream_start_ns = self.t_ns
        self._last_setpoint_ns = self.t_ns
        self._setpoint = sp
        self._setpoint_type = type_name

    def reject_setpoint(self, text: str) -> None:
        self.statustext(mav.MAV_SEVERITY_WARNING, text, key="setpoint:" + text)

    def _apply_if_active(self) -> None:
        sp = self._setpoint
        if self.armed and self.setpoint_allowed_mode() and sp is not None and sp.kind != "position":
            self._fly_setpoint(sp, 0.0)

    def _on_set_attitude_target(self, msg: Any) -> None:
        if msg.target_component not in (0, self.compid):
            return
        sp = self.parse_attitude_target(msg)
        if sp is not None:
            self._note_setpoint(sp, "attitude")
            self._apply_if_active()

    def _on_set_position_target_local_ned(self, msg: Any) -> None:
        if msg.target_component not in (0, self.compid):
            return
        sp = self.parse_position_target(msg)
        if sp is not None:
            self._note_setpoint(sp, "position")

    def _on_set_actuator_control_target(self, msg: Any) -> None:
        sp = self.parse_actuator_target(msg)
        if sp is not None:
            self._note_setpoint(sp, "actuator")
            self._apply_if_active()

    def accepts_setpoint_messages(self) -> bool:
        """False where the autopilot drops setpoints silently (ArduPilot outside GUIDED)."""
        return True

    def parse_actuator_target(self, msg: Any) -> InnerSetpoint | None:
        """Emulator extension (neither PX4 nor ArduPilot has a torque-level offboard input)."""
        if not self.accepts_setpoint_messages():
            return None
        if msg.group_mlx != 0:
            self.reject_setpoint(f"Actuator control group {msg.group_mlx} unsupported")
            return None
        c = [float(v) for v in msg.controls[:4]]
        if not _finite(*c):
            self.reject_setpoint("Actuator setpoint not finite: ignored")
            return None
        if any(abs(v) > 1.0 for v in c[:3]) or not 0.0 <= c[3] <= 1.0:
            self.reject_setpoint("Actuator setpoint out of range: ignored")
            return None
        return InnerSetpoint("torque", thrust_norm=c[3], torque_norm_frd=np.array(c[:3]))

    def _position_target_common(self, msg: Any) -> InnerSetpoint | None:
        if msg.coordinate_frame not in (mav.MAV_FRAME_LOCAL_NED, mav.MAV_FRAME_BODY_NED):
            self.reject_setpoint(f"Position target frame {msg.coordinate_frame} unsupported")
            return None
        tm = int(msg.type_mask)
        pos = np.array([msg.x, msg.y, msg.z], dtype=float)
        vel = np.array([msg.vx, msg.vy, msg.vz], dtype=float)
        acc = np.array([msg.afx, msg.afy, msg.afz], dtype=float)
        pos_ign = tm & 0b111 == 0b111
        vel_ign = tm & 0b111000 == 0b111000
        acc_ign = tm & 0b111000000 == 0b111000000
        if pos_ign and vel_ign:
            self.reject_setpoint("Position target needs position or velocity")
            return None
        checks = [] if pos_ign else list(pos)
        checks += [] if vel_ign else list(vel)
        checks += [] if acc_ign else list(acc)
        yaw = math.nan if tm & 1024 else float(msg.yaw)
        yaw_rate = 0.0 if tm & 2048 else float(msg.yaw_rate)
        if not _finite(*checks, 0.0 if math.isnan(yaw) else yaw, yaw_rate):
            self.reject_setpoint("Position target not finite: ignored")
            return None
        if msg.coordinate_frame == mav.MAV_FRAME_BODY_NED:
            # BODY_NED: offsets/velocities rotated by yaw only, relative to the vehicle.
            cy, sy = math.cos(self.yaw_rad()), math.sin(self.yaw_rad())
            rot = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
            pos = self._meas.pos_ned_m + rot @ pos
            vel = rot @ vel
            acc = rot @ acc
        target = PositionTarget(
            np.full(3, math.nan) if pos_ign else pos,
            np.zeros(3) if vel_ign else vel,
            np.zeros(3) if acc_ign else acc,
            yaw,
            yaw_rate,
        )
        return InnerSetpoint("position", position=target)

    # ------------------------------------------------------------------ telemetry
    def _emit_due(self, t_ns: int) -> None:
        fresh = False
        for msg_id, stream in list(self.streams.items()):
            if stream.next_due_ns <= t_ns:
                if not fresh:
                    self._refresh_measurement()
                    fresh = True
                msg = getattr(self, self.MESSAGE_BUILDERS[msg_id])()
                if msg is not None:  # None: the autopilot would not send it now
                    self.send(msg)
                stream.next_due_ns += stream.interval_ns
                if stream.next_due_ns <= t_ns:  # fell behind: skip, never burst
                    stream.next_due_ns = (t_ns // stream.interval_ns + 1) * stream.interval_ns


def _param_id(raw: Any) -> str:
    if isinstance(raw, bytes):
        raw = raw.decode("ascii", "replace")
    return str(raw).split("\x00", 1)[0].strip()


def emulator_param_specs() -> list[ParamSpec]:
    """SIM_* parameters: the emulator's own knobs (perturbation, wind, noise, link, arming)."""
    i32 = MAV_PARAM_TYPE_INT32
    f32 = MAV_PARAM_TYPE_REAL32
    return [
        ParamSpec("SIM_MASS_PCT", 0.0, f32, -90, 500, True, "truth mass offset, % (start-up)"),
        ParamSpec("SIM_INERTIA_PCT", 0.0, f32, -90, 500, True, "truth inertia offset, %"),
        ParamSpec("SIM_WIND_N", 0.0, f32, read_only=True, description="mean wind north, m/s"),
        ParamSpec("SIM_WIND_E", 0.0, f32, read_only=True, description="mean wind east, m/s"),
        ParamSpec("SIM_WIND_D", 0.0, f32, read_only=True, description="mean wind down, m/s"),
        ParamSpec("SIM_NOISE", 0, i32, 0, 1, True, "sensor noise on (start-up)"),
        ParamSpec("SIM_SEED", 0, i32, read_only=True, description="RNG seed"),
        ParamSpec("SIM_MAX_THRUST", 0.0, f32, read_only=True, description="max thrust, N"),
        ParamSpec("SIM_MAX_TRQ_X", 0.0, f32, read_only=True, description="max roll torque, Nm"),
        ParamSpec("SIM_MAX_TRQ_Y", 0.0, f32, read_only=True, description="max pitch torque"),
        ParamSpec("SIM_MAX_TRQ_Z", 0.0, f32, read_only=True, description="max yaw torque, Nm"),
        ParamSpec("SIM_LOSS_UP", 0.0, f32, 0, 1, description="uplink loss probability"),
        ParamSpec("SIM_LOSS_DN", 0.0, f32, 0, 1, description="downlink loss probability"),
        ParamSpec("SIM_DELAY_MS", 0.0, f32, 0, 10_000, description="one-way delay, ms"),
        ParamSpec("SIM_JITTER_MS", 0.0, f32, 0, 10_000, description="extra random delay, ms"),
        ParamSpec("SIM_DUP", 0.0, f32, 0, 1, description="duplication probability"),
        ParamSpec("SIM_CUT", 0, i32, 0, 1, description="1 = link cut (both directions)"),
        ParamSpec("SIM_ARM_DELAY", 0.0, f32, 0, 3600, description="s before arming is allowed"),
        ParamSpec("SIM_EKF_OK", 1, i32, 0, 1, description="0 = arming refused (not ready)"),
        ParamSpec("SIM_HOVER_TRUE", 0, i32, 0, 1, True, "1 = hover param = true hover thrust"),
        ParamSpec("SIM_BAT_SAG", 0.0, f32, 0, 100, description="thrust lost, % per armed minute"),
        ParamSpec("SIM_EKF_WARMUP", 0.0, f32, 0, 86400, True, "estimator warm-up, s (start-up)"),
        ParamSpec("SIM_GPS", 1, i32, 0, 1, True, "0 = no GPS (motion capture; start-up)"),
        ParamSpec("SIM_EST_ERR", 0, i32, 0, 1, True, "1 = estimator errors (start-up)"),
        ParamSpec("SIM_UPTIME", 0.0, f32, 0, 1e7, True, "vehicle clock at start, s (start-up)"),
        ParamSpec("SIM_MOT_ARM_DLY", 0.0, f32, 0, 60, True, "ArduCopter ARMING_DELAY_SEC, s"),
    ]
