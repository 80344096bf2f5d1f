"""The emulator's own navigator: modes flown by its position controller (hold, take-off, land,
return), offboard/guided setpoints handed to the motors, and the output shaping on the ground.

`Navigation` is the layer of `Personality` between the MAVLink layer (`wire.py`) and the
core (`base.py`: arming, control tick, output stage, declared here for the type checker).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
from pymavlink.dialects.v20 import common as mav

from flightdefs.rotations import FloatArray, quat_from_euler, rotmat_from_quat
from sitl_plant.params import PlantParams
from sitl_plant.personality.kinds import Navigator, NavKind, SetpointKind
from sitl_plant.personality.types import InnerSetpoint, NavState
from sitl_plant.personality.wire import WireProtocol
from sitl_plant.position_control import PositionController, PositionTarget


class Navigation(WireProtocol):
    """Navigator state machine and setpoint flying; the core comes from `Personality`."""

    mode: str
    pos_ctrl: PositionController
    truth: PlantParams
    _nav: NavState | None
    _climb_int: float
    _applied: InnerSetpoint | None
    _last_tick_ns: int
    _pos_ctrl_ran_ns: int | None

    if TYPE_CHECKING:  # the core (base.py) and the personalities define these

        def nav_mode_for(self, mode: str) -> Navigator | None: ...
        def mode_name(self) -> str: ...
        def hover_norm(self) -> float: ...
        def out_attitude(self, q: FloatArray, thrust_norm: float, omega_ff: FloatArray) -> None: ...
        def out_rates(self, omega: FloatArray, thrust_norm: float) -> None: ...
        def out_torque(self, thrust_norm: float, torque_frd_nm: FloatArray) -> None: ...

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
        if nav is not None and not (nav == Navigator.HOLD and hold_at is not None):
            self.pos_ctrl.reset(yaw)
        if nav == Navigator.HOLD:
            self._nav = NavState(NavKind.HOLD, hold_at or PositionTarget.hold(pos, yaw))
        elif nav == Navigator.LAND:
            self._nav = NavState(NavKind.LAND, self._land_target(pos, yaw))
        elif nav == Navigator.RTL:
            self._nav = NavState(NavKind.RTL_CLIMB, PositionTarget.hold(pos, yaw))
        elif nav == Navigator.TAKEOFF:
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
        self._nav = NavState(NavKind.TAKEOFF, target)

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
        if nav.kind == NavKind.TAKEOFF and not nav.done:
            if abs(pos[2] - nav.target.pos_ned_m[2]) < self.takeoff_acceptance_m():
                nav.done = True
                self.takeoff_reached()
        elif nav.kind == NavKind.RTL_CLIMB:
            climb_z = min(pos[2], self.home_ned_m[2] - self.rtl_altitude_m())
            if nav.target.pos_ned_m[2] != climb_z and not math.isnan(nav.target.pos_ned_m[2]):
                nav.target = PositionTarget.hold(
                    np.array([pos[0], pos[1], climb_z]), self.yaw_rad()
                )
            if abs(pos[2] - climb_z) < 0.3:
                self._nav = NavState(
                    NavKind.RTL_RETURN,
                    PositionTarget(
                        np.array([self.home_ned_m[0], self.home_ned_m[1], climb_z]),
                        np.zeros(3),
                        np.zeros(3),
                        nav.target.yaw_rad,
                        vel_max_xy_m_s=self.rtl_speed_m_s(),
                    ),
                )
        elif (
            nav.kind == NavKind.RTL_RETURN
            and math.hypot(pos[0] - self.home_ned_m[0], pos[1] - self.home_ned_m[1]) < 0.5
        ):
            self._nav = NavState(
                NavKind.RTL_LAND, self._land_target(np.array(self.home_ned_m), self.yaw_rad())
            )

    def nav_wants_up(self) -> bool:
        """The navigator target asks to climb (a take-off, or a target well above)."""
        nav = self._nav
        if nav is None:
            return False
        target, meas = nav.target, self._meas
        if nav.kind == NavKind.TAKEOFF and not nav.done:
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
        self._pos_ctrl_ran_ns = self.t_ns
        q, thrust = self.shape_position_output(cmd.q_ned_frd, cmd.thrust_norm)
        self.out_attitude(q, thrust, np.array([0.0, 0.0, cmd.yaw_rate_ff_rad_s]))
        self._last_attitude_target = (q, np.zeros(3), thrust)

    def position_control_ran_last_tick(self) -> bool:
        """The position controller produced the latest control tick's output (ArduPilot
        `AC_PosControl::is_active_NE`: updated within the last loop)."""
        return self._pos_ctrl_ran_ns is not None and self._pos_ctrl_ran_ns >= self._last_tick_ns

    def _idle_on_ground(self) -> None:
        """Motors at idle, attitude held level: no thrust (idle is thrust 0 for both)."""
        q = quat_from_euler(0.0, 0.0, self.yaw_rad())
        self.out_attitude(q, 0.0, np.zeros(3))

    def _fly_setpoint(self, sp: InnerSetpoint, dt_s: float) -> None:
        """Apply an offboard/guided setpoint to the simulator."""
        self._applied = sp
        if sp.kind == SetpointKind.POSITION and sp.position is not None:
            if self._nav is None or self._nav.kind != NavKind.OFFBOARD:
                self.pos_ctrl.reset(self.yaw_rad())
                self._nav = NavState(NavKind.OFFBOARD, sp.position)
            self._nav.target = sp.position
            self._fly_position(dt_s)
            return
        if sp.kind == SetpointKind.TORQUE and sp.torque_norm_frd is not None:
            torque = sp.torque_norm_frd * np.asarray(self.truth.max_torque_frd_nm, dtype=float)
            self.out_torque(sp.thrust_norm, torque)
            return
        thrust_norm = sp.thrust_norm
        if not math.isfinite(thrust_norm):
            thrust_norm = self._climb_rate_thrust(sp, dt_s)
        if sp.kind == SetpointKind.RATES:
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
