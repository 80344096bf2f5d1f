"""The flight core's control step (a mixin of `FlightCore`, gcs/flight/core.py): which setpoint
goes out this tick — the law's, or next to the ground the core's own (gcs/flight/ground.py) —
the thrust map with the online hover estimate (gcs/flight/hover.py), the tracking errors against
the estimate and, with the emulator, against the truth, and what the summary reports of them.

Clocks: every time here is the vehicle's (state stamps, `port.vehicle_now_s`); log stamps are
the link clock's (`port.link_now_ns`); compute times are wall CPU seconds.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import replace
from typing import TYPE_CHECKING, Any

import numpy as np

from flightdefs.rotations import quat_integrate
from gcs.flight import ground, hover, predictor
from gcs.flight.config import MAX_EXTRAPOLATION_S
from gcs.flight.ports import SetpointCommand
from gcs.flight.supervisor import Abort, AbortReason, LiftedOff, Phase
from gcs.flightlog import ControllerStepRecord
from gcs.link.codec import SetpointError
from gcs.smoothness import smoothness
from gcs.types import AttitudeThrustSetpoint, TorqueThrustSetpoint, VehicleState
from trajectories import FlatOutput

if TYPE_CHECKING:
    from gcs.autopilot import ThrustMap
    from gcs.flight.config import FlightConfig
    from gcs.flight.ports import VehiclePort
    from gcs.flight.reference import FlightReference
    from gcs.flight.result import FlightStats
    from gcs.flight.supervisor import Event, SupervisorState
    from gcs.flightlog import FlightLogWriter
    from gcs.laws.base import ControlLaw
    from gcs.link.budget import LinkPlan
    from gcs.vehicle_model import ControllerModel

HOVER_AFTER_RELEASE_S = 0.5  # vehicle s: the hover estimate waits this long after lift-off
HOVER_MIN_HEIGHT_M = 0.15  # above the lift-off ground: no ground contact in the windows
TRUTH_MATCH_S = 0.002  # a truth sample this close to a state's stamp is of the same instant


def extrapolate(state: VehicleState, t_s: float) -> VehicleState:
    """The state moved forward to `t_s` at constant velocity and body rate (latency hiding)."""
    dt = min(max(t_s - state.t_s, 0.0), MAX_EXTRAPOLATION_S)
    if dt <= 0.0:
        return state
    return VehicleState.of(  # the constructor's object, without its per-field __setattr__
        state.t_s + dt,
        state.pos_ned_m + state.vel_ned_m_s * dt,
        state.vel_ned_m_s,
        quat_integrate(state.q_ned_frd, state.omega_frd_rad_s, dt),
        state.omega_frd_rad_s,
    )


def cos_tilt(q_ned_frd: np.ndarray[Any, Any]) -> float:
    """The body z axis' vertical component: cos of the tilt (1 level)."""
    x, y = float(q_ned_frd[1]), float(q_ned_frd[2])
    return 1.0 - 2.0 * (x * x + y * y)


