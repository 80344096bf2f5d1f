"""The vehicle port over our own MAVLink link (`gcs fly`'s default backend, lockstep capable).

It owns the link: the telemetry tracker, the one command in flight (re-sent from the loop,
never blocking it), the setpoint encoding per autopilot, and the loop's pacing. In real time,
`--pace deadline`: an absolute deadline at the loop rate; `--pace telemetry`: the arrival of a
complete new state (PX4: an ODOMETRY; ArduPilot: a LOCAL_POSITION_NED, the second of its pair,
gcs/link/telemetry.py), the deadline then kept as the watchdog of missing telemetry. In
lockstep, either way, the vehicle's answer to the previous tick (its burst up to the
end-of-period marker, and the state of that period: see gcs/link/connection.py), so a lockstep
flight is deterministic and each setpoint already answers the state of its period.
"""

from __future__ import annotations

import time
from typing import Any, Literal

from flightdefs import mavlink_ids as ids
from flightdefs.mavlink_ids import (
    MAV_CMD_COMPONENT_ARM_DISARM,
    MAV_CMD_DO_SET_MODE,
    MAV_CMD_NAV_TAKEOFF,
)
from gcs.autopilot import (
    AutopilotFacts,
    AutopilotKind,
    Mode,
    facts_for,
    kind_from_heartbeat_autopilot,
)
from gcs.flight import checks
from gcs.flight.config import STATE_GAP_INTERVALS, FlightConfig
from gcs.flight.ports import CommandStatus, Identity, SetpointCommand
from gcs.flight.result import LinkCounts
from gcs.flightlog import FlightLogWriter
from gcs.link.budget import STATE_ODOMETRY, LinkPlan
from gcs.link.codec import (
    AttitudeTargetPacker,
    attitude_target_args,
    encode_actuator_control_target,
)
from gcs.link.commands import CommandRetry
from gcs.link.connection import LINK_READ_IDS, DeferredMessage, MavlinkLink
from gcs.link.telemetry import EstimatorView, TelemetryTracker
from gcs.link.transport import LinkError, LockstepClock
from gcs.types import AttitudeThrustSetpoint

# Default streams the flight never reads (PX4 sends them unasked). Each costs a pack on the
# vehicle and a parse, a dispatch and two log records here per message, for nothing, so a
# lockstep flight, and one over a link with a budget (a serial radio), switches them off
# (interval -1). Real time otherwise keeps the defaults.
UNUSED_STREAMS = {
    ids.MSG_ATTITUDE: "ATTITUDE",
    ids.MSG_HIGHRES_IMU: "HIGHRES_IMU",
    ids.MSG_ATTITUDE_TARGET: "ATTITUDE_TARGET",
    ids.MSG_HOME_POSITION: "HOME_POSITION",
}
# What the flight reads besides the state: the landed state, the heartbeat, the AMSL altitude
# (PX4's takeoff), and what the preflight's wait reads of the estimator (the GPS fix, the
# sensor health, the EKF origin). The link budget (gcs/link/budget.py) counts the same set.
STATUS_STREAMS = ((ids.MSG_EXTENDED_SYS_STATE, 5.0), (ids.MSG_HEARTBEAT, 1.0),
                  (ids.MSG_GLOBAL_POSITION_INT, 2.0), (ids.MSG_SYS_STATUS, 1.0),
                  (ids.MSG_GPS_RAW_INT, 1.0), (ids.MSG_GPS_GLOBAL_ORIGIN, 1.0))  # fmt: skip
HANDOFF_MAX_WALL_S = 0.05  # wall: the longest the log's batch waits outside the cycle
LOCKSTEP_STALL_MISSES = 3  # lockstep: unanswered periods in a row that make the state stale


