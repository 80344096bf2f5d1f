"""The MAVLink connection adapter: framing, parsing, logging hooks, heartbeat tracking,
TIMESYNC, commands with ACK/retry, parameter reads — over any `Transport`.

Single-threaded by design: the flight loop calls `poll`; nothing re-sends in the background.

Lockstep pacing (when `tick` is set): the vehicle's clock moves one period per tick we send
(a setpoint or SYSTEM_TIME), and its answer to a tick is a burst of datagrams. A blocking wait
must not tick again before the burst is in, or the number of ticks (hence the vehicle's clock
and everything after) would depend on how fast the vehicle process happened to run. The end of
a burst is marked by the vehicle's SYSTEM_TIME, which the flight streams at the tick rate in
lockstep: one per period. So every lockstep wait reads until the outstanding tick's marker,
then ticks; only before the first marker ever arrives (the stream is being set up) does a tick
count as answered after LOCKSTEP_BOOT_SILENCE_S of wall-clock silence. The message sequence is
then a function of the messages alone, and a lockstep flight is deterministic.
"""

from __future__ import annotations

import math
import struct
import time
from collections import deque
from collections.abc import Callable, Iterable
from typing import Any, NamedTuple

from flightdefs import mavlink_ids as ids
from flightdefs.mavlink_ids import (
    GCS_COMPONENT_ID,
    GCS_SYSTEM_ID,
    MAV_AUTOPILOT_INVALID,
    MAV_AUTOPILOT_PX4,
    MAV_CMD_REQUEST_MESSAGE,
    MAV_CMD_SET_MESSAGE_INTERVAL,
    MAV_TYPE_GCS,
)
from flightdefs.wire_parse import FrameReader, RawFrame
from gcs.link.commands import (
    COMMAND_RETRIES,
    COMMAND_TIMEOUT_S,
    IN_PROGRESS_TIMEOUT_S,
    CommandResult,
    CommandRetry,
)
from gcs.link.sequence import SequenceAccount
from gcs.link.timesync import TimesyncEstimator
from gcs.link.transport import Clock, LinkError, SystemClock, Transport

# Lockstep: the messages that advance the vehicle one period, and the vehicle's end-of-period
# marker. Silence windows are on the wall clock (time.monotonic): they bound how long we wait
# for a vehicle that does not answer, they never decide the tick count of a healthy run.
LOCKSTEP_TICK_TYPES = frozenset(
    {"SET_ATTITUDE_TARGET", "SET_ACTUATOR_CONTROL_TARGET", "SET_POSITION_TARGET_LOCAL_NED",
     "SYSTEM_TIME"}
)  # fmt: skip
LOCKSTEP_MARKER = "SYSTEM_TIME"
LOCKSTEP_SILENCE_S = 2.0  # wall: a tick unanswered this long is a miss (a vehicle gone)
LOCKSTEP_BOOT_SILENCE_S = 0.3  # wall: before any marker, a silent tick counts as answered
# Over a bandwidth-limited downlink (a serial radio) the emulator's marker jumps the radio's
# queue with its bytes charged (sitl_plant/link_impairment.py): it still ends its own tick, while
# the telemetry queued ahead of it arrives ticks later, stamped with its vehicle time.

# PARAM_VALUE param_type for integers (MAV_PARAM_TYPE_*) -> struct code of the same width
_INT_PARAM_STRUCT = {1: "<B", 2: "<b", 3: "<H", 4: "<h", 5: "<I", 6: "<i"}


class DeferredMessage(NamedTuple):
    """A sent frame's message as `build(*args)` (packed without a message object: the
    observer builds it if it needs it, e.g. the flight log on its writer thread)."""

    build: Callable[..., Any]
    args: tuple[Any, ...]


MessageObserver = Callable[[str, int, bytes, Any], None]
"""(direction "in"|"out", local monotonic ns, raw frame bytes, decoded message; None for a
frame the link did not decode: one of an id outside `read_ids`, which the observer decodes
itself if it wants it — the flight log does, on its writer thread; a DeferredMessage for a
frame sent without a message object)."""

