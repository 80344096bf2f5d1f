"""`gcs fly --backend mavsdk`: the same flight through the `mavsdk` package (PX4 only).

MAVSDK owns the protocol here (Action, Telemetry, Offboard, Param plugins, sync API); we own the
socket through a `raw://` connection, so every byte in and out still reaches the flight log.

Limits of this path, by MAVSDK's design (documented in docs/guide_px4_sitl.md):
- the Offboard attitude setpoint is Euler angles in degrees + normalised thrust: no body-rate
  feed-forward (smc2's omega_ff is dropped) and a conversion through Euler angles;
- MAVSDK re-sends the last setpoint at 20 Hz from its own thread, so a stalled loop is hidden
  from PX4's offboard-loss failsafe (we still stop on stale telemetry ourselves);
- no TIMESYNC mapping is exposed: the trajectory is timed by ODOMETRY's vehicle timestamps and
  latency is taken from the age of the newest sample;
- torque-level laws (smc4) are not offered (MAVSDK's actuator-control offboard is not ours).
"""

from __future__ import annotations

import argparse
import contextlib
import math
import threading
import time
from dataclasses import replace
from typing import Any

import numpy as np

from gcs.autopilot import Px4Facts
from gcs.errors import UserError
from gcs.flight import (
    EXIT_ABORTED,
    EXIT_OK,
    EXIT_REFUSED,
    FlightResult,
    extrapolate,
    shift_reference,
)
from gcs.flightlog import ControllerStepRecord, FlightLogWriter
from gcs.link import LinkError, PymavlinkTransport
from gcs.link.codec import validate_attitude_target
from gcs.types import AttitudeThrustSetpoint, VehicleState
from trajectories.rotations import euler_from_quat

PRESTREAM_S = 1.2


def mavsdk_url_ok(url: str) -> str:
    """The pymavlink URL for our own socket (MAVSDK gets the bytes over raw://)."""
    if url.split(":", 1)[0] not in ("udpin", "udpout", "tcp", "udp"):
        raise UserError(f"--backend mavsdk: {url!r}: use a udpin:, udpout: or tcp: URL")
    return url