class PymavlinkPort:
    """A `VehiclePort` (gcs/flight/ports.py) over a `MavlinkLink`."""

    backend = "pymavlink"
    resends_setpoints = False

    def __init__(self, link: MavlinkLink, config: FlightConfig, log: FlightLogWriter,
                 is_emulator: bool = False) -> None:  # fmt: skip
        self.link = link
        self.cfg = config
        self.log = log
        self.is_emulator = is_emulator
        self.period_ns = round(1e9 / config.rate_hz)
        self.facts: AutopilotFacts | None = None
        self.kind: AutopilotKind | None = None
        self.tel = TelemetryTracker(link, None)
        self.tel.on_text = self._on_statustext
        self.failsafes: list[str] = []
        self._pending: CommandRetry | None = None
        self._pending_label = ""
        self._heartbeat: Any = None
        self._hb_every = max(1, round(config.rate_hz))  # ticks between GCS heartbeats
        self._last_timesync_tick = 0
        self._waits = 0
        self._tick_deadline_ns = 0  # link clock
        self.deadline_misses = 0
        self.lockstep_waits_missed = 0
        self._misses_in_row = 0
        self._state_every = 1  # ticks per state sample (the link plan)
        # telemetry pace (real time only; lockstep ticks pace themselves)
        self.telemetry_paced = config.pace == "telemetry" and not config.lockstep
        self._states_seen = 0  # the tracker's state count at the last wake-up on a state
        self._watch_base_ns = 0  # link clock: the last wake-up the watchdog deadline counts from
        self.state_missing_ticks = 0  # wake-ups in a row without a new state (telemetry pace)
        self.setpoints_held = 0
        self._last_setpoint: Any = None  # the newest setpoint sent (held over a missing state)
        self.state_to_setpoint_ns: list[int] = []  # link clock: state dispatched -> its send
        link.observers.append(self._log_mavlink)
        # the lean wire path (issue 18): only what the flight reads is decoded on this thread,
        # the rest reaches the log as raw bytes (decoded there); the log gets one hand-over a
        # cycle (wait_tick), and one at least every HANDOFF_MAX_WALL_S while no cycle runs
        link.set_read_ids(LINK_READ_IDS)
        self._packer = AttitudeTargetPacker(link.mav)
        log.batched = True
        self._handoff_wall_s = time.monotonic()
        link.idle_hooks.append(self._handoff_if_due)
        self.lockstep_clock: LockstepClock | None = None
        if config.lockstep:
            # keep a lockstep clock the caller already gave the link (its log stamps then agree)
            clock = link.clock if isinstance(link.clock, LockstepClock) else LockstepClock()
            self.lockstep_clock = clock
            link.clock = clock
            link.tick = self._send_tick
            link.lockstep_period_ns = self.period_ns

    # ------------------------------------------------------------------ plumbing
    def _log_mavlink(self, direction: str, t_ns: int, raw: bytes, msg: Any) -> None:
        way: Literal["in", "out"] = "in" if direction == "in" else "out"
        if type(msg) is DeferredMessage:
            self.log.mavlink_built(way, t_ns, raw, msg.build, msg.args)
        else:
            self.log.mavlink(way, t_ns, raw, msg)

    def _handoff(self) -> None:
        self.log.handoff()
        self._handoff_wall_s = time.monotonic()

    def _handoff_if_due(self) -> None:
        """Outside the cycle (connect, preflight, blocking commands): a hand-over at least
        every HANDOFF_MAX_WALL_S of wall time, so a SIGKILL still loses at most ~1 s."""
        if time.monotonic() - self._handoff_wall_s >= HANDOFF_MAX_WALL_S:
            self._handoff()

    def _on_statustext(self, text: str, severity: int) -> None:
        if checks.is_failsafe_text(text):
            self.failsafes.append(text)
        self.log.event(self.link.now_ns(), checks.statustext_level(severity), f"vehicle: {text}")

    def _event(self, level: checks.EventLevel, text: str) -> None:
        self.log.event(self.link.now_ns(), level, text)

    @property
    def vehicle_clock_known(self) -> bool:
        return self.link.timesync.valid or self.tel.state is not None

    def vehicle_now_s(self) -> float:
        """Best estimate of the vehicle clock now (TIMESYNC-mapped; in lockstep our clock is
        the tick counter, so the mapping is exact up to the link's asymmetry); 0.0 before it
        is known (`vehicle_clock_known`)."""
        link = self.link
        if link.timesync.valid:
            return link.timesync.to_vehicle_ns(link.now_ns()) / 1e9
        st = self.tel.state
        if st is None:
            return 0.0
        return st.t_s + (link.now_ns() - self.tel.state_local_ns) / 1e9

    def link_now_ns(self) -> int:
        return self.link.now_ns()

    def state_age_s(self) -> float:
        return (self.link.now_ns() - self.tel.state_local_ns) / 1e9

    def uplink_delay_s(self) -> float | None:
        """Half the smallest recent TIMESYNC round trip (gcs/flight/predictor.py: why that
        suffices on an asymmetric link too). In lockstep a round trip is a whole number of
        periods, and an answer given at once is read after the next tick: one period is no
        delay (a delay under half a period each way is not seen)."""
        ts = self.link.timesync
        if not ts.valid:
            return None
        rtt_ns = ts.rtt_ns
        if self.cfg.lockstep and rtt_ns <= self.period_ns:
            return 0.0
        return rtt_ns / 2e9

    def heartbeat_age_s(self) -> float | None:
        if self.cfg.lockstep:
            return None  # the vehicle's clock (and heartbeat) only moves when we tick it
        return (self.link.now_ns() - self.link.last_heartbeat_ns) / 1e9

    @property
    def link_stalled(self) -> bool:
        return self._misses_in_row >= LOCKSTEP_STALL_MISSES

    # ------------------------------------------------------------------ connect, preflight
    def connect(self, timeout_s: float) -> tuple[AutopilotKind | None, int]:
        hb = self.link.wait_heartbeat(timeout_s)
        self._heartbeat = hb
        return kind_from_heartbeat_autopilot(int(hb.autopilot)), int(hb.autopilot)

    def bind(self, kind: AutopilotKind) -> AutopilotFacts:
        self.kind = kind
        self.facts = facts_for(kind, invert_thr_mdl_fac=self.cfg.invert_thr_mdl_fac)
        self.link.bytewise_param_ints = kind is AutopilotKind.PX4
        self.tel.facts = self.facts
        self.tel.handle(self._heartbeat)
        return self.facts

    def identify(self) -> Identity:
        assert self.kind is not None
        link = self.link
        if self.cfg.lockstep:
            # one SYSTEM_TIME per vehicle period: the end-of-burst marker every lockstep wait
            # reads up to (gcs.link.connection), which makes a lockstep flight deterministic.
            # First: until markers flow every tick waits out LOCKSTEP_BOOT_SILENCE_S, and
            # behind a radio's full queue each ACK is tens of ticks away
            link.set_message_interval(ids.MSG_SYSTEM_TIME, self.cfg.rate_hz)
        if self.cfg.link_capacity_bytes_s is not None:
            # a radio: PX4's unasked default streams alone overflow 57600 baud; off first,
            # so the preflight's own traffic gets through (start_streams sets what is needed)
            for msg_id in (*UNUSED_STREAMS, ids.MSG_ODOMETRY, ids.MSG_ATTITUDE_QUATERNION):
                self._optional_stream(msg_id, 0.0)
        version = link.request_message(ids.MSG_AUTOPILOT_VERSION, timeout_s=0.3, retries=1)
        vendor = int(version.vendor_id) if version is not None else -1
        if vendor == ids.EMULATOR_VENDOR_ID:
            self.is_emulator = True  # (it only unlocks smc4's torque commands)
        meta = {
            "kind": self.kind.value,
            "autopilot_id": str(link.autopilot_id),
            "vendor_id": str(vendor),
            "emulator": str(self.is_emulator),
            "system_id": str(link.target_system),
            "flight_sw_version": str(version.flight_sw_version) if version is not None else "",
        }
        return Identity(self.is_emulator, meta)

    def read_params(self, names: tuple[str, ...]) -> dict[str, float]:
        return self.link.read_params(names)

    def set_param(self, name: str, value: float, param_type: int) -> float:
        return self.link.set_param(name, value, param_type)

    def missing_for_takeoff(self, altitude_m: float) -> str:
        """PX4's NAV_TAKEOFF takes an AMSL altitude (NaN would mean MIS_TAKEOFF_ALT, not
        ours): it waits for the first GLOBAL_POSITION_INT."""
        if self.kind is AutopilotKind.PX4 and self.tel.amsl_m is None:
            return "no global position from vehicle (the AMSL altitude of the takeoff)"
        return ""

    def estimator_view(self) -> EstimatorView:
        return self.tel.status.estimator_view()

    def send_ekf_origin(self, lat_deg: float, lon_deg: float, alt_m: float) -> None:
        link = self.link
        link.send(link.mav.set_gps_global_origin_encode(
            link.target_system, round(lat_deg * 1e7), round(lon_deg * 1e7), round(alt_m * 1e3),
            0,
        ))  # fmt: skip

    def start_streams(self, plan: LinkPlan) -> None:
        """The state as the link plan says (ODOMETRY, else LOCAL_POSITION_NED +
        ATTITUDE_QUATERNION), the emulator's truth, status streams, and the TIMESYNC clock
        mapping."""
        link, rate = self.link, plan.state_rate_hz
        self._state_every = plan.state_every
        odo = None
        if plan.state_messages == STATE_ODOMETRY:
            odo = link.set_message_interval(ids.MSG_ODOMETRY, rate)
        if odo is None or not odo.accepted:
            link.set_message_interval(ids.MSG_LOCAL_POSITION_NED, rate)
            link.set_message_interval(ids.MSG_ATTITUDE_QUATERNION, rate)
            if odo is None and self.kind is AutopilotKind.PX4:
                link.set_message_interval(ids.MSG_ODOMETRY, 0.0)  # PX4 streams it unasked
            # the pair from now on: an ODOMETRY read before its stream was switched off (its
            # ACK came after the last one: one FIFO radio queue) must not keep the tracker on it
            self.tel.source = ""
        if self.cfg.lockstep or plan.capacity_bytes_s is not None:
            for msg_id in UNUSED_STREAMS:
                link.set_message_interval(msg_id, 0.0)  # interval -1: off
        for msg_id, hz in STATUS_STREAMS:
            self._optional_stream(msg_id, hz)
        if self.is_emulator and plan.truth_rate_hz > 0.0:
            self._optional_stream(ids.MSG_DEBUG_FLOAT_ARRAY, plan.truth_rate_hz)
        if not link.sync_clock(exchanges=3 if self.cfg.lockstep else 5, timeout_s=0.3):
            self._event("warning", "no TIMESYNC answer: latency taken from telemetry stamps")

    def _optional_stream(self, msg_id: int, rate_hz: float) -> None:
        """A stream the flight reads if the vehicle has it (a refusal is only logged)."""
        try:
            res = self.link.set_message_interval(msg_id, rate_hz)
        except LinkError as exc:
            self._event("warning", f"stream {msg_id} at {rate_hz:g} Hz: {exc}")
            return
        if not res.accepted:
            self._event("info", f"stream {msg_id} at {rate_hz:g} Hz: {res.name}")

    # ------------------------------------------------------------------ the loop
    def wait_tick(self) -> float:
        """Real time: sleep to the next absolute deadline, reading the link meanwhile.
        Lockstep: read the vehicle's answer to the previous tick. Then service the command."""
        first = self._waits == 0
        self._waits += 1
        self._handoff()  # the last cycle's log items, before this one waits for the vehicle
        if self.cfg.lockstep:
            # the tick's burst up to its end marker, and the state of that period (the newest
            # state stamped no earlier than the marker), whatever their order; over a radio
            # the marker alone: the state waits in the vehicle's radio queue and comes ticks
            # later (its age is the radio's latency), while the marker jumps the queue
            # (sitl_plant/link_impairment.py), so waiting for the state would stall the clock
            radio = self.cfg.link_capacity_bytes_s is not None
            msgs, answered = self.link.settle(None if first or radio else self._state_caught_up)
            if answered:
                self._misses_in_row = 0
            else:
                self.lockstep_waits_missed += 1
                self._misses_in_row += 1
            self._service(msgs)
            return 0.0
        if self.telemetry_paced:
            lateness_s, msgs = self._wait_state(first)
        else:
            lateness_s, msgs = self._wait_deadline(first)
        self._service(msgs)
        return lateness_s

    def _wait_state(self, first: bool) -> tuple[float, list[Any]]:
        """Telemetry pace: read until a complete new state has arrived (the tracker's state
        count moved; then whatever else is already queued, so the step runs on the newest), or
        until the watchdog deadline: STATE_GAP_INTERVALS state intervals after the last
        wake-up on a state, then one period per wake-up while none comes (the deadline loop).
        Returns (lateness past the watchdog deadline, 0 on a state; messages read)."""
        link, tel = self.link, self.tel
        if first:
            self._watch_base_ns = link.now_ns()
        if self.state_missing_ticks == 0:
            gap_ns = round(STATE_GAP_INTERVALS * self.period_ns * self._state_every)
        else:
            gap_ns = self.period_ns
        deadline_ns = self._watch_base_ns + gap_ns
        seen = self._states_seen
        msgs: list[Any] = []
        while tel.updates == seen:
            remaining_ns = deadline_ns - link.now_ns()
            if remaining_ns <= 0:
                break
            msgs.extend(link.poll(remaining_ns / 1e9))
        msgs.extend(self._drain())
        now_ns = link.now_ns()
        if tel.updates != seen:
            self._states_seen = tel.updates
            self.state_missing_ticks = 0
            self._watch_base_ns = now_ns
            return 0.0, msgs
        self.state_missing_ticks += 1
        lateness_ns = now_ns - deadline_ns
        if lateness_ns > self.period_ns:
            self.deadline_misses += 1
            deadline_ns += (lateness_ns // self.period_ns) * self.period_ns  # skip, no burst
        self._watch_base_ns = deadline_ns
        return lateness_ns / 1e9, msgs

    def hold_setpoint(self) -> bool:
        """Telemetry pace, the first wake-up without a new state: send the newest setpoint
        again (the vehicle flies it anyway; the stream stays alive). False: nothing to hold."""
        if self._last_setpoint is None:
            return False
        self._send_encoded(self._last_setpoint)
        self.setpoints_held += 1
        return True

    def _wait_deadline(self, first: bool) -> tuple[float, list[Any]]:
        link = self.link
        if first:
            self._tick_deadline_ns = link.now_ns()
        self._tick_deadline_ns += self.period_ns
        msgs: list[Any] = []
        while True:
            remaining_ns = self._tick_deadline_ns - link.now_ns()
            if remaining_ns <= 0:
                break
            msgs.extend(link.poll(remaining_ns / 1e9))
        lateness_ns = link.now_ns() - self._tick_deadline_ns
        if lateness_ns > self.period_ns:
            self.deadline_misses += 1
            missed = lateness_ns // self.period_ns
            self._tick_deadline_ns += missed * self.period_ns  # skip, do not burst
        msgs.extend(self._drain())
        return lateness_ns / 1e9, msgs

    def _drain(self) -> list[Any]:
        """Everything already queued, without waiting. It stops on a read that found no
        datagram, not on one that handed out no message: with read ids set, a datagram of ids
        nobody reads (PX4 sends one message a datagram, its ATTITUDE and HIGHRES_IMU streams
        among them) gives none, and a newer state may be queued behind it."""
        link = self.link
        out: list[Any] = []
        while True:
            datagrams_before = link.datagrams_read
            got = link.poll(0.0)
            if not got and link.datagrams_read == datagrams_before:
                return out
            out.extend(got)

    def _state_caught_up(self) -> bool:
        """The newest state is of the marker's period (or, with a state every N ticks, of one
        of the last N periods); with no state yet there is nothing to wait for (ArduCopter
        sends none before its EKF has an origin)."""
        st = self.tel.state  # (its stamp back in integer us: float seconds would round)
        if st is None:
            return True
        slack_us = (self._state_every - 1) * self.period_ns // 1000
        return round(st.t_s * 1e6) >= self.link.marker_vehicle_us - slack_us

    def before_setpoint(self, tick: int) -> None:
        if tick % self._hb_every == 0:
            self.link.send_heartbeat()

    def encode_setpoint(self, cmd: SetpointCommand) -> Any:
        """The validated setpoint: SET_ATTITUDE_TARGET as its arguments (packed at send time
        into the preallocated frame, `send_setpoint`), SET_ACTUATOR_CONTROL_TARGET as a
        message."""
        link = self.link
        sp = cmd.setpoint
        t_ms = int(self.vehicle_now_s() * 1000)
        if isinstance(sp, AttitudeThrustSetpoint):
            if self.kind is AutopilotKind.PX4:
                # PX4 takes body_yaw_rate (with an attitude) as a WORLD-z yaw rate
                # (rate_sp += q^-1 * e_z * yawspeed) and ignores roll/pitch rates: send the
                # reference's psi', not the body omega_z
                rates = [0.0, 0.0, cmd.ref_yaw_rate_rad_s]
                return attitude_target_args(
                    link.target_system, link.target_component, t_ms,
                    sp.q_ned_frd, rates, cmd.thrust_norm, yaw_rate_only=True,
                )  # fmt: skip
            # ArduPilot: attitude + all three body rates as feed-forward
            return attitude_target_args(
                link.target_system, link.target_component, t_ms,
                sp.q_ned_frd, sp.omega_ff_frd_rad_s, cmd.thrust_norm,
            )  # fmt: skip
        assert cmd.torque_norm is not None
        return encode_actuator_control_target(
            link.mav,
            link.target_system,
            link.target_component,
            int(self.vehicle_now_s() * 1e6),
            [*cmd.torque_norm, cmd.thrust_norm],
        )

    def _send_encoded(self, encoded: Any) -> None:
        link = self.link
        if type(encoded) is tuple:  # attitude_target_args: the preallocated frame
            packer = self._packer
            raw = packer.pack(link.mav, encoded)
            link.send_frame(raw, "SET_ATTITUDE_TARGET", DeferredMessage(packer.cls, encoded))
        else:
            link.send(encoded)

    def send_setpoint(self, encoded: Any) -> None:
        link = self.link
        self._send_encoded(encoded)
        self._last_setpoint = encoded
        if not self.cfg.lockstep:
            self.state_to_setpoint_ns.append(link.now_ns() - self.tel.state_local_ns)
        self._advanced()

    def stop_stream(self) -> None:
        pass  # single-threaded: nothing is sent while the loop hangs (gcs/flight/watchdog.py)

    def idle_tick(self) -> None:
        if self.cfg.lockstep:
            self._send_tick()

    def after_setpoint(self, tick: int) -> None:
        if tick - self._last_timesync_tick >= self._hb_every:
            self._last_timesync_tick = tick
            self.link.request_timesync()

    def _send_tick(self) -> None:
        """Lockstep: advance the vehicle one period without a setpoint (SYSTEM_TIME)."""
        self.link.send(self.link.mav.system_time_encode(int(time.time() * 1e6), 0))
        self._advanced()

    def _advanced(self) -> None:
        if self.lockstep_clock is not None:
            self.lockstep_clock.advance(self.period_ns)

    # ------------------------------------------------------------------ commands
    def _start(self, label: str, command: int, params: list[float]) -> None:
        self._pending = CommandRetry(command, params)
        self._pending_label = label
        self._pending.send(self.link)

    def _service(self, msgs: list[Any]) -> None:
        if self._pending is not None:
            self._pending.service(self.link, msgs)

    @property
    def command(self) -> CommandStatus | None:
        cmd = self._pending
        if cmd is None:
            return None
        res = cmd.result
        if res is None:
            return CommandStatus(self._pending_label)
        return CommandStatus(self._pending_label, res.name, res.accepted, not res.answered)

    def arm(self) -> None:
        assert self.facts is not None
        if self.kind is AutopilotKind.ARDUPILOT:
            # GUIDED before arming (blocking: nothing else is going on yet)
            result = self.link.command_long(
                MAV_CMD_DO_SET_MODE, self.facts.mode_request(Mode.OFFBOARD).params()
            )
            if not result.accepted:
                self._event("warning", f"mode {Mode.OFFBOARD.value} refused: {result.name}")
        self._start("arm", MAV_CMD_COMPONENT_ARM_DISARM, [1.0])

    def takeoff(self, altitude_m: float) -> None:
        assert self.facts is not None
        params = self.facts.takeoff_params(altitude_m, self.tel.amsl_m)
        self._start("takeoff", MAV_CMD_NAV_TAKEOFF, params)

    def request_mode(self, mode: Mode) -> None:
        assert self.facts is not None
        self._start(f"mode {mode.value}", MAV_CMD_DO_SET_MODE,
                    self.facts.mode_request(mode).params())  # fmt: skip

    def disarm(self) -> None:
        self._start("disarm", MAV_CMD_COMPONENT_ARM_DISARM, [0.0, 0.0])

    # ------------------------------------------------------------------ the end
    def handover_read(self) -> None:
        if self.cfg.lockstep:
            self._send_tick()
            msgs, _ = self.link.settle()
        else:
            msgs = self.link.poll(self.cfg.period_s)
        self._service(msgs)

    def handover_keepalive(self, n: int) -> None:
        if n % self._hb_every == 0:
            self.link.send_heartbeat()

    def counts(self) -> LinkCounts:
        link = self.link
        seqs = link.seq_account
        return LinkCounts(link.received, link.sent, link.lost, self.failsafes,
                          self.tel.statustexts, self.deadline_misses,
                          self.lockstep_waits_missed, seqs.reordered,
                          seqs.duplicated)  # fmt: skip

    def result_extra(self) -> dict[str, Any]:
        """The state's source; in real time also the pace, the setpoints held over a missing
        state and the state-to-setpoint latency (link clock: the state's dispatch -> its
        setpoint's send; in lockstep the loop is paced by ticks and that clock stands still)."""
        extra: dict[str, Any] = {"state_source": self.tel.source}
        if not self.cfg.lockstep:
            lat_ms = [ns / 1e6 for ns in self.state_to_setpoint_ns]
            extra.update({
                "pace": self.cfg.pace,
                "setpoints_held": self.setpoints_held,
                "state_to_setpoint_p50_ms": round(checks.percentile_or_nan(lat_ms, 50.0), 4),
                "state_to_setpoint_p99_ms": round(checks.percentile_or_nan(lat_ms, 99.0), 4),
            })  # fmt: skip
        return extra