_MSG_PARAM_VALUE, _MSG_COMMAND_ACK, _MSG_TIMESYNC, _MSG_STATUSTEXT = 22, 77, 111, 253  # common.xml
# Every message id this package's readers look at: the connection (heartbeat, lockstep marker,
# TIMESYNC, COMMAND_ACK, PARAM_VALUE, AUTOPILOT_VERSION), the telemetry tracker and the
# vehicle status (gcs/link/telemetry.py). Frames of these ids are decoded by the lean reader
# (flightdefs/wire_parse.py) on the loop thread; a port that sets `read_ids` to this set gets
# every other id as raw bytes for the log only.
LINK_READ_IDS = frozenset(
    {ids.MSG_HEARTBEAT, ids.MSG_SYS_STATUS, ids.MSG_SYSTEM_TIME, ids.MSG_GPS_RAW_INT,
     ids.MSG_ATTITUDE_QUATERNION, ids.MSG_LOCAL_POSITION_NED, ids.MSG_GLOBAL_POSITION_INT,
     ids.MSG_GPS_GLOBAL_ORIGIN, _MSG_PARAM_VALUE, _MSG_COMMAND_ACK, _MSG_TIMESYNC,
     ids.MSG_AUTOPILOT_VERSION, ids.MSG_HOME_POSITION, ids.MSG_EXTENDED_SYS_STATE,
     _MSG_STATUSTEXT, ids.MSG_ODOMETRY, ids.MSG_DEBUG_FLOAT_ARRAY}
)  # fmt: skip


def decode_param_value(value: float, param_type: int, bytewise_ints: bool) -> float:
    """PARAM_VALUE's float as the parameter's value. PX4 sends integers byte-wise (the float's
    bits are the integer); ArduPilot sends them converted to float."""
    if bytewise_ints and param_type in _INT_PARAM_STRUCT:
        raw = struct.pack("<f", value)
        fmt = _INT_PARAM_STRUCT[param_type]
        size = struct.calcsize(fmt)
        return float(struct.unpack(fmt, raw[:size])[0])
    return float(value)


def encode_param_value(value: float, param_type: int, bytewise_ints: bool) -> float:
    """Inverse of `decode_param_value` for PARAM_SET."""
    if bytewise_ints and param_type in _INT_PARAM_STRUCT:
        fmt = _INT_PARAM_STRUCT[param_type]
        raw = struct.pack(fmt, int(value)).ljust(4, b"\0")
        return float(struct.unpack("<f", raw)[0])
    return float(value)


