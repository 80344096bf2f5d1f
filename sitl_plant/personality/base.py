"""What both autopilot personalities share: the core (start-up state, hooks, estimator, output
stage, control tick, arming) on top of the navigator (`navigation.py`), the MAVLink layer
(`wire.py`) and the telemetry builders (`telemetry.py`).

A personality is the autopilot half of the emulator. It receives decoded MAVLink messages
(`handle`), is ticked at the autopilot's control rate (`on_time`), drives the simulator through
its command interface and queues outgoing MAVLink messages in `outbox`. It reads no clock and
opens no socket: the endpoint owns time and transport, so a lockstep run is deterministic.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
from pymavlink.dialects.v20 import common as mav

from flightdefs.rotations import FloatArray
from sitl_plant.estimator import (
    Estimator,
    EstimatorConfig,
    EstimatorFlags,
    EstimatorStatus,
    yaw_rotated,
)
from sitl_plant.mission_protocol import PX4_MISSION_PROFILE, MissionProfile, MissionStore
from sitl_plant.params import PlantParams
from sitl_plant.params_store import ParamError, ParamSpec, ParamStore
from sitl_plant.personality.kinds import Navigator, NavKind, SetpointKind
from sitl_plant.personality.navigation import Navigation
from sitl_plant.personality.sim_params import emulator_param_specs
from sitl_plant.personality.telemetry import (
    GPS_FIELD_LLA,
    HOME_ALT_AMSL_M,
    lat_lon_alt,
)
from sitl_plant.personality.types import (
    CONTROL_PERIOD_NS,
    SETPOINT_STREAM_GAP_NS,
    TICK_MESSAGES,
    InnerSetpoint,
    NavState,
    SimulatorLike,
    Stream,
)
from sitl_plant.position_control import PositionControlConfig, PositionController

__all__ = [
    "HOME_ALT_AMSL_M",
    "TICK_MESSAGES",
    "InnerSetpoint",
    "NavState",
    "Personality",
    "SimulatorLike",
    "emulator_param_specs",
    "lat_lon_alt",
]


class Personality(Navigation):
    """Common autopilot behaviour; PX4 and ArduPilot subclasses fill in the differences."""

    AUTOPILOT_ID: int = mav.MAV_AUTOPILOT_GENERIC
    NAME: str = "generic"
    PARAM_ENCODING: str = "px4"
    HOVER_PARAM: str = ""
    """The autopilot's hover-thrust parameter (MPC_THR_HOVER / MOT_THST_HOVER), "" = none."""
    EKF_NOT_READY_TEXT: str = "Arming denied: estimator not ready"
    MISSION_PROFILE: MissionProfile = PX4_MISSION_PROFILE
    """How this autopilot runs the mission protocol (`sitl_plant/mission_protocol.py`)."""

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
        self.missions = MissionStore(self.MISSION_PROFILE, sysid, compid)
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
        self._last_tick_ns = self.t_ns  # vehicle time of the latest control tick
        self._pos_ctrl_ran_ns: int | None = None  # vehicle time the position controller last ran

    # ------------------------------------------------------------------ subclass hooks
    def param_specs(self) -> list[ParamSpec]:
        return []

    def boot_mode(self) -> str:
        raise NotImplementedError

    def custom_mode(self) -> int:
        raise NotImplementedError

    def base_mode_flags(self) -> int:
        return int(mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED)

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

    def nav_mode_for(self, mode: str) -> Navigator | None:
        """Which navigator a mode uses (None: no navigator)."""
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
            | mav.MAV_PROTOCOL_CAPABILITY_MISSION_INT
            | mav.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE
            | mav.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY
        )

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
        origin = self.origin_lla()
        if hasattr(self, "missions") and origin is not None:
            lat, lon, alt_mm = lat_lon_alt(origin, self.home_ned_m)
            self.missions.set_home(lat, lon, alt_mm / 1000.0)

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

    # ------------------------------------------------------------------ time
    def next_event_ns(self) -> int:
        """Vehicle ns of the next control tick or stream due time, whichever comes first."""
        due = self.streams_due_ns()
        nxt = self._next_control_ns
        return due if due < nxt else nxt

    def on_time(self, t_ns: int) -> None:
        """The vehicle clock reached `t_ns`: run due control ticks, then due telemetry."""
        self.t_ns = t_ns
        if t_ns >= self._next_control_ns:
            dt_s = CONTROL_PERIOD_NS * 1e-9
            self._last_tick_ns = t_ns
            self._refresh_measurement()
            self.update_estimator_state()
            self.control_tick(dt_s)
            self._next_control_ns += CONTROL_PERIOD_NS
            if self._next_control_ns <= t_ns:
                self._next_control_ns = t_ns + CONTROL_PERIOD_NS
            self._send_mission_replies(self.missions.on_time(t_ns))
        self._emit_due(t_ns)

    def on_lockstep_idle(self) -> None:
        """Lockstep, no message for a wall-clock second (vehicle time stands still): repeat an
        upload's outstanding item request, which the vehicle-clock retry cannot do for a ground
        station that does not tick (sitl_plant/mission_protocol.py)."""
        self._send_mission_replies(self.missions.repeat_request())

    def _refresh_measurement(self) -> None:
        """Sense once per simulator time: control and telemetry at one instant agree. What the
        autopilot senses is its estimator's output (`Estimator.apply`), never the bare truth."""
        if self._meas.t_ns != self.sim.t_ns:
            estimator = self.estimator
            if estimator.config.error:
                flags = self.estimator_flags()
                self._meas = estimator.apply(self.sim.measure(), self.sim.t_ns, flags)
            else:  # `apply` hands the measurement back as it is: no flags to compute
                self._meas = self.sim.measure()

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
        self._disarm_after_landed_delay(self.landed, hold=self._wants_climb)

    def _disarm_after_landed_delay(
        self, landed: bool, hold: Callable[[], bool] | None = None
    ) -> None:
        """The auto-disarm timer every personality shares: an airborne tick resets it (and
        marks a flight since arming); `disarm_delay_ns` of `landed` in a row disarms, unless
        `hold()` (asked at that moment) says not yet."""
        if not landed:
            self._flew_since_arm = True
            self._landed_since_ns = None
            return
        if self._landed_since_ns is None:
            self._landed_since_ns = self.t_ns
        delay = self.disarm_delay_ns()
        if delay is None or self.t_ns - self._landed_since_ns < delay:
            return
        if hold is None or not hold():
            self.disarm("Disarmed: landed" if self._flew_since_arm else "Disarmed: no takeoff")

    def _wants_climb(self) -> bool:
        nav = self._nav
        if self.setpoint_allowed_mode() and self._setpoint is not None:
            sp = self._setpoint
            if sp.kind in (SetpointKind.ATTITUDE, SetpointKind.RATES, SetpointKind.TORQUE):
                if math.isfinite(sp.thrust_norm):
                    return sp.thrust_norm > 0.5 * self.hover_norm()
                return sp.climb_rate_up_m_s > 0.05
            return True
        return nav is not None and nav.kind == NavKind.TAKEOFF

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
        return self._nav is None or self._nav.kind == NavKind.OFFBOARD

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
