"""The flight core's health checks (a mixin of `FlightCore`, gcs/flight/core.py): a silent
link (comm lost), a stale state, the geofence, the loop delay and a hung loop (the watchdog),
each an abort.

Clocks: the silence is measured on the link clock (`port.link_now_ns`: the tick at which the
port's received count last moved); the state age is the larger of the port's receive age (link
clock) and the state's own stamp against the vehicle clock (`port.vehicle_now_s`, TIMESYNC); the
delay bound is held on the vehicle clock.
"""

from __future__ import annotations

import time
from typing import TYPE_CHECKING, Any

from gcs.flight import checks
from gcs.flight.config import DELAY_BOUND_HOLD_S
from gcs.flight.supervisor import Abort, AbortReason, Phase
from gcs.flight.watchdog import LoopWatchdog

if TYPE_CHECKING:
    from gcs.autopilot import AutopilotFacts
    from gcs.flight.config import FlightConfig
    from gcs.flight.ports import VehiclePort
    from gcs.flight.supervisor import Event, SupervisorState
    from gcs.flightlog import FlightLogWriter
    from gcs.types import VehicleState

SILENT_FRACTION = 0.8  # of --stale-after: a stale state with a link this silent is comm lost


class LinkHealthMixin:
    """See the module docstring."""

    port: VehiclePort
    cfg: FlightConfig
    sup: SupervisorState
    fence_centre_ned_m: Any
    loop_delay_s: float  # the newest control step's (ControlMixin)
    log: FlightLogWriter
    watchdog: LoopWatchdog | None
    facts: AutopilotFacts | None
    params: dict[str, float]

    def feed(self, event: Event) -> None: ...

    def init_health(self) -> None:
        self._delay_over_since_s: float | None = None  # vehicle clock
        self._rx_count = -1  # the port's received count at `_rx_link_ns` (link clock)
        self._rx_link_ns = self.port.link_now_ns()

    def init_watchdog(self) -> None:
        """The loop watchdog's thread (wall clock) where something re-sends setpoints without
        the loop (MAVSDK); none in lockstep, where the vehicle waits for a hung loop, nor where
        a hung loop sends nothing (pymavlink: there `setpoint_stale` is the whole check, and a
        host stall the loop recovers from is flown through). gcs/flight/watchdog.py."""
        cfg = self.cfg
        armed = self.port.resends_setpoints and not cfg.lockstep
        self.watchdog = LoopWatchdog(cfg.loop_watchdog_s, self._on_hung) if armed else None
        self.tick_wall_s = time.monotonic()  # when the loop last read the link (wall clock)
        self.stale_setpoints_dropped = 0

    def stalled(self) -> bool:
        """After `wait_tick` (the link was just read): the loop had stopped for longer than the
        watchdog's timeout while streaming (wall clock). Meanwhile the vehicle flew the last
        setpoint blind (PX4 and ArduPilot keep it until COM_OF_LOSS_T / GUID_TIMEOUT; MAVSDK
        re-sent it), so the flight is over: abort, True. Never in lockstep."""
        now = time.monotonic()
        gap_s, self.tick_wall_s = now - self.tick_wall_s, now
        if self.cfg.lockstep or not self.sup.streaming or gap_s <= self.cfg.loop_watchdog_s:
            return False
        limit_s = None if self.facts is None else self.facts.offboard_timeout_s(self.params)
        failsafe = "" if limit_s is None else (
            f"; the autopilot's own failsafe acts after {limit_s:g} s without setpoints"
        )  # fmt: skip
        self.feed(Abort(AbortReason.LOOP_HUNG, (
            f"no control step for {gap_s:.2f} s (wall clock; watchdog "
            f"{self.cfg.loop_watchdog_s:g} s), the vehicle flew the last setpoint meanwhile"
            f"{failsafe}; nothing computed before the stall is sent"
        )))  # fmt: skip
        return True

    def setpoint_stale(self) -> bool:
        """Just before a send: the watchdog tripped (abort: `loop_hung`), or, without it, the
        state this setpoint was computed on was read more than the watchdog's timeout ago
        (wall: the loop stalled inside the step). A stale setpoint is dropped, never sent."""
        if self.loop_hung():
            return True
        if self.cfg.lockstep:
            return False
        age_s = time.monotonic() - self.tick_wall_s
        if age_s <= self.cfg.loop_watchdog_s:
            return False
        self.stale_setpoints_dropped += 1
        text = f"setpoint computed on a state read {age_s:.2f} s ago (wall) dropped, not sent"
        self.log.event(self.port.link_now_ns(), "warning", text)
        return True

    def _on_hung(self, silent_s: float) -> None:
        """The watchdog's thread: the loop has not run for `silent_s` (wall) while streaming."""
        self.port.stop_stream()
        text = f"watchdog: control loop silent for {silent_s:.2f} s: stream stopped"
        self.log.event(self.port.link_now_ns(), "error", text)

    def loop_hung(self) -> bool:
        """The watchdog tripped: abort (once) instead of sending what was computed before the
        hang. True when it did."""
        wd = self.watchdog
        if wd is None or wd.tripped_after_s is None:
            return False
        if not self.sup.terminal:
            self.feed(Abort(AbortReason.LOOP_HUNG, (
                f"no control step for {wd.tripped_after_s:.2f} s (watchdog "
                f"{wd.timeout_wall_s:g} s, wall clock): the stream was stopped; nothing "
                "computed before the hang is sent"
            )))  # fmt: skip
        return True

    def link_abort(self, phase: Phase, st: VehicleState | None) -> Abort | None:
        """The first of: no heartbeat, a stale state (comm lost when the link is silent), the
        geofence, the loop delay above its bound (while streaming)."""
        port = self.port
        silent_s = self._silent_s()
        hb_age = port.heartbeat_age_s()
        if hb_age is not None and hb_age > self.cfg.heartbeat_timeout_s and (
            phase is not Phase.CONNECT
        ):  # fmt: skip
            what = f"no heartbeat for {hb_age:.1f} s"
            if silent_s >= hb_age * SILENT_FRACTION:
                return checks.comm_lost_abort(silent_s, what)
            return Abort(AbortReason.STALE_TELEMETRY, what)
        if st is None or phase not in checks.WATCHED_PHASES:
            return None
        age = max(port.state_age_s(), self._stamp_age_s(st))
        fence, centre = self.cfg.geofence, self.fence_centre_ned_m
        breach = None if fence is None or centre is None else (
            lambda: fence.breached(st.pos_ned_m, centre)
        )  # fmt: skip
        stale = age > self.cfg.stale_after_s or port.link_stalled
        # nothing for most of the stale window (the silence is seen once per tick, the
        # state's age to the message): the link is gone, not only the state stream
        silent_after_s = 0.0 if port.link_stalled else SILENT_FRACTION * self.cfg.stale_after_s
        abort = checks.state_abort(phase, age, stale, breach, silent_s, silent_after_s)
        if abort is None and self.sup.streaming:
            abort = self._delay_abort()
        return abort

    def _stamp_age_s(self, st: VehicleState) -> float:
        """How old the state is by its own stamp: the vehicle clock now (TIMESYNC-mapped) minus
        the state's vehicle time; 0 while the vehicle clock is unknown. A state can arrive
        promptly and still be old: a vehicle (or emulator) whose estimator output lags its
        clock sends fresh datagrams with old stamps, and the port's receive age alone took
        those for fresh (issue 14: beside 4 busy processes the gcs flew on states 2.4 s old
        until the tracking error stopped it). Where the port has no clock of its own (no
        TIMESYNC, MAVSDK) its vehicle clock is the newest stamp plus its receive age, so
        this adds nothing there."""
        port = self.port
        if not port.vehicle_clock_known:
            return 0.0
        return max(port.vehicle_now_s() - st.t_s, 0.0)

    def _delay_abort(self) -> Abort | None:
        """The link's own delay above --max-delay for DELAY_BOUND_HOLD_S of vehicle time: hand
        over, saying the delay. The delay is the round trip, twice the port's uplink estimate
        (TIMESYNC: the smallest of the recent exchanges, so neither jitter nor a host that
        stalls the loop moves it; a stalled loop is the stale-state check's). Not measured
        (MAVSDK): no bound."""
        up_s = self.port.uplink_delay_s()
        if up_s is None:
            return None
        rtt_s = 2.0 * up_s
        now_s = self.port.vehicle_now_s()
        bound_s = self.cfg.max_loop_delay_s
        over = checks.delay_over_bound(rtt_s, bound_s, now_s, self._delay_over_since_s)
        self._delay_over_since_s = over
        if over is None or now_s - over < DELAY_BOUND_HOLD_S:
            return None
        return Abort(AbortReason.DELAY_ABOVE_BOUND, (
            f"measured round trip {rtt_s * 1e3:.0f} ms (TIMESYNC; the newest state "
            f"{(self.loop_delay_s - up_s) * 1e3:.0f} ms old) above the bound "
            f"{bound_s * 1e3:.0f} ms (--max-delay) for {DELAY_BOUND_HOLD_S:g} s: holding "
            "instead of flying on states that old"
        ))  # fmt: skip

    def _silent_s(self) -> float:
        """Link seconds since anything at all last arrived from the vehicle (the port's
        received count moved), as seen at this tick."""
        received = self.port.counts().messages_in
        now_ns = self.port.link_now_ns()
        if received != self._rx_count:
            self._rx_count, self._rx_link_ns = received, now_ns
        return (now_ns - self._rx_link_ns) / 1e9