class _Bridge:
    """Moves bytes between our transport and MAVSDK's raw connection, logging both ways."""

    def __init__(self, transport: PymavlinkTransport, log: FlightLogWriter) -> None:
        from pymavlink.dialects.v20 import ardupilotmega as mavlink2

        self.transport = transport
        self.log = log
        self._in = mavlink2.MAVLink(None)
        self._in.robust_parsing = True
        self._out = mavlink2.MAVLink(None)
        self._out.robust_parsing = True
        self._stop = threading.Event()
        self.mavsdk: Any = None
        self.received = 0
        self.sent = 0
        self._thread = threading.Thread(target=self._read, name="mavsdk-bridge", daemon=True)

    def start(self, mavsdk: Any) -> None:
        self.mavsdk = mavsdk
        mavsdk.subscribe_raw_bytes_to_be_sent(self._write)
        self._thread.start()

    def _write(self, data: bytes) -> None:
        data = bytes(data)
        try:
            self.transport.write(data)
        except LinkError:
            return
        t = time.monotonic_ns()
        for msg in self._out.parse_buffer(data) or []:
            if msg.get_type() != "BAD_DATA":
                self.sent += 1
                self.log.mavlink("out", t, bytes(msg.get_msgbuf()), msg)

    def _read(self) -> None:
        while not self._stop.is_set():
            try:
                data = self.transport.read(0.02)
            except LinkError:
                return
            if not data:
                continue
            self.mavsdk.pass_received_raw_bytes(data)
            t = time.monotonic_ns()
            for msg in self._in.parse_buffer(data) or []:
                if msg.get_type() != "BAD_DATA":
                    self.received += 1
                    self.log.mavlink("in", t, bytes(msg.get_msgbuf()), msg)

    def stop(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(1.0)


def fly_mavsdk(
    url: str, law: Any, mission: Any, args: argparse.Namespace, log: FlightLogWriter
) -> FlightResult:
    """Fly `mission` with `law` through MAVSDK; returns the same summary as the pymavlink path."""
    if law.output_kind != "attitude":
        raise UserError(f"--backend mavsdk flies attitude laws only; {law.name} sends torques")
    if args.autopilot == "ardupilot":
        raise UserError("--backend mavsdk supports PX4 only (its offboard plugin is PX4's)")
    from mavsdk import ComponentType, Configuration, Mavsdk, log_subscribe
    from mavsdk.plugins.action import Action
    from mavsdk.plugins.offboard import Attitude, Offboard
    from mavsdk.plugins.param import Param
    from mavsdk.plugins.telemetry import FlightMode, Telemetry

    def mavsdk_log(level: Any, message: str, file: Any, line: int) -> bool:
        if int(level) >= 2:  # warnings and errors go to the flight log, the rest is dropped
            log.event(time.monotonic_ns(), "warning", f"mavsdk: {message}")
        return True  # suppress MAVSDK's own console output

    log_subscribe(mavsdk_log)
    transport = PymavlinkTransport(mavsdk_url_ok(url))
    bridge = _Bridge(transport, log)
    sdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    started = time.monotonic()
    phases: list[dict[str, Any]] = []

    def phase(name: str) -> None:
        phases.append({"phase": name, "t_wall_s": round(time.monotonic() - started, 3)})
        log.phase(time.monotonic_ns(), name)

    try:
        sdk.add_any_connection("raw://")
        bridge.start(sdk)
        # udpout peers learn our address from the first packet: MAVSDK's own heartbeat does it
        phase("connect")
        system = sdk.first_autopilot(args.connect_timeout)
        if system is None:
            raise LinkError(f"no vehicle heartbeat within {args.connect_timeout:g} s")
        telemetry, action, offboard = Telemetry(system), Action(system), Offboard(system)
        params: dict[str, float] = {}
        pp = Param(system)
        for name in ("MPC_THR_HOVER", "THR_MDL_FAC", "COM_OF_LOSS_T"):
            try:
                params[name] = float(pp.get_param_float(name))
            except Exception as exc:  # MAVSDK raises ParamError
                log.event(time.monotonic_ns(), "warning", f"param {name}: {exc}")
        log.metadata("autopilot", {"kind": "px4", "backend": "mavsdk"})
        log.metadata("autopilot_params", {k: repr(v) for k, v in params.items()})
        # PX4's mixer inverts THR_MDL_FAC itself: linear around MPC_THR_HOVER unless asked;
        # an unreadable MPC_THR_HOVER without --hover-thrust is refused (no guessed hover)
        facts = Px4Facts(invert_thr_mdl_fac=args.invert_thr_mdl_fac)
        thrust_map = facts.thrust_map(
            params, mission.vehicle_model.hover_thrust_n, getattr(args, "hover_thrust", None)
        )
        latest: dict[str, Any] = {}
        lock = threading.Lock()

        def on_odometry(odo: Any, _ud: Any = None) -> None:
            with lock:
                latest["odo"] = odo
                latest["t_local"] = time.monotonic()

        def on_mode(mode: Any, _ud: Any = None) -> None:
            latest["mode"] = mode

        def on_armed(armed: Any, _ud: Any = None) -> None:
            latest["armed"] = bool(armed)

        telemetry.set_rate_odometry(args.rate)
        telemetry.subscribe_odometry(on_odometry)
        telemetry.subscribe_flight_mode(on_mode)
        telemetry.subscribe_armed(on_armed)

        def state() -> tuple[VehicleState | None, float]:
            with lock:
                odo, t_local = latest.get("odo"), latest.get("t_local", 0.0)
            if odo is None:
                return None, math.inf
            q = np.array([odo.q.w, odo.q.x, odo.q.y, odo.q.z], dtype=float)
            v_frd = np.array(
                [odo.velocity_body.x_m_s, odo.velocity_body.y_m_s, odo.velocity_body.z_m_s]
            )
            from trajectories.rotations import quat_rotate

            st = VehicleState(
                t_s=odo.time_usec * 1e-6,
                pos_ned_m=np.array(
                    [odo.position_body.x_m, odo.position_body.y_m, odo.position_body.z_m]
                ),
                vel_ned_m_s=quat_rotate(q, v_frd),
                q_ned_frd=q / np.linalg.norm(q),
                omega_frd_rad_s=np.array(
                    [
                        odo.angular_velocity_body.roll_rad_s,
                        odo.angular_velocity_body.pitch_rad_s,
                        odo.angular_velocity_body.yaw_rad_s,
                    ]
                ),
            )
            return st, time.monotonic() - t_local

        deadline = time.monotonic() + 10.0
        while state()[0] is None:
            if time.monotonic() > deadline:
                raise LinkError("no ODOMETRY from the vehicle within 10 s")
            time.sleep(0.02)
        phase("arm")
        try:
            action.arm()
        except Exception as exc:
            return _result(
                False,
                EXIT_REFUSED,
                "arming refused",
                str(exc),
                law,
                phases,
                [],
                [],
                started,
                bridge,
            )
        if mission.takeoff_altitude_m > 0:
            phase("takeoff")
            action.set_takeoff_altitude(mission.takeoff_altitude_m)
            action.takeoff()
            time.sleep(1.0)
            t_end = time.monotonic() + 30
            while time.monotonic() < t_end:
                st0, _ = state()
                if st0 is not None and -st0.pos_ned_m[2] >= mission.takeoff_altitude_m - 0.1:
                    break
                time.sleep(0.05)
        st0, _ = state()
        assert st0 is not None
        traj = mission.trajectory
        start = traj.sample(traj.t0_s)
        origin = st0.pos_ned_m - start.pos_ned_m if mission.origin == "takeoff" else np.zeros(3)
        hold_ref = shift_reference(start, origin, 0.0, 0.0)
        law_state = law.initial_state()
        period = 1.0 / args.rate
        errs: list[float] = []
        sends: list[float] = []
        reason, detail = "", ""
        track_t0: float | None = None
        phase("prestream")
        t_next = time.monotonic()
        t_phase = time.monotonic()
        offboard_started = False
        seen_offboard = False  # the mode comes with the 1 Hz heartbeat: wait to see it once
        while True:
            t_next += period
            delay = t_next - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            st, age = state()
            assert st is not None
            if age > args.stale_after:
                reason, detail = "telemetry stale", f"{age:.2f} s"
                break
            now_s = st.t_s + age
            est = replace(extrapolate(st, now_s), t_s=now_s)
            if track_t0 is None:
                ref = replace(hold_ref, t_s=now_s)
            else:
                t = traj.t0_s + min(now_s - track_t0, traj.duration_s)
                ref = shift_reference(traj.sample(t), origin, 0.0, now_s)
            c0 = time.perf_counter()
            step = law.step(law_state, est, ref)
            law_state = step.law_state
            sp = step.setpoint
            assert isinstance(sp, AttitudeThrustSetpoint)
            thrust = min(max(thrust_map.norm_from_force(sp.thrust_n), 0.0), 1.0)
            validate_attitude_target(sp.q_ned_frd, None, thrust)
            roll, pitch, yaw = (math.degrees(a) for a in euler_from_quat(sp.q_ned_frd))
            offboard.set_attitude(Attitude(roll, pitch, yaw, thrust))
            compute = time.perf_counter() - c0
            t_ns = time.monotonic_ns()
            log.controller_step(
                t_ns,
                ControllerStepRecord(
                    now_s,
                    law.name,
                    phases[-1]["phase"],
                    est,
                    ref,
                    step.raw_setpoint,
                    sp,
                    step.diagnostics,
                    0.0,
                    compute,
                ),
            )
            log.vehicle_pose(t_ns, st.pos_ned_m, st.q_ned_frd)
            if not offboard_started and time.monotonic() - t_phase >= PRESTREAM_S:
                phase("offboard")
                try:
                    offboard.start()
                except Exception as exc:
                    return _result(
                        False,
                        EXIT_REFUSED,
                        "offboard mode rejected",
                        str(exc),
                        law,
                        phases,
                        [],
                        [],
                        started,
                        bridge,
                    )
                offboard_started = True
                track_t0 = now_s
                phase("track")
            if track_t0 is not None:
                in_offboard = int(latest.get("mode", 0)) == int(FlightMode.OFFBOARD)
                seen_offboard = seen_offboard or in_offboard
                if seen_offboard and not in_offboard:
                    reason, detail = "mode changed by pilot", str(latest.get("mode"))
                    break
                t_m = traj.t0_s + min(max(st.t_s - track_t0, 0.0), traj.duration_s)
                err = float(np.linalg.norm(st.pos_ned_m - (traj.sample(t_m).pos_ned_m + origin)))
                errs.append(err)
                sends.append(time.monotonic())
                if err > args.max_error:
                    reason, detail = "tracking error above bound", f"{err:.2f} m"
                    break
                if now_s - track_t0 >= traj.duration_s + 0.5:
                    break
        if reason == "mode changed by pilot":
            pass  # never fight the pilot: MAVSDK stops re-sending once offboard is left
        else:
            phase("hold")
            offboard.stop()  # MAVSDK: stop re-sending and switch PX4 to HOLD
        if reason:
            phase("aborted")
            return _result(
                False, EXIT_ABORTED, reason, detail, law, phases, errs, sends, started, bridge
            )
        time.sleep(1.0)
        phase("land")
        action.land()
        t_end = time.monotonic() + 60
        while latest.get("armed", True) and time.monotonic() < t_end:
            time.sleep(0.05)
        phase("done")
        return _result(True, EXIT_OK, "", "", law, phases, errs, sends, started, bridge)
    finally:
        bridge.stop()
        transport.close()
        with contextlib.suppress(Exception):  # teardown best effort
            sdk.destroy()


def _result(
    completed: bool,
    code: int,
    reason: str,
    detail: str,
    law: Any,
    phases: list[dict[str, Any]],
    errs: list[float],
    sends: list[float],
    started: float,
    bridge: _Bridge,
) -> FlightResult:
    e = np.asarray(errs, dtype=float)
    s = np.asarray(sends, dtype=float)
    period_ms = np.diff(s) * 1e3
    rate = (len(s) - 1) / float(s[-1] - s[0]) if len(s) > 1 and s[-1] > s[0] else math.nan
    jitter = np.abs(period_ms - (1e3 / rate if math.isfinite(rate) else 0.0))

    def p(q: float) -> float:
        return float(np.percentile(jitter, q)) if jitter.size else math.nan

    return FlightResult(
        completed=completed,
        exit_code=code,
        abort_reason=reason,
        abort_detail=detail,
        autopilot="px4",
        law=law.name,
        phases=phases,
        rms_pos_err_m=float(np.sqrt(np.mean(e**2))) if e.size else math.nan,
        max_pos_err_m=float(e.max()) if e.size else math.nan,
        setpoint_rate_hz=rate,
        wall_setpoint_rate_hz=rate,
        send_jitter_p50_ms=p(50),
        send_jitter_p99_ms=p(99),
        deadline_misses=0,
        compute_time_p99_ms=math.nan,
        latency_ms=math.nan,
        track_steps=len(errs),
        messages_in=bridge.received,
        messages_out=bridge.sent,
        messages_lost=0,
        failsafes=[],
        statustexts=[],
        log="",
        lockstep=False,
        wall_time_s=time.monotonic() - started,
        extra={"backend": "mavsdk"},
    )