class ControlMixin:
    """The control half of `FlightCore` (see the module docstring)."""

    port: VehiclePort
    law: ControlLaw
    model: ControllerModel
    cfg: FlightConfig
    log: FlightLogWriter
    sup: SupervisorState
    stats: FlightStats
    ref: FlightReference
    thrust_map: ThrustMap | None
    plan: LinkPlan | None
    law_state: Any
    hover: hover.HoverEstimate | None

    def feed(self, event: Event) -> None: ...

    setpoint_stale: Callable[[], bool]  # LinkHealthMixin's (annotated: a stub would shadow it)

    def event(self, level: Any, text: str) -> None: ...
    def landed_event(self) -> None: ...

    def init_control(self) -> None:
        self.hover = None
        self.liftoff: ground.Liftoff | None = None
        self.touchdown: ground.Touchdown | None = None
        self.liftoff_thrust_norm = math.nan
        self.release_t_s = math.nan  # vehicle time tracking began
        self.ground_down_m = math.nan  # the estimate's down where the lift-off began
        self.last_used_t_s = -math.inf
        self.last_thrust_norm = 0.0
        self.last_diag: Any = None
        self._sp_state_t_s = -math.inf
        self._ticks_since_sp = 0
        self._pose_t_s = -math.inf
        self._truth_t_s = -math.inf
        self._smooth: list[tuple[float, float, Any]] = []  # track: (t, thrust sent, q sent)
        self.predictor_state = predictor.PredictorState()
        self.predictor_params = predictor.PredictorParams(
            self.model.mass_kg, self.model.gravity_m_s2, self.cfg.attitude_lag_s,
            self.cfg.max_loop_delay_s,
        )  # fmt: skip
        self.loop_delay_s = 0.0  # vehicle s: the newest control step's state age + uplink

    # ------------------------------------------------------------------ phase starts
    def start_liftoff(self) -> None:
        port = self.port
        st = port.tel.state
        assert st is not None and self.hover is not None
        self.ref.place(st.pos_ned_m)  # the ground as the estimate has it now
        self.log.planned_path(port.link_now_ns(), self.ref.planned_path_ned_m())
        self.ground_down_m = float(st.pos_ned_m[2])
        self.liftoff = ground.start_liftoff(st.t_s, self.hover.hover_norm, self.ground_down_m)

    def start_track(self) -> None:
        """Release: the trajectory clock starts now, the law from its initial state."""
        now = self.port.vehicle_now_s()
        self.ref.start(now)
        self.release_t_s = now
        if self.sup.ground_start:
            st = self.port.tel.state
            if st is not None:
                # where the vehicle will be when the first law setpoint reaches it (it is
                # climbing: under delay the newest state is a loop delay behind)
                st = self._predicted(st, now + (self.port.uplink_delay_s() or 0.0))
                self.ref.lift_start_to(float(st.pos_ned_m[2]))
                self.log.planned_path(self.port.link_now_ns(), self.ref.planned_path_ned_m())
            self.law_state = self.law.initial_state()

    def start_touchdown(self) -> None:
        st = self.port.tel.state
        t = st.t_s if st is not None else self.port.vehicle_now_s()
        self.touchdown = ground.start_touchdown(t, float(self.ref.end_point().pos_ned_m[2]))

    # ------------------------------------------------------------------ the step
    def control_step(self, lateness_s: float) -> bool:
        """Compute and send this tick's setpoint; False when none is due (the link plan's
        setpoint rate is below the tick rate and no new state arrived)."""
        port = self.port
        st = port.tel.state
        if st is None or not self._setpoint_due(st):
            return False
        now_s = max(port.vehicle_now_s(), st.t_s)
        if now_s <= self.last_used_t_s:
            now_s = self.last_used_t_s + 1e-6
        self.stats.latencies_s.append(now_s - st.t_s)
        uplink_s = port.uplink_delay_s() or 0.0
        self.loop_delay_s = now_s - st.t_s + uplink_s
        obs = ground.GroundObservation(st.t_s, float(st.pos_ned_m[2]), float(st.vel_ned_m_s[2]),
                                       port.tel.landed)  # fmt: skip
        phase = self.sup.phase  # the phase whose logic decides this setpoint (it may end now)
        thrust = self._ground_thrust(obs)
        if self.sup.terminal:
            return False
        if thrust is not None:
            self._ground_setpoint(st, now_s, thrust, phase)
        else:
            self._law_step(st, now_s, now_s + uplink_s, lateness_s)
        self.last_used_t_s = now_s
        return True

    def _record_sent(self, st: VehicleState, t_apply_s: float, sp: Any, thrust_norm: float) -> None:
        """The setpoint just sent, for the delay predictor: from `t_apply_s` (vehicle clock)
        the vehicle flies its thrust (as the thrust map turns the clamped command back into
        newtons) along its attitude's body axis."""
        tm = self.thrust_map
        if not self.cfg.predict_delay or tm is None:
            return
        z = None
        if isinstance(sp, AttitudeThrustSetpoint):
            q = sp.q_ned_frd
            z = predictor.body_down_axis((float(q[0]), float(q[1]), float(q[2]), float(q[3])))
        sent = predictor.SentSetpoint(t_apply_s, tm.force_from_norm(thrust_norm), z)
        self.predictor_state = predictor.record(self.predictor_state, sent, st.t_s)

    def _predicted(self, st: VehicleState, t_target_s: float) -> VehicleState:
        """The state the law sees: predicted to `t_target_s` (the setpoint's arrival, vehicle
        clock) through the setpoints in flight, or, without the predictor, extrapolated at
        constant velocity (at most MAX_EXTRAPOLATION_S); stamped `t_target_s`."""
        if self.cfg.predict_delay:
            est = predictor.predict(self.predictor_state, st, t_target_s, self.predictor_params)
        else:
            est = extrapolate(st, t_target_s)
        # `replace(est, t_s=t_target_s)` without its per-field `__setattr__` (per step)
        return VehicleState.of(
            t_target_s, est.pos_ned_m, est.vel_ned_m_s, est.q_ned_frd, est.omega_frd_rad_s
        )

    def _setpoint_due(self, st: VehicleState) -> bool:
        every = 1 if self.plan is None else self.plan.setpoint_every
        self._ticks_since_sp += 1
        if every > 1 and st.t_s <= self._sp_state_t_s and self._ticks_since_sp < every:
            return False
        self._ticks_since_sp = 0
        self._sp_state_t_s = st.t_s
        return True

    def _ground_thrust(self, obs: ground.GroundObservation) -> float | None:
        """The core's own thrust this step (None: the law flies), advancing the lift-off and
        the touchdown, and feeding their events."""
        phase = self.sup.phase
        if phase in (Phase.PRESTREAM, Phase.OFFBOARD):
            return 0.0 if self.sup.ground_start else None
        if phase is Phase.LIFTOFF and self.liftoff is not None:
            step = ground.liftoff_step(self.liftoff, obs)
            self.liftoff = step.state
            if step.failure:
                self.feed(Abort(AbortReason.TAKEOFF_FAILED, step.failure))
            elif step.lifted_off:
                self._lifted_off(step)
            return step.thrust_norm
        if phase is Phase.TOUCHDOWN and self.touchdown is not None:
            td = ground.touchdown_step(self.touchdown, obs, self.last_thrust_norm)
            self.touchdown = td.state
            if td.failure:
                self.feed(Abort(AbortReason.LANDING_FAILED, td.failure))
            elif td.landed:
                self.landed_event()
            return td.thrust_norm
        if phase is Phase.DISARM:
            return 0.0  # after a touchdown: idle until the vehicle disarms
        return None

    def _lifted_off(self, step: ground.LiftoffStep) -> None:
        self.liftoff_thrust_norm = step.liftoff_thrust_norm
        assert self.hover is not None
        self.hover = hover.fuse_direct(self.hover, step.liftoff_thrust_norm)
        self._use_hover()
        self.event("info", f"lift-off at thrust {step.thrust_norm:.3f}: hover thrust "
                           f"{step.liftoff_thrust_norm:.3f} measured, estimate "
                           f"{self.hover.hover_norm:.3f}")  # fmt: skip
        self.feed(LiftedOff())

    def _use_hover(self) -> None:
        est, tm = self.hover, self.thrust_map
        if self.cfg.estimate_hover and est is not None and tm is not None and (
            est.hover_norm != tm.hover_thrust_norm
        ):  # fmt: skip
            self.thrust_map = replace(tm, hover_thrust_norm=est.hover_norm)

    def _reference_now(self, now_s: float) -> tuple[FlatOutput, float, FlatOutput | None]:
        if self.sup.phase is Phase.TOUCHDOWN and self.touchdown is not None:
            down, vd = self.touchdown.reference_down(now_s)
            end = self.ref.end_point()
            pos = end.pos_ned_m.copy()
            pos[2] = down
            return replace(end, t_s=now_s, pos_ned_m=pos,
                           vel_ned_m_s=np.array([0.0, 0.0, vd])), math.nan, None  # fmt: skip
        return self.ref.at(now_s, self.sup.tracking)

    def _ground_setpoint(
        self, st: VehicleState, now_s: float, thrust_norm: float, phase: Phase
    ) -> None:
        """Level on the reference heading at `thrust_norm` (torque laws: a level-attitude
        torque hold), logged on /controller/ground."""
        port, tm = self.port, self.thrust_map
        assert tm is not None
        ref, _, _ = self._reference_now(now_s)
        yaw = float(ref.yaw_rad)
        thrust_norm = min(max(thrust_norm, 0.0), 1.0)
        thrust_n = tm.force_from_norm(thrust_norm)
        torque = None
        sp: AttitudeThrustSetpoint | TorqueThrustSetpoint
        if self.law.output_kind == "torque":
            tq = ground.level_torque_frd(st.q_ned_frd, st.omega_frd_rad_s, yaw,
                                         self.model.inertia_kg_m2)  # fmt: skip
            sp = TorqueThrustSetpoint(thrust_n, tq)
            torque = np.clip(tq / self.model.max_torque_frd_nm, -1.0, 1.0).tolist()
        else:
            sp = AttitudeThrustSetpoint(ground.level_quat(yaw), np.zeros(3), thrust_n)
        try:
            encoded = port.encode_setpoint(SetpointCommand(sp, thrust_norm, torque, 0.0))
        except (SetpointError, ValueError) as exc:
            self.feed(Abort(AbortReason.INTERNAL_ERROR, f"ground setpoint: {exc}"))
            return
        if self.setpoint_stale():
            return
        t_ns = port.link_now_ns()
        port.send_setpoint(encoded)
        self._record_sent(st, now_s + (port.uplink_delay_s() or 0.0), sp, thrust_norm)
        self.last_thrust_norm = thrust_norm
        stage = ""
        if phase is Phase.LIFTOFF and self.liftoff is not None:
            stage = self.liftoff.stage
        elif phase is Phase.TOUCHDOWN and self.touchdown is not None:
            stage = self.touchdown.stage
        self.log.ground_step(t_ns, {
            "t_vehicle_s": now_s, "phase": phase.value, "stage": stage,
            "thrust_norm": thrust_norm, "yaw_rad": yaw,
            "pos_ned_m": st.pos_ned_m.tolist(), "vel_ned_m_s": st.vel_ned_m_s.tolist(),
            "landed": port.tel.landed,
        })  # fmt: skip

    def _law_step(self, st: VehicleState, now_s: float, t_apply_s: float,
                  lateness_s: float) -> None:  # fmt: skip
        """The law on the state predicted to `t_apply_s` (when this setpoint reaches the
        vehicle, vehicle clock) against the reference of that instant; `now_s` is the
        vehicle time now (the log's step time)."""
        port = self.port
        wall0 = time.perf_counter()
        est = self._predicted(st, t_apply_s)
        tracking = self.sup.tracking
        ref, t_ref, raw_ref = self._reference_now(t_apply_s)
        try:
            step = self.law.step(self.law_state, est, ref)
            cmd = self._command(step.setpoint, ref.yaw_rate_rad_s)
            encoded = port.encode_setpoint(cmd)
        except (SetpointError, ValueError, FloatingPointError) as exc:
            self.feed(Abort(AbortReason.INTERNAL_ERROR, f"{self.law.name}: {exc}"))
            return
        compute_s = time.perf_counter() - wall0
        if self.setpoint_stale():
            return
        t_ns = port.link_now_ns()
        port.send_setpoint(encoded)
        self._record_sent(st, t_apply_s, cmd.setpoint, cmd.thrust_norm)
        self.law_state = step.law_state
        self.last_diag = step.diagnostics
        self.last_thrust_norm = cmd.thrust_norm
        self.stats.compute_s.append(compute_s)
        if tracking:
            self._track_figures(st, now_s, t_ref, raw_ref, cmd)
        record = ControllerStepRecord(
            t_vehicle_s=now_s, law=self.law.name, phase=self.sup.phase.value, state=est,
            reference=ref, raw_setpoint=step.raw_setpoint, setpoint=step.setpoint,
            diagnostics=step.diagnostics, deadline_lateness_s=lateness_s,
            compute_time_s=compute_s,
        )  # fmt: skip
        self.log.controller_step(t_ns, record)
        self.log.reference_point(t_ns, ref.pos_ned_m)
        if tracking:
            err = self.stats.pos_errs[-1]
            if err > self.cfg.max_pos_err_m:
                self.feed(Abort(AbortReason.TRACKING_ERROR, f"{err:.2f} m"))

    def _track_figures(self, st: VehicleState, now_s: float, t_ref: float,
                       raw_ref: FlatOutput | None, cmd: SetpointCommand) -> None:  # fmt: skip
        """Tracking errors (estimate; truth when the emulator sends it), smoothness samples,
        the hover estimate's window."""
        ref_pos = self.ref.position_at_state(st.t_s, t_ref, raw_ref)
        self.stats.pos_errs.append(float(np.linalg.norm(st.pos_ned_m - ref_pos)))
        self.stats.send_wall_ns.append(time.monotonic_ns())
        self.stats.send_vehicle_s.append(now_s)
        sp = cmd.setpoint
        q = sp.q_ned_frd if isinstance(sp, AttitudeThrustSetpoint) else None
        self._smooth.append((st.t_s, cmd.thrust_norm, q))
        truth = self.port.tel.truth
        if truth is not None and truth.t_s > self._truth_t_s:
            self._truth_t_s = truth.t_s
            ref_truth = (ref_pos if abs(truth.t_s - st.t_s) <= TRUTH_MATCH_S
                         else self.ref.position_at_state(truth.t_s, t_ref, raw_ref))  # fmt: skip
            self.stats.truth_errs.append(float(np.linalg.norm(truth.pos_ned_m - ref_truth)))
            self.log.truth(self.port.link_now_ns(), truth, ref_truth, self.sup.phase.value)
        self._hover_sample(st, cmd.thrust_norm)

    def _hover_sample(self, st: VehicleState, thrust_norm: float) -> None:
        est = self.hover
        if est is None:
            return
        airborne = self.sup.phase is Phase.TRACK and (
            st.t_s - self.release_t_s >= HOVER_AFTER_RELEASE_S
        ) and (math.isnan(self.ground_down_m)
               or self.ground_down_m - float(st.pos_ned_m[2]) > HOVER_MIN_HEIGHT_M)  # fmt: skip
        if not airborne:
            self.hover = hover.close_window(est)
            return
        self.hover = hover.hover_sample(est, st.t_s, float(st.vel_ned_m_s[2]),
                                        cos_tilt(st.q_ned_frd), thrust_norm,
                                        self.cfg.period_s)  # fmt: skip
        if self.hover.updates != est.updates:
            self._use_hover()

    def _command(self, sp: Any, ref_yaw_rate_rad_s: float) -> SetpointCommand:
        """The setpoint in the autopilot's units: thrust through the thrust map, clamped to
        [0, 1]; torques over the vehicle's maximum, clamped to [-1, 1]."""
        tm = self.thrust_map
        assert tm is not None
        thrust = min(max(tm.norm_from_force(sp.thrust_n), 0.0), 1.0)
        torque = None
        if isinstance(sp, TorqueThrustSetpoint):
            t = np.clip(np.asarray(sp.torque_frd_nm) / self.model.max_torque_frd_nm, -1.0, 1.0)
            torque = t.tolist()
        else:
            assert isinstance(sp, AttitudeThrustSetpoint)
        return SetpointCommand(sp, thrust, torque, float(ref_yaw_rate_rad_s))

    # ------------------------------------------------------------------ logging, figures
    def log_vehicle(self, st: VehicleState | None) -> None:
        """Every new state's pose (and the truth's), in every phase: the writer thins them to
        its display rate (50 Hz) on the vehicle's grid."""
        if st is not None and st.t_s > self._pose_t_s:
            self._pose_t_s = st.t_s
            self.log.vehicle_pose(self.port.link_now_ns(), st.pos_ned_m, st.q_ned_frd)
            truth = self.port.tel.truth
            if truth is not None:
                self.log.vehicle_pose(self.port.link_now_ns(), truth.pos_ned_m, truth.q_ned_frd,
                                      truth=True)  # fmt: skip

    def link_note(self) -> str:
        plan = self.plan
        if plan is None or not plan.lowered:
            return ""
        return f"link budget: {plan.setpoint_rate_hz:.0f} Hz"

    def result_figures(self) -> dict[str, Any]:
        """The summary's figures beyond the tracking error: truth, hover, smoothness, link."""
        truth = np.asarray(self.stats.truth_errs, dtype=float)
        rows = self._smooth
        if rows and rows[0][2] is not None:
            sm = smoothness([r[0] for r in rows], [r[1] for r in rows], [r[2] for r in rows])
        else:
            sm = smoothness([r[0] for r in rows], [r[1] for r in rows], None)
        est = self.hover
        plan = self.plan
        return {
            "rms_pos_err_truth_m": float(np.sqrt(np.mean(truth**2))) if truth.size else math.nan,
            "max_pos_err_truth_m": float(truth.max()) if truth.size else math.nan,
            "truth_samples": int(truth.size),
            "hover_thrust_norm_param": math.nan if est is None else est.param_norm,
            "hover_thrust_norm_liftoff": self.liftoff_thrust_norm,
            "hover_thrust_norm_estimated": math.nan if est is None else est.hover_norm,
            "hover_thrust_updates": 0 if est is None else est.updates,
            **sm.as_dict(),
            "telemetry_rate_hz": math.nan if plan is None else plan.state_rate_hz,
            "link_budget": "" if plan is None or plan.capacity_bytes_s is None else plan.describe(),
        }
