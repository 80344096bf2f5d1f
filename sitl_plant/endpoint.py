"""The emulator's MAVLink endpoint: parsing, signing, link impairment and the vehicle clock.

`Emulator(EmulatorConfig(...))` owns a `Simulator` (physics + inner loops), a personality
(PX4 or ArduPilot behaviour) and one MAVLink link (udpin:, udpout: or tcpin:; the socket is
`sitl_plant/transport.py`, the configuration `sitl_plant/emulator_config.py`, the thread /
child-process lifecycle `sitl_plant/serving.py`). Two clocks:

- lockstep: vehicle time advances only when a setpoint (SET_ATTITUDE_TARGET,
  SET_POSITION_TARGET_LOCAL_NED, SET_ACTUATOR_CONTROL_TARGET) or a SYSTEM_TIME arrives; each
  advances exactly one period 1/lockstep_rate_hz after the setpoint is applied, then the telemetry
  due in that period is sent. Everything else is answered at once without advancing time.
- real time: the vehicle clock follows the wall clock times `speed`.

Malformed input never stops the loop: each datagram and each message is handled inside its
own exception guard, and the parser runs in pymavlink's robust mode.
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Any

from pymavlink.dialects.v20 import common as mavlink

from sitl_plant.assembly import assemble_vehicle, build_truth
from sitl_plant.emulator_config import (
    ARMING_DELAY_DEFAULT_S,
    DEFAULT_LISTEN,
    DEFAULT_NOISE,
    EKF_WARMUP_DEFAULT_S,
    LENIENT_SETTINGS,
    UPTIME_RANGE_S,
    EmulatorConfig,
    EmulatorError,
    parse_url,
)
from sitl_plant.link_impairment import ImpairedLink, ImpairmentConfig
from sitl_plant.link_signing import EmulatorSigning
from sitl_plant.personality.base import TICK_MESSAGES
from sitl_plant.serving import ServingLoop
from sitl_plant.transport import DATAGRAM_MAX_BYTES, Transport
from sitl_plant.vehicle_clock import RealtimeClock
from sitl_plant.wire_pack import FramePacker

if TYPE_CHECKING:
    from flightdefs.mavlink_signing import SigningKey
    from sitl_plant.truth_log import TruthLog

__all__ = [  # the configuration's names are re-exported: this is the import path users have
    "ARMING_DELAY_DEFAULT_S",
    "DATAGRAM_MAX_BYTES",
    "DEFAULT_LISTEN",
    "DEFAULT_NOISE",
    "EKF_WARMUP_DEFAULT_S",
    "LENIENT_SETTINGS",
    "UPTIME_RANGE_S",
    "Emulator",
    "EmulatorConfig",
    "EmulatorError",
    "EndpointStats",
    "build_truth",
    "parse_url",
]

LOCKSTEP_TICKS = TICK_MESSAGES | {"SYSTEM_TIME"}
MSG_ID_SYSTEM_TIME = mavlink.MAVLINK_MSG_ID_SYSTEM_TIME  # also a lockstep GCS's end-of-tick marker
CATCH_UP_SLICE_NS = 4_000_000  # real time: backlog caught up per slice (one control period)
REALTIME_REBASE_S = 5.0  # wall: a longer stall holds the vehicle clock instead of catching up


class _Collector:
    """File-like sink for pymavlink's `MAVLink.send`."""

    def __init__(self) -> None:
        self.packets: list[bytes] = []

    def write(self, data: bytes) -> None:
        self.packets.append(bytes(data))


@dataclass
class EndpointStats:
    """Counters for diagnostics and tests."""

    # Same shape as environment.NoiseConfig's field list by coincidence (duplicates).

    received_messages: int = 0
    bad_packets: int = 0
    handler_errors: int = 0
    sent_packets: int = 0
    lockstep_steps: int = 0
    realtime_rebases: int = 0  # real time: stalls longer than REALTIME_REBASE_S (clock held)
    realtime_max_behind_ns: int = 0  # real time: the largest backlog seen (vehicle ns)
    refused_frames: int = 0  # signing on: unsigned / wrongly signed / replayed, dropped


