"""ArduCopter's motor output stage for the ArduPilot personality: spool logic, angle boost, land
detector, crash check, hover-throttle learning and auto-disarm, as `ModeGuided::angle_control_run`
and `Copter::motors_output` use them (`sitl_plant/ardupilot_motors.py` holds the pieces), plus
the Copter mode tables both layers use.

`ArduCopterOutput` sits between the shared `Personality` and `ArduPilotPersonality` (modes,
parameters, setpoint rules), whose few methods it calls are declared for the type checker.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from pymavlink.dialects.v20 import common as mav

from flightdefs.rotations import FloatArray, euler_from_quat, quat_from_euler, rotmat_from_quat
from sitl_plant.ardupilot_motors import (
    GROUND_IDLE,
    THROTTLE_UNLIMITED,
    CrashCheck,
    DesiredSpool,
    LandDetector,
    Spool,
    angle_boost,
    arming_delay_over,
)
from sitl_plant.personality.base import InnerSetpoint, Personality
from sitl_plant.personality.kinds import NavKind, SetpointKind

COPTER_MODES = {
    0: "STABILIZE",
    2: "ALT_HOLD",
    4: "GUIDED",
    5: "LOITER",
    6: "RTL",
    9: "LAND",
    17: "BRAKE",
    20: "GUIDED_NOGPS",
}
MODE_NUMBERS = {name: num for num, name in COPTER_MODES.items()}
ARMABLE_MODES = frozenset({"STABILIZE", "ALT_HOLD", "GUIDED", "LOITER", "GUIDED_NOGPS"})
TAKEOFF_MODES = frozenset({"GUIDED", "LOITER", "ALT_HOLD"})
GUIDED_MODES = frozenset({"GUIDED", "GUIDED_NOGPS"})
# Mode::requires_GPS(): these need a position estimate (Copter::set_mode refuses them armed
# without one, "Mode change to GUIDED failed: requires position"; arming checks likewise).
POSITION_MODES = frozenset({"GUIDED", "LOITER", "RTL", "BRAKE"})
MANUAL_THROTTLE_MODES = frozenset({"STABILIZE"})
LANDING_MODES = frozenset({"LAND"})
GUID_OPTION_THRUST = 8  # bit 3: SET_ATTITUDE_TARGET thrust is thrust, not climb rate
FORCE_ARM_MAGIC = 2989
FORCE_DISARM_MAGIC = 21196

# FS_GCS_ENABLE: 1 RTL, 2 RTL (continue mission), 3 SmartRTL->RTL, 4 SmartRTL->Land, 5 Land
GCS_FS_ACTIONS = {1: "RTL", 2: "RTL", 3: "RTL", 4: "LAND", 5: "LAND"}


class ArduCopterOutput(Personality):
    """Motors, land detector and crash check between the autopilot's commands and the simulator."""

    _spool: Spool | None = None
    _land: LandDetector | None = None
    _crash: CrashCheck | None = None
    _in_setpoint = False
    # kind, q or omega, thrust, feed-forward, angle boost
    _request: tuple[SetpointKind, Any, float, Any, bool] | None = None
    _desired = DesiredSpool.SHUT_DOWN
    _throttle = 0.0  # throttle after angle boost (motors->get_throttle())
    _throttle_lower = True
    _target_tilt = 0.0
    _angle_error = 0.0
    _accel_f: FloatArray | None = None

    def motors(self) -> tuple[Spool, LandDetector]:
        if self._spool is None or self._land is None:
            g = self.params.get
            self._spool = Spool(g("MOT_SPOOL_TIME"), g("MOT_SPIN_ARM"), g("MOT_SPIN_MIN"))
            self._land = LandDetector()
            self._crash = CrashCheck()
        return self._spool, self._land

    def on_param_changed(self, name: str, value: float) -> None:
        super().on_param_changed(name, value)
        if self._spool is not None and name.startswith(("MOT_SPOOL", "MOT_SPIN")):
            g = self.params.get
            self._spool.spool_time_s = g("MOT_SPOOL_TIME")
            self._spool.spin_arm, self._spool.spin_min = g("MOT_SPIN_ARM"), g("MOT_SPIN_MIN")

    def land_detected(self) -> bool:
        return self.motors()[1].land_complete

    def landed_state(self) -> int:
        """Copter's EXTENDED_SYS_STATE: land_complete -> on the ground."""
        if not self.armed or self.land_detected():
            return int(mav.MAV_LANDED_STATE_ON_GROUND)
        return super().landed_state()

    def ground_idle(self, wants_up: bool) -> bool:
        return self.land_detected() and not wants_up

    def shape_position_output(self, q: FloatArray, thrust_norm: float) -> tuple[FloatArray, float]:
        """Descending onto the ground, the z controller winds the throttle down to zero (the
        lower limit the land detector waits for; the emulator's cascade stops at 12 %), and once
        `land_complete_maybe` the horizontal controller is relaxed "to prevent tipping over"
        (config.h LAND_DETECTOR_MAYBE_TRIGGER_SEC): a level attitude."""
        if self.motors()[1].land_complete_maybe and self.nav_wants_down():
            q = quat_from_euler(0.0, 0.0, euler_from_quat(q)[2])
        if self._meas.landed and self.nav_wants_down():
            return q, 0.0
        return q, thrust_norm

    def _fly_setpoint(self, sp: InnerSetpoint, dt_s: float) -> None:
        self._in_setpoint = True
        try:
            super()._fly_setpoint(sp, dt_s)
        finally:
            self._in_setpoint = False

    def _boost_wanted(self) -> bool:
        """GUIDED thrust (GUID_OPTIONS bit 3) goes through set_throttle_out(.., true, ..)."""
        return self._in_setpoint and bool(self.params.get_int("GUID_OPTIONS") & GUID_OPTION_THRUST)

    def out_attitude(self, q: FloatArray, thrust_norm: float, omega_ff: FloatArray) -> None:
        self._request = (SetpointKind.ATTITUDE, q, thrust_norm, omega_ff, self._boost_wanted())
        self._apply_output()

    def out_rates(self, omega: FloatArray, thrust_norm: float) -> None:
        self._request = (SetpointKind.RATES, omega, thrust_norm, None, self._boost_wanted())
        self._apply_output()

    def out_torque(self, thrust_norm: float, torque_frd_nm: FloatArray) -> None:
        self._request = (SetpointKind.TORQUE, torque_frd_nm, thrust_norm, None, False)
        self._apply_output()

    def out_motors_off(self) -> None:
        self._request = None
        super().out_motors_off()

    def _positive(self) -> bool:
        """angle_control_run's positive_thrust_or_climbrate (a take-off request); for the
        navigator's modes: a target above, or a take-off."""
        sp = self._setpoint
        if self.setpoint_allowed_mode() and sp is not None and self._nav_is_offboard():
            if sp.kind == SetpointKind.POSITION:
                return self.nav_wants_up()
            if math.isfinite(sp.thrust_norm):
                return sp.thrust_norm > 0.0
            return sp.climb_rate_up_m_s > 0.0
        return self._nav is not None and self.nav_wants_up()

    def _apply_output(self) -> None:
        """Shape the request as AP_Motors would and hand it to the simulator."""
        spool, land = self.motors()
        req = self._request
        if not self.armed or req is None:
            return
        q_now = self._meas.q_ned_frd
        cos_now = float(rotmat_from_quat(q_now)[2, 2])
        if land.land_complete:
            # make_safe_ground_handling / zero_throttle_and_relax_ac: target = current attitude,
            # integrators reset, no throttle; spool up only for a take-off request.
            self._desired = (
                DesiredSpool.THROTTLE_UNLIMITED if self._positive() else DesiredSpool.GROUND_IDLE
            )
            self._throttle, self._throttle_lower = 0.0, True
            self._target_tilt, self._angle_error = math.acos(min(1.0, cos_now)), 0.0
            self._last_thrust_cmd = 0.0
            self.sim.freeze_rate_integrators(True)
            self.sim.command_attitude(self.sim_attitude(q_now), 0.0, np.zeros(3))
            return
        self._desired = DesiredSpool.THROTTLE_UNLIMITED
        kind, target, thrust, ff, boost = req
        enabled = self.params.get_int("ATC_ANGLE_BOOST") == 1
        throttle = angle_boost(thrust, cos_now, enabled) if boost else thrust
        self._throttle = throttle
        out, self._throttle_lower = spool.output(throttle)
        self._last_thrust_cmd = out
        self.sim.freeze_rate_integrators(False)
        if kind == SetpointKind.ATTITUDE:
            self._target_tilt = math.acos(
                min(1.0, max(-1.0, float(rotmat_from_quat(target)[2, 2])))
            )
            dot = min(1.0, abs(float(np.dot(target, q_now))))
            self._angle_error = 2.0 * math.acos(dot)
            self.sim.command_attitude(self.sim_attitude(target), self.thrust_n(out), ff)
        elif kind == SetpointKind.RATES:
            self._target_tilt, self._angle_error = math.acos(min(1.0, cos_now)), 0.0
            self.sim.command_rates(target, self.thrust_n(out))
        else:
            self.sim.command_torque(self.thrust_n(out), target)

    def after_actuate(self, dt_s: float) -> None:
        spool, land = self.motors()
        m = self._meas
        R = rotmat_from_quat(m.q_ned_frd)
        a_ef = R @ np.asarray(m.specific_force_frd_m_s2, dtype=float) + np.array(
            [0.0, 0.0, self.truth.gravity_m_s2]
        )
        alpha = dt_s / (dt_s + 1.0 / (2.0 * math.pi * 1.0))  # LAND_DETECTOR_ACCEL_LPF_CUTOFF
        self._accel_f = (
            a_ef if self._accel_f is None else self._accel_f + alpha * (a_ef - self._accel_f)
        )
        accel = float(np.linalg.norm(self._accel_f))
        spool.update(dt_s, self.armed, self._desired, self._throttle, self.motor_interlock())
        if (
            self.armed
            and land.land_complete
            and self._positive()
            and spool.state == THROTTLE_UNLIMITED
        ):
            land.set_land_complete(False)  # angle_control_run / takeoff: the motors are up
            self._climb_int = 0.0
        land.update(
            dt_s, armed=self.armed, throttle_lower=self._throttle_lower,
            throttle_mix_min=self._throttle_mix_min(), target_tilt_rad=self._target_tilt,
            angle_error_rad=self._angle_error, accel_filtered_m_s2=accel,
            vz_m_s=float(m.vel_ned_m_s[2]),
        )  # fmt: skip
        self._crash_check(dt_s, accel)
        self.learn_hover_throttle(dt_s)
        self._apply_output()

    def _throttle_mix_min(self) -> bool:
        """Copter::update_throttle_mix: autopilot modes mix for attitude unless a descent is
        demanded; GUIDED thrust does not run the z controller (assumed at mix min, so its land
        detector can trigger, as observed on SITL)."""
        if self._in_guided_thrust() or self.mode in MANUAL_THROTTLE_MODES:
            return True
        return self.nav_wants_down()

    def _in_guided_thrust(self) -> bool:
        sp = self._setpoint
        return (
            self.setpoint_allowed_mode()
            and sp is not None
            and sp.kind != SetpointKind.POSITION
            and self._nav_is_offboard()
        )

    def _crash_check(self, dt_s: float, accel: float) -> None:
        assert self._crash is not None
        speed = float(np.linalg.norm(self._meas.vel_ned_m_s))
        active = self.armed and not self.land_detected()
        crashed = self._crash.update(
            dt_s, active=active, angle_error_rad=self._angle_error,
            accel_filtered_m_s2=accel, speed_m_s=speed,
        )  # fmt: skip
        if crashed:
            text = (
                f"Crash: Disarming: AngErr={math.degrees(self._angle_error):.0f}>30, "
                f"Accel={accel:.1f}<3.0"
            )
            self.statustext(mav.MAV_SEVERITY_EMERGENCY, text)
            self.disarm("Disarmed: crash")

    def learn_hover_throttle(self, dt_s: float) -> None:
        """MOT_HOVER_LEARN (Copter::update_throttle_hover, AP_MotorsMulticopter::
        update_throttle_hover): armed, not landed, not manual throttle, no climb or descent
        demanded, |vz| < 0.6 m/s, roll and pitch within 5 deg: MOT_THST_HOVER +=
        dt / (dt + 10 s) (throttle - MOT_THST_HOVER), within 0.125..0.6875."""
        if self.params.get_int("MOT_HOVER_LEARN") == 0 or not self.armed or self.land_detected():
            return
        if self.mode in MANUAL_THROTTLE_MODES or not self._vel_desired_z_zero():
            return
        m = self._meas
        roll, pitch, _ = euler_from_quat(m.q_ned_frd)
        level = abs(roll) < math.radians(5.0) and abs(pitch) < math.radians(5.0)
        if self._throttle <= 0.0 or abs(float(m.vel_ned_m_s[2])) >= 0.6 or not level:
            return
        hover = self.params.get("MOT_THST_HOVER")
        hover += dt_s / (dt_s + 10.0) * (self._throttle - hover)
        self.params.set("MOT_THST_HOVER", min(max(hover, 0.125), 0.6875))

    def _vel_desired_z_zero(self) -> bool:
        """pos_control's desired vertical velocity is exactly zero: a navigator hold, or a
        GUIDED climb rate of 0 (thrust 0.5). GUIDED thrust does not update it (its value from
        D_init_controller, the climb speed at the time, is not exactly zero)."""
        sp = self._setpoint
        if self._in_guided_thrust() and sp is not None:
            return not math.isfinite(sp.thrust_norm) and sp.climb_rate_up_m_s == 0.0
        nav = self._nav
        holding = nav is not None and (
            nav.kind in (NavKind.HOLD, NavKind.OFFBOARD)
            or (nav.kind == NavKind.TAKEOFF and nav.done)
        )
        if nav is None or not holding:
            return False
        return bool(nav.target.vel_ff_ned_m_s[2] == 0.0 and not math.isnan(nav.target.pos_ned_m[2]))

    def auto_disarm_check(self) -> None:
        """ArduCopter motors.cpp auto_disarm_check: DISARM_DELAY s of land_complete (the pilot's
        throttle is at zero: no RC); LAND disarms once landed and spooled down to ground idle."""
        spool, _ = self.motors()
        landed = self.land_detected()
        landing = self.mode in LANDING_MODES or (
            self._nav is not None and self._nav.kind == NavKind.RTL_LAND
        )
        if landed and landing and self._flew_since_arm and spool.state == GROUND_IDLE:
            self.disarm("Disarmed: landed")
            return
        self._disarm_after_landed_delay(landed)

    def motor_interlock(self) -> bool:
        """`Copter::motors_output`: the interlock is off while `ap.in_arming_delay`, i.e. for
        ARMING_DELAY_SEC (SIM_MOT_ARM_DLY, 2 s by default) after arming (ArduCopter/motors.cpp,
        config.h); the motors stay in SHUT_DOWN meanwhile, silently."""
        return self.armed and arming_delay_over(
            self.t_ns - self._armed_at_ns, self.params.get("SIM_MOT_ARM_DLY")
        )

    def on_armed(self) -> None:
        self.motors()[1].set_land_complete(True)
        self._accel_f = None