class MavlinkLink:
    """One MAVLink 2 peer over a transport, seen from the ground station (sysid 255)."""

    def __init__(
        self,
        transport: Transport,
        clock: Clock | None = None,
        source_system: int = GCS_SYSTEM_ID,
        source_component: int = GCS_COMPONENT_ID,
    ) -> None:
        from pymavlink.dialects.v20 import ardupilotmega as mavlink2

        self.transport = transport
        self.clock: Clock = clock or SystemClock()
        self.mav: Any = mavlink2.MAVLink(
            None, srcSystem=source_system, srcComponent=source_component
        )
        self.mav.robust_parsing = True
        self.dialect: Any = mavlink2
        # None: every frame decoded and dispatched; a set: see `set_read_ids`
        self.read_ids: frozenset[int] | None = None
        self._reader = FrameReader(self.mav, LINK_READ_IDS)
        self.frames_read = 0  # the vehicle's valid frames read (decoded or not): lockstep quiet
        # transport reads that returned a datagram: a read may hand out no message (only ids
        # nobody reads, or bad frames) and still not be the end of what is queued
        self.datagrams_read = 0
        self.target_system = 0
        self.target_component = 0
        self.autopilot_id = MAV_AUTOPILOT_INVALID
        self.bytewise_param_ints = False
        self.observers: list[MessageObserver] = []
        self.handlers: list[Callable[[Any], None]] = []
        self.idle_hooks: list[Callable[[], None]] = []
        # lockstep: called while a blocking wait sees nothing, to advance the vehicle clock
        self.tick: Callable[[], None] | None = None
        self._ticks_sent = 0
        self._ticks_answered = 0
        self.markers_seen = 0
        self._marker_tick: int | None = None  # the tick the newest marker answered
        self.lockstep_period_ns = 0  # set with `tick`: the vehicle period one tick advances
        self.marker_vehicle_us = -1  # vehicle time of the newest marker (SYSTEM_TIME), integer us
        self._quiet_since_wall_s = 0.0
        self.timesync = TimesyncEstimator()
        self._pending_timesync: set[int] = set()
        self.last_heartbeat: Any = None
        self.last_heartbeat_ns = 0
        self.received = 0
        self.sent = 0
        self.bad_frames = 0
        self._rx_pending: deque[tuple[Any, int]] = deque()  # (frame, read time): see poll
        self.seq_account = SequenceAccount()

    # ---------------------------------------------------------------- raw I/O
    def now_ns(self) -> int:
        return self.clock.monotonic_ns()

    def send(self, msg: Any) -> None:
        """Pack and write one message; observers (the flight log) see it with our send time."""
        self.send_frame(bytes(msg.pack(self.mav)), msg.get_type(), msg)

    def send_frame(self, raw: bytes, mtype: str, logged: Any) -> None:
        """Write one frame the caller packed with this link's `mav.seq` (it is incremented
        here: pymavlink only counts in its own send()); observers get `logged` as the message
        (a message object, or what they know how to decode later: DeferredMessage)."""
        self.mav.seq = (self.mav.seq + 1) % 256
        t_ns = self.now_ns()
        self.transport.write(raw)
        self.sent += 1
        if self.tick is not None and mtype in LOCKSTEP_TICK_TYPES:
            self._ticks_sent += 1
            self._quiet_since_wall_s = time.monotonic()
        for obs in self.observers:
            obs("out", t_ns, raw, logged)

    def poll(self, timeout_s: float = 0.0) -> list[Any]:
        """Dispatch and return the frames of one transport read within `timeout_s` (or, first,
        those a lockstep read parsed and has not handed out yet: see `_poll_frame`)."""
        return self._poll(timeout_s, one_frame=False)

    def _poll_frame(self, timeout_s: float) -> list[Any]:
        """Lockstep reads: one frame per call, whatever the datagrams carry. A vehicle may pack
        a burst into one datagram (ArduPilot SITL and sitl-plant do); the lockstep waits check
        their condition (the end-of-burst marker, a command's ACK) after each frame, as when
        each frame came alone, so what is handled before the next tick, hence a lockstep flight,
        does not depend on how the frames were packed."""
        return self._poll(timeout_s, one_frame=True)

    def _poll(self, timeout_s: float, one_frame: bool) -> list[Any]:
        """A frame is stamped with the time its datagram was read (lockstep: the tick clock
        when it is handed out, as if it had come alone: that clock only moves when we tick)."""
        pending = self._rx_pending
        if not pending:
            data = self.transport.read(timeout_s)
            if not data:
                for hook in self.idle_hooks:
                    hook()
                return []
            read_ns = self.now_ns()
            self.datagrams_read += 1
            pending.extend((m, read_ns) for m in self._reader.parse(data))
        out: list[Any] = []
        while pending:
            msg, read_ns = pending.popleft()
            t_ns = read_ns if self.tick is None else self.now_ns()
            if type(msg) is RawFrame:
                # an id nobody here reads: counted and logged, decoded by the log if at all
                for obs in self.observers:
                    obs("in", t_ns, msg.frame, None)
                if not self.target_system or msg.src_system == self.target_system:
                    self.frames_read += 1
                    self._account_header(msg.src_component, msg.seq)
                continue
            if msg.get_type() == "BAD_DATA":
                self.bad_frames += 1
                continue
            raw = bytes(msg.get_msgbuf())
            for obs in self.observers:
                obs("in", t_ns, raw, msg)
            if not self.target_system or msg.get_srcSystem() == self.target_system:
                self.frames_read += 1
                self._account(msg)
                self._dispatch(msg, t_ns)
                out.append(msg)
            if one_frame:
                break
        for hook in self.idle_hooks:
            hook()
        return out

    def set_read_ids(self, read_ids: frozenset[int] | None) -> None:
        """Decode and dispatch only frames of `read_ids` (None: all). The others still count
        (received, sequence) and reach the observers as raw bytes, with no decoded message:
        on the loop thread no time goes into messages nobody reads."""
        self.read_ids = None if read_ids is None else frozenset(read_ids)
        fast = LINK_READ_IDS if read_ids is None else self.read_ids
        assert fast is not None
        self._reader = FrameReader(self.mav, fast, raw_others=read_ids is not None)

    def _account(self, msg: Any) -> None:
        self._account_header(msg.get_srcComponent(), msg.get_seq())

    def _account_header(self, src_component: int, seq: int) -> None:
        self.received += 1
        if src_component != self.target_component and self.target_component:
            return
        self.seq_account.add(seq)  # lost / reordered / duplicated (gcs/link/sequence.py)

    @property
    def lost(self) -> int:
        """Frames of the vehicle's component missing from its sequence so far (a reordered one
        that arrived late is not lost)."""
        return self.seq_account.lost

    def _dispatch(self, msg: Any, t_ns: int) -> None:
        mtype = msg.get_type()
        if mtype == "HEARTBEAT" and msg.get_srcComponent() == (self.target_component or 1):
            self.last_heartbeat = msg
            self.last_heartbeat_ns = t_ns
        elif mtype == LOCKSTEP_MARKER:
            self._take_marker(int(msg.time_boot_ms) * 1000)
        elif mtype == "TIMESYNC":
            if msg.tc1 == 0:
                # the vehicle asks: answer with our clock (PX4 uses this to estimate the link)
                self.send(self.mav.timesync_encode(self.now_ns(), msg.ts1))
            elif msg.ts1 in self._pending_timesync:
                self._pending_timesync.discard(msg.ts1)
                self.timesync.add_reply(int(msg.tc1), int(msg.ts1), t_ns)
        for handler in self.handlers:
            handler(msg)

    def wait_for(
        self, predicate: Callable[[Any], bool], timeout_s: float, slice_s: float = 0.02
    ) -> Any:
        """First received message satisfying `predicate` within `timeout_s`, else None.

        Lockstep (`tick` set): ticks the vehicle one period at a time, each once the previous
        tick's burst is in (see the module docstring); `timeout_s` is then vehicle time."""
        deadline = self.now_ns() + int(timeout_s * 1e9)
        lockstep = self.tick is not None
        if lockstep:
            self._quiet_since_wall_s = time.monotonic()
        while True:
            remaining = (deadline - self.now_ns()) / 1e9
            if remaining <= 0:
                return None
            if not lockstep:
                got = self.poll(min(slice_s, remaining))
            elif self.awaiting_tick:
                got, _ = self._lockstep_read()
            else:
                assert self.tick is not None
                self.tick()
                continue
            for msg in got:
                if predicate(msg):
                    return msg

    def _take_marker(self, vehicle_us: int) -> None:
        """A SYSTEM_TIME: which tick it ends is told by its stamp (one period per tick after
        the previous marker's), so a burst that came late — after its tick was given up as
        missed — is not taken for the answer to a later tick: the pacing re-synchronises."""
        self.markers_seen += 1
        if self._marker_tick is None or self.lockstep_period_ns <= 0:
            tick = self._ticks_answered + 1
        else:
            periods = (vehicle_us - self.marker_vehicle_us) * 1000 / self.lockstep_period_ns
            tick = self._marker_tick + round(periods)
        self._marker_tick = tick
        self.marker_vehicle_us = vehicle_us
        self._ticks_answered = max(self._ticks_answered, min(tick, self._ticks_sent))

    @property
    def awaiting_tick(self) -> bool:
        """Lockstep: a tick was sent whose burst (up to its marker) is not all read yet."""
        return self._ticks_answered < self._ticks_sent

    def _lockstep_read(self) -> tuple[list[Any], bool]:
        """One read of the outstanding tick's burst. (messages, False) when the vehicle has
        been silent too long (wall clock): the tick is then given up as answered."""
        window = LOCKSTEP_SILENCE_S if self.markers_seen else LOCKSTEP_BOOT_SILENCE_S
        left = window - (time.monotonic() - self._quiet_since_wall_s)
        if left <= 0:
            self._ticks_answered = self._ticks_sent
            return [], False
        frames_before = self.frames_read
        got = self._poll_frame(min(left, 0.05))
        if self.frames_read != frames_before:
            self._quiet_since_wall_s = time.monotonic()
        return got, True

    def settle(self, until: Callable[[], bool] | None = None) -> tuple[list[Any], bool]:
        """Lockstep: read until every tick sent is answered (its marker read) and `until()`
        holds. Returns the messages read and whether the vehicle answered (False: it was
        silent for LOCKSTEP_SILENCE_S once markers flow — a missed period)."""
        msgs: list[Any] = []
        self._quiet_since_wall_s = time.monotonic()
        while self.awaiting_tick or (until is not None and not until()):
            got, answered = self._lockstep_read()
            msgs.extend(got)
            if not answered:
                return msgs, self.markers_seen == 0
        return msgs, True

    # ---------------------------------------------------------------- connect
    def send_heartbeat(self) -> None:
        self.send(self.mav.heartbeat_encode(MAV_TYPE_GCS, MAV_AUTOPILOT_INVALID, 0, 0, 4))

    def wait_heartbeat(self, timeout_s: float) -> Any:
        """Wait for a vehicle HEARTBEAT (an autopilot component, not a GCS); bind to it.

        With `tick` set (lockstep), it is called between reads: a lockstep vehicle's clock (and
        so its 1 Hz heartbeat) only moves when the GCS ticks it."""
        tick = self.tick
        deadline = self.now_ns() + int(timeout_s * 1e9)
        next_hb = 0
        answer_first = tick is not None  # lockstep: a vehicle without link delay answers a
        # heartbeat at once, and then no tick (no vehicle time) is spent on connecting
        while self.now_ns() < deadline:
            if self.now_ns() >= next_hb:
                self.send_heartbeat()  # udpout peers learn our address from this
                next_hb = self.now_ns() + 1_000_000_000
                self._quiet_since_wall_s = time.monotonic()
            remaining = (deadline - self.now_ns()) / 1e9
            if tick is None:
                got = self.poll(min(0.05, max(remaining, 0.0)))
            elif self.awaiting_tick or answer_first:
                got, answered = self._lockstep_read()
                answer_first = answer_first and answered
            else:
                tick()
                continue
            for msg in got:
                if (
                    msg.get_type() == "HEARTBEAT"
                    and msg.type != MAV_TYPE_GCS
                    and msg.autopilot != MAV_AUTOPILOT_INVALID
                ):
                    self.target_system = msg.get_srcSystem()
                    self.target_component = msg.get_srcComponent()
                    self.autopilot_id = int(msg.autopilot)
                    self.bytewise_param_ints = self.autopilot_id == MAV_AUTOPILOT_PX4
                    self.last_heartbeat = msg
                    self.last_heartbeat_ns = self.now_ns()
                    return msg
        raise LinkError(f"no vehicle heartbeat within {timeout_s:g} s")

    # ---------------------------------------------------------------- time
    def request_timesync(self) -> None:
        ts1 = self.now_ns()
        self._pending_timesync.add(ts1)
        if len(self._pending_timesync) > 64:
            self._pending_timesync = set(sorted(self._pending_timesync)[-32:])
        self.send(self.mav.timesync_encode(0, ts1))

    def sync_clock(self, exchanges: int = 5, timeout_s: float = 0.5) -> bool:
        """A few TIMESYNC exchanges; True when the mapping is valid."""
        for _ in range(exchanges):
            before = len(self._pending_timesync)
            self.request_timesync()
            self.wait_for(lambda m: m.get_type() == "TIMESYNC" and m.tc1 != 0, timeout_s)
            del before
        return self.timesync.valid

    # ---------------------------------------------------------------- commands
    def command_long(
        self,
        command: int,
        params: Iterable[float] = (),
        timeout_s: float = COMMAND_TIMEOUT_S,
        retries: int = COMMAND_RETRIES,
        in_progress_timeout_s: float = IN_PROGRESS_TIMEOUT_S,
    ) -> CommandResult:
        """Send COMMAND_LONG until its final COMMAND_ACK arrives (MAVLink's retry with an
        incrementing confirmation field, `CommandRetry`). Raises LinkError when nothing
        answers."""
        retry = CommandRetry(command, list(params), timeout_s, retries, in_progress_timeout_s)
        retry.send(self)
        while retry.result is None:
            remaining_s = (retry.deadline_ns() - self.now_ns()) / 1e9
            was_in_progress = retry.in_progress

            def answered(m: Any, was: bool = was_in_progress) -> bool:
                # the final ACK, or an IN_PROGRESS one (then: a new deadline, no more tries)
                return retry.take(m, self.now_ns()) or retry.in_progress != was

            if self.wait_for(answered, remaining_s) is None:
                retry.overdue(self)
        if not retry.result.answered:
            if retry.in_progress:
                raise LinkError(f"command {command}: no final answer after IN_PROGRESS")
            raise LinkError(f"command {command}: no COMMAND_ACK after {retries + 1} tries")
        return retry.result

    def set_message_interval(self, msg_id: int, rate_hz: float) -> CommandResult:
        interval_us = -1.0 if rate_hz <= 0 else 1e6 / rate_hz
        return self.command_long(MAV_CMD_SET_MESSAGE_INTERVAL, [msg_id, interval_us])

    def request_message(self, msg_id: int, timeout_s: float = 0.5, retries: int = 3) -> Any:
        """MAV_CMD_REQUEST_MESSAGE and wait for the message itself; None if it never comes."""
        name = self.dialect.mavlink_map[msg_id].msgname
        read_ids = self.read_ids
        if read_ids is not None and msg_id not in read_ids:
            self.set_read_ids(read_ids | {msg_id})  # decoded while we wait for it
            try:
                return self.request_message(msg_id, timeout_s, retries)
            finally:
                self.set_read_ids(read_ids)
        for _ in range(retries + 1):
            self.send(
                self.mav.command_long_encode(
                    self.target_system,
                    self.target_component,
                    MAV_CMD_REQUEST_MESSAGE,
                    0,
                    msg_id,
                    0,
                    0,
                    0,
                    0,
                    0,
                    0,
                )
            )
            msg = self.wait_for(lambda m: m.get_type() == name, timeout_s)
            if msg is not None:
                return msg
        return None

    # ---------------------------------------------------------------- parameters
    def read_params(
        self, names: Iterable[str], timeout_s: float = 0.5, retries: int = 2
    ) -> dict[str, float]:
        """PARAM_REQUEST_READ each name; names the vehicle does not answer are left out."""
        out: dict[str, float] = {}
        for name in names:
            for _ in range(retries + 1):
                self.send(
                    self.mav.param_request_read_encode(
                        self.target_system, self.target_component, name.encode(), -1
                    )
                )
                msg = self.wait_for(_is_param_value(name), timeout_s)
                if msg is not None:
                    value = decode_param_value(
                        msg.param_value, msg.param_type, self.bytewise_param_ints
                    )
                    if math.isfinite(value):
                        out[name] = value
                    break
        return out

    def set_param(
        self, name: str, value: float, param_type: int, timeout_s: float = 0.5, retries: int = 3
    ) -> float:
        """PARAM_SET and wait for the PARAM_VALUE echo; returns the value the vehicle holds."""
        wire = encode_param_value(value, param_type, self.bytewise_param_ints)
        for _ in range(retries + 1):
            self.send(
                self.mav.param_set_encode(
                    self.target_system, self.target_component, name.encode(), wire, param_type
                )
            )
            msg = self.wait_for(_is_param_value(name), timeout_s)
            if msg is not None:
                return decode_param_value(msg.param_value, msg.param_type, self.bytewise_param_ints)
        raise LinkError(f"parameter {name}: no PARAM_VALUE echo to PARAM_SET")

    def close(self) -> None:
        self.transport.close()


def _param_id(msg: Any) -> str:
    pid = msg.param_id
    if isinstance(pid, bytes):
        pid = pid.decode("ascii", "replace")
    return str(pid).rstrip("\0")


def _is_param_value(name: str) -> Callable[[Any], bool]:
    def match(msg: Any) -> bool:
        return bool(msg.get_type() == "PARAM_VALUE" and _param_id(msg) == name)

    return match