class Emulator(ServingLoop):
    """The built-in vehicle: `start()` (background thread), `run()` (blocking), `stop()`."""

    def __init__(self, config: EmulatorConfig, signing_key: SigningKey | None = None) -> None:
        """`signing_key`: in-process callers pass the key itself; otherwise it is read from
        `config.signing_key_file` (if any)."""
        self.config = config
        self.signing = _link_signing(config, signing_key)
        self._signed_peer = False  # udpin: the peer was adopted on a verified frame
        self._verified_seen = 0  # self.signing.verified when the last frame was handled
        self._chunk_sender: tuple[str, int] | None = None  # udpin: who sent the chunk at hand
        self._chunk_data = b""  # the datagram at hand (the routing table learns its sysids)
        vehicle = assemble_vehicle(config)
        self.truth, self.sim, self.personality = vehicle.truth, vehicle.sim, vehicle.personality
        self._startup_params = vehicle.startup_params
        start_ns = vehicle.start_ns
        # Cut windows are given in vehicle seconds after the emulator's start.
        self.uplink: ImpairedLink[Any] = ImpairedLink(
            _shift_cuts(config.uplink, start_ns), config.seed * 2 + 1
        )
        self.downlink: ImpairedLink[bytes] = ImpairedLink(
            _shift_cuts(config.downlink, start_ns), config.seed * 2 + 2
        )
        self.personality.param_listeners.append(self._param_changed)
        if config.lockstep:  # the end-of-tick marker ends its tick's burst (personality order)
            self.personality.lockstep_marker_id = MSG_ID_SYSTEM_TIME
        self.t_ns = self.sim.t_ns
        self.stats = EndpointStats()
        self._collector = _Collector()
        self._out = mavlink.MAVLink(
            self._collector, srcSystem=config.sysid, srcComponent=config.compid
        )
        self._packer = FramePacker(self._out)  # frames with `_out`'s sequence numbers
        self._in = mavlink.MAVLink(None, srcSystem=config.sysid, srcComponent=config.compid)
        self._in.robust_parsing = True
        self._gcs_packer = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
        self.outgoing: list[Any] | None = None  # set to [] to record every sent message
        self._transport: Transport | None = None
        ServingLoop.__init__(self)  # thread / child process / stop state (sitl_plant/serving.py)
        self._log: TruthLog | None = None  # opened by run(), in the serving process
        self.personality.on_time(self.t_ns)

    # ---------------------------------------------------------------- lifecycle
    @property
    def listen_url(self) -> str:
        """The bound URL (with the real port when the config asked for port 0)."""
        return self._transport.url if self._transport is not None else self.config.listen

    def bind(self) -> str:
        if self._transport is None:
            self._transport = Transport(self.config.listen)
        return self._transport.url

    def ready_line(self) -> str:
        clock = "lockstep" if self.config.lockstep else f"real time x{self.config.speed:g}"
        key = self.signing.key_fingerprint
        signing = "" if key is None else f", signing key {key}"  # a fingerprint, not the key
        return (
            f"sitl-plant: listening on {self.listen_url} ({self.config.autopilot}, {clock}"
            f"{signing})"
        )

    def run(self) -> None:
        """Serve until `stop()` (blocking)."""
        self.bind()
        if self.config.log_path is not None:
            self._open_log(self.config.log_path)
        self._ready.set()
        try:
            if self.config.lockstep:
                self._run_lockstep()
            else:
                self._run_realtime()
        finally:
            if self._log is not None:
                log, self._log = self._log, None
                log.close()

    def _open_log(self, path: str) -> None:
        from sitl_plant.truth_log import TruthLog, emulator_metadata

        try:
            self._log = TruthLog(path, truth_rate_hz=self.config.log_rate_hz)
        except OSError as exc:
            raise EmulatorError(f"log {path!r}: {exc.strerror or exc}") from None
        noise = DEFAULT_NOISE if self._startup_params["SIM_NOISE"] else None
        for name, data in emulator_metadata(self.config, self._startup_params, noise).items():
            self._log.metadata(name, data)
        self._log_truth()
        self._log.flush()

    def _log_truth(self) -> None:
        assert self._log is not None
        p = self.personality
        self._log.truth(self.sim.t_ns, self.sim.truth, self.sim.wind_ned_m_s,
                        landed=self.sim.landed, armed=p.armed, mode=p.mode_name(),
                        custom_mode=p.custom_mode())  # fmt: skip

    def _close_link(self) -> None:
        """`stop()`'s last step: the socket closed (a later `bind()` opens a new one)."""
        if self._transport is not None:
            self._transport.close()
            self._transport = None

    # ---------------------------------------------------------------- loops
    def _run_lockstep(self) -> None:
        assert self._transport is not None
        last_activity = time.monotonic()
        while not self._stopping():
            accepted = self._receive_all(self._transport.poll(0.05))
            self._transport.flush()  # the answer to what was read: one burst
            if self._log is not None:
                self._log.maybe_flush(self.stats.lockstep_steps)
            now = time.monotonic()
            if accepted:  # refused frames (signing) are not a live client
                last_activity = now
            elif now - last_activity >= 1.0:
                # Idle: vehicle time stands still, so keep the link alive on the wall clock
                # (and repeat a mission upload's request, whose retry is on vehicle time).
                last_activity = now
                self.personality.send(self.personality.msg_heartbeat())
                self.personality.on_lockstep_idle()
                self._flush()
                self._transport.flush()

    def _run_realtime(self) -> None:
        """Free running: the vehicle clock follows the wall clock (times `speed`).

        After a stall (the host starved this process) the backlog is caught up one control
        period at a time, reading the link in between, so a setpoint that arrived during the
        stall acts at the next period instead of after the whole backlog; the vehicle clock
        keeps to the wall clock, as a real vehicle's does (a client's TIMESYNC mapping stays
        right). Only a stall longer than REALTIME_REBASE_S (a debugger, a suspended laptop)
        moves the clock: it resumes from where it stopped, says so in a STATUSTEXT and on
        stderr, and `stats.realtime_rebases` counts it."""
        assert self._transport is not None
        clock = RealtimeClock(self.config.speed, self.t_ns)
        while not self._stopping():
            target = clock.target_ns()
            behind_ns = target - self.t_ns
            self.stats.realtime_max_behind_ns = max(self.stats.realtime_max_behind_ns, behind_ns)
            if behind_ns > REALTIME_REBASE_S * 1e9:
                self._rebase(clock, behind_ns)
                target = self.t_ns
            while self.t_ns < target and not self._stopping():
                self._advance_to(min(target, self.t_ns + CATCH_UP_SLICE_NS))
                self._flush()
                self._transport.flush()
                if self.t_ns < target:
                    self._receive_all(self._transport.poll(0.0))
            self._flush()
            self._transport.flush()
            nxt = self._next_event_ns()
            wait_s = (clock.wall_ns_for(nxt) - time.monotonic_ns()) * 1e-9
            self._receive_all(self._transport.poll(min(max(wait_s, 0.0), 0.02)))
            self._transport.flush()
            if self._log is not None:
                self._log.maybe_flush()

    def _rebase(self, clock: RealtimeClock, behind_ns: int) -> None:
        self.stats.realtime_rebases += 1
        clock.rebase(self.t_ns)
        text = f"emulator {behind_ns / 1e9:.1f} s behind real time: clock held"
        self.personality.statustext(mavlink.MAV_SEVERITY_WARNING, text)
        print(text, file=sys.stderr, flush=True)

    def _next_event_ns(self) -> int:
        nxt = self.personality.next_event_ns()
        for link in (self.uplink, self.downlink):
            due = link.next_due_ns()
            if due is not None and due < nxt:
                nxt = due
        return nxt

    # ---------------------------------------------------------------- time
    def _advance_to(self, target_ns: int) -> None:
        """Integrate to `target_ns`, stopping at every control tick, telemetry and delivery."""
        sim, personality, uplink, log = self.sim, self.personality, self.uplink, self._log
        while self.t_ns < target_ns:
            nxt = max(min(target_ns, self._next_event_ns()), self.t_ns + 1)
            sim.advance(nxt - self.t_ns)
            self.t_ns = nxt
            if uplink.due(nxt):
                self._deliver_uplink()
            personality.on_time(nxt)
            if log is not None and log.truth_due(sim.t_ns):
                self._log_truth()
            self._flush()

    def step(self) -> None:
        """Advance one lockstep period (for in-process use without a socket tick)."""
        self._advance_to(self.t_ns + self.config.lockstep_period_ns)
        self._flush()
        if self._transport is not None:
            self._transport.flush()

    def inject(self, msg: Any) -> None:
        """In-process use: handle `msg` as if the GCS (sysid 255) had sent it on the link
        (unsigned: with a signing key set, only what the autopilot accepts unsigned acts)."""
        self._receive_chunk(msg.pack(self._gcs_packer))
        self._gcs_packer.seq = (self._gcs_packer.seq + 1) % 256
        if self._transport is not None:
            self._transport.flush()

    # ---------------------------------------------------------------- receive path
    def _receive_all(self, chunks: list[tuple[bytes, tuple[str, int] | None]]) -> int:
        """Handle received chunks (with their udpin senders); returns the accepted count."""
        accepted = 0
        assert self._transport is not None
        for chunk, addr in chunks:
            if not self.signing.active:
                self._transport.adopt(addr, chunk)  # every sender is a peer
            self._chunk_sender = addr
            self._chunk_data = chunk
            accepted += self._receive_chunk(chunk)
        self._chunk_sender = None
        self._chunk_data = b""
        return accepted

    def _adopt_sender(self) -> None:
        """Signing on, a frame accepted: its udpin sender becomes the peer (the downlink's
        address) if the frame's signature verified, or, until there is such a peer, whatever
        was accepted (an allow-listed HEARTBEAT: a GCS with a wrong key then hears the signed
        heartbeats and can say so). An unsigned sender cannot take a signed peer's place."""
        verified = self.signing.verified > self._verified_seen
        self._verified_seen = self.signing.verified
        if self._chunk_sender is None or self._transport is None:
            return
        if verified or not self._signed_peer:
            self._signed_peer = self._signed_peer or verified
            self._transport.adopt(self._chunk_sender, self._chunk_data)

    def _receive_chunk(self, chunk: bytes) -> int:
        """Parse and handle one chunk; returns how many messages were accepted."""
        try:
            msgs = self._in.parse_buffer(chunk) or []
        except Exception:
            self.stats.bad_packets += 1
            msgs = []
            self._reset_parser()
        before = self.stats.received_messages
        for msg in msgs:
            try:
                self._receive(msg)
            except Exception:
                self.stats.handler_errors += 1
        self._flush()
        return self.stats.received_messages - before

    def _reset_parser(self) -> None:
        self._in = mavlink.MAVLink(
            None, srcSystem=self.config.sysid, srcComponent=self.config.compid
        )
        self._in.robust_parsing = True

    def _receive(self, msg: Any) -> None:
        """One parsed message: dropped if bad or refused by signing, else logged and handed
        to the personality (through the uplink impairment); `received_messages` counts it."""
        name = msg.get_type()
        if name == "BAD_DATA" or name.startswith("UNKNOWN"):
            self.stats.bad_packets += 1
            return
        if self.signing.active:
            if not self.signing.accept(bytes(msg.get_msgbuf())):
                self.stats.refused_frames += 1
                return
            self._adopt_sender()
        self.stats.received_messages += 1
        if name == "SETUP_SIGNING":  # never logged, never queued: its payload is the key
            self._setup_signing(msg)
            return
        if self._log is not None:
            self._log.frame("in", self.t_ns, msg.get_msgbuf())
        if self.config.lockstep and name == "HEARTBEAT":
            # Vehicle time may stand still: answer a GCS heartbeat so clients can connect.
            self.personality.send(self.personality.msg_heartbeat())
        self.uplink.submit(msg, self.t_ns, len(msg.get_msgbuf()))
        self._deliver_uplink()
        self._drain_outbox()
        if self.config.lockstep and name in LOCKSTEP_TICKS:
            self.stats.lockstep_steps += 1
            self._advance_to(self.t_ns + self.config.lockstep_period_ns)

    def _setup_signing(self, msg: Any) -> None:
        """SETUP_SIGNING (it got through the signature check): as the autopilot handles it;
        no answer on the link (neither autopilot sends one), one line on stderr."""
        if msg.target_system not in (0, self.config.sysid):
            return
        what = self.signing.handle_setup_signing(msg)
        fingerprint = self.signing.key_fingerprint
        shown = f" (key {fingerprint})" if fingerprint is not None and what == "key set" else ""
        print(f"sitl-plant: SETUP_SIGNING: {what}{shown}", file=sys.stderr, flush=True)

    def _deliver_uplink(self) -> None:
        for msg in self.uplink.pop_due(self.t_ns):
            try:
                self.personality.handle(msg, self.t_ns)
            except Exception:
                self.stats.handler_errors += 1

    # ---------------------------------------------------------------- send path
    def _drain_outbox(self) -> None:
        outbox = self.personality.outbox
        if not outbox:
            return
        pack = self._packer.pack  # pymavlink's bytes, framed faster (sitl_plant/wire_pack.py)
        signing = self.signing.active
        lockstep = self.config.lockstep
        for msg in outbox:
            packet = pack(msg)
            # lockstep: the end-of-tick marker jumps the radio's queue, its bytes charged
            # (sitl_plant/link_impairment.py)
            marker = lockstep and msg.id == MSG_ID_SYSTEM_TIME
            if signing:
                packet = self.signing.sign(packet, _crc_extra(packet))
            self.downlink.submit(packet, self.t_ns, len(packet), express=marker)
        if self.outgoing is not None:
            self.outgoing.extend(outbox)
        outbox.clear()

    def _flush(self) -> None:
        if self.personality.outbox:
            self._drain_outbox()
        if not self.downlink.due(self.t_ns):
            return
        due = self.downlink.pop_due(self.t_ns)
        if self._transport is None:
            return  # in-process use without a socket: `outgoing` records what was sent
        log = self._log
        for packet in due:
            self._transport.send(packet)
            self.stats.sent_packets += 1
            if log is not None:
                log.frame("out", self.t_ns, packet)

    # ---------------------------------------------------------------- parameters
    def _param_changed(self, name: str, value: float) -> None:
        up, dn = self.uplink.config, self.downlink.config
        if name == "SIM_LOSS_UP":
            self.uplink.config = _replace(up, loss=value)
        elif name == "SIM_LOSS_DN":
            self.downlink.config = _replace(dn, loss=value)
        elif name in ("SIM_DELAY_MS", "SIM_JITTER_MS", "SIM_DUP", "SIM_CUT"):
            key = {
                "SIM_DELAY_MS": "delay_ns",
                "SIM_JITTER_MS": "jitter_ns",
                "SIM_DUP": "duplicate",
                "SIM_CUT": "cut",
            }[name]
            conv: Any = (
                int(value * 1e6)
                if key.endswith("_ns")
                else (bool(value) if key == "cut" else value)
            )
            self.uplink.config = _replace(up, **{key: conv})
            self.downlink.config = _replace(dn, **{key: conv})


def _link_signing(config: EmulatorConfig, key: SigningKey | None) -> EmulatorSigning:
    """The link's signing state: `key`, else the configured key file, else none (yet)."""
    if key is None and config.signing_key_file is not None:
        from flightdefs.mavlink_signing import SigningKeyError, load_key_file

        try:
            key = load_key_file(config.signing_key_file)
        except SigningKeyError as exc:
            raise EmulatorError(f"--signing-key {exc}") from None
    secure = config.listen.startswith("tcpin:")  # ArduPilot SITL's SERIAL0 (channel 0)
    return EmulatorSigning(config.autopilot, key, secure_link=secure)


def _crc_extra(packet: bytes) -> int:
    """CRC_EXTRA of a packed MAVLink 2 frame's message (the emulator sends only known ones)."""
    return int(mavlink.mavlink_map[int.from_bytes(packet[7:10], "little")].crc_extra)


def _replace(cfg: ImpairmentConfig, **changes: Any) -> ImpairmentConfig:
    return replace(cfg, **changes)


def _shift_cuts(cfg: ImpairmentConfig, start_ns: int) -> ImpairmentConfig:
    """Cut windows relative to the emulator's start, on the vehicle clock."""
    if not cfg.cuts_ns or start_ns == 0:
        return cfg
    return replace(cfg, cuts_ns=tuple((a + start_ns, b + start_ns) for a, b in cfg.cuts_ns))
