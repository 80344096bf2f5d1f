"""The two MAVLink receivers under fuzz: the ground station's link and the emulator's endpoint.

Each target takes one fuzz input (bytes), turns it into hostile chunks with a `FrameFactory`
and feeds them to the real receive path; `genuine_check` then sends legitimate frames and
checks they are still parsed and acted on. A target raises `Finding` when its oracle is
violated (an exception the receiver swallowed, a genuine frame not acted on).

The ground-station side is reached through ONE function, `gcs_link_adapter`: the link and the
telemetry tracker are being redesigned, and re-pointing that function is all the harness needs.
"""

from __future__ import annotations

import math
import traceback
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from fuzz.choices import Choices
from fuzz.mavlink_frames import MAX_FRAME_LEN, Endpoint, FrameFactory, LinkProfile


def tries_for(bytes_per_try: int) -> int:
    """How often a check sends its genuine frame(s) (each try its own read) before it fails.

    A hostile chunk may end inside a frame header that promises up to MAX_FRAME_LEN (280)
    bytes; pymavlink, like the C library, drops the bytes that frame swallows, and then skips
    the rest of the genuine frame it cut to the next start marker. So the tries must carry 280
    bytes plus one whole try more: about 16 for a 21-byte HEARTBEAT. The number actually needed
    is reported; a receiver that never resyncs fails every try.
    """
    return -(-(MAX_FRAME_LEN + bytes_per_try) // bytes_per_try) + 1


VEHICLE = Endpoint(1, 1)
GCS = Endpoint(255, 190)
# Parameters whose purpose is to drop link traffic (the emulator's link impairment): a PARAM_SET
# of one is a legitimate, unauthenticated command that blocks the genuine checks by design, so
# hostile frames never name them. Signing is the defence against that (issue 15, Signing).
LINK_IMPAIRMENT_PARAMS = frozenset(
    {"SIM_CUT", "SIM_LOSS_UP", "SIM_LOSS_DN", "SIM_DELAY_MS", "SIM_JITTER_MS", "SIM_DUP"}
)

MAV_CMD_COMPONENT_ARM_DISARM = 400
EMULATOR_COMMANDS = (400, 176, 22, 21, 20, 511, 512, 520, 410, 246, 0, 65535)


class Finding(Exception):  # noqa: N818 (a fuzz finding, reported with the input that caused it)
    """A receiver misbehaved without crashing: a swallowed exception, a genuine frame lost."""


@dataclass
class CheckResult:
    """One genuine-after-hostile check: how many tries it took, and the id of a known finding
    (fuzz/known.py) the check met and worked around, if any."""

    tries: int
    detail: str = ""
    known: str | None = None


# --------------------------------------------------------------------------- ground station
@dataclass
class GcsSide:
    """What the harness needs from the ground station's receive path.

    feed: one transport read arrives. state: the tracker's vehicle state (t_s, pos_ned_m) or
    None. heartbeat: the custom_mode of the last vehicle HEARTBEAT the link kept, or None.
    armed: the tracker's armed flag. forget_state: drop the tracked state (after a known
    latch, see `GcsLinkTarget`). housekeeping: drop what the mock transport recorded.
    """

    feed: Callable[[bytes], None]
    state: Callable[[], tuple[float, tuple[float, float, float]] | None]
    heartbeat: Callable[[], int | None]
    armed: Callable[[], bool]
    forget_state: Callable[[], None]
    housekeeping: Callable[[], None]
    objects: dict[str, Any] = field(default_factory=dict)


def gcs_link_adapter(autopilot: str, hello: bytes) -> GcsSide:
    """The ground station as `gcs fly` builds it, over an in-memory transport.

    `MavlinkLink` (gcs/link/connection.py) over `MockTransport` with a fake clock, bound to the
    vehicle by `wait_heartbeat` on the genuine HEARTBEAT `hello`, with a `TelemetryTracker`
    (gcs/link/telemetry.py) for `autopilot` fed every message the link dispatches. Re-point this
    function when those modules change; nothing else in the harness touches them.
    """
    from gcs.autopilot import facts_for
    from gcs.link import FakeClock, MavlinkLink, MockTransport
    from gcs.link.telemetry import TelemetryTracker

    clock = FakeClock()
    transport = MockTransport(clock=clock)
    link = MavlinkLink(transport, clock=clock)
    transport.push_bytes(hello)
    link.wait_heartbeat(1.0)
    tracker = TelemetryTracker(link, facts_for(autopilot))

    def feed(data: bytes) -> None:
        transport.push_bytes(data)
        link.poll(0.0)
        clock.advance(1_000_000)

    def state() -> tuple[float, tuple[float, float, float]] | None:
        s = tracker.state
        if s is None:
            return None
        p = s.pos_ned_m
        return float(s.t_s), (float(p[0]), float(p[1]), float(p[2]))

    def heartbeat() -> int | None:
        hb = link.last_heartbeat
        return None if hb is None else int(hb.custom_mode)

    def forget_state() -> None:
        tracker.state = None

    def housekeeping() -> None:
        transport.sent.clear()
        transport.raw_sent.clear()

    return GcsSide(
        feed,
        state,
        heartbeat,
        lambda: tracker.armed,
        forget_state,
        housekeeping,
        {"link": link, "tracker": tracker, "transport": transport},
    )


GCS_FOCUS = (
    "HEARTBEAT",
    "ODOMETRY",
    "LOCAL_POSITION_NED",
    "ATTITUDE_QUATERNION",
    "EXTENDED_SYS_STATE",
    "STATUSTEXT",
    "GLOBAL_POSITION_INT",
    "TIMESYNC",
    "COMMAND_ACK",
    "PARAM_VALUE",
    "AUTOPILOT_VERSION",
)


def feed_chunks(factory: FrameFactory, data: bytes, feed: Callable[[bytes], object]) -> int:
    """One fuzz input cut into the factory's reads (`FrameFactory.chunk`), each given to
    `feed` in order; the number of frames started in them."""
    ch = Choices(data)
    frames = 0
    while not ch.exhausted:
        chunk, n = factory.chunk(ch)
        feed(chunk)
        frames += n
    return frames


class GcsLinkTarget:
    """Hostile vehicle-side traffic into the ground station (the vehicle is sysid 1, compid 1).

    Known latch (fuzz/known.py): the tracker keeps the newest state by the message's own
    timestamp, so one well-formed ODOMETRY from the vehicle's ids with a far-future `time_usec`
    makes it ignore every genuine one after it. A check that fails that way forgets the state,
    checks a genuine ODOMETRY is then taken, and reports the known finding in its result, so a
    long run counts it and goes on testing everything else.
    """

    def __init__(self, autopilot: str = "px4") -> None:
        from pymavlink.dialects.v20 import ardupilotmega

        self.autopilot = autopilot
        self.profile = LinkProfile(receiver=GCS, sender=VEHICLE, focus=GCS_FOCUS)
        self.factory = FrameFactory(ardupilotmega, self.profile)
        self._mav: Any = ardupilotmega.MAVLink(None, 1, 1)
        self.side = gcs_link_adapter(autopilot, self.factory.genuine(self._heartbeat(armed=False)))
        self.frames = 0

    def one_input(self, data: bytes) -> int:
        frames = feed_chunks(self.factory, data, self.side.feed)
        self.side.housekeeping()
        self.profile.genuine_clock_us += 20_000
        self.frames += frames
        return frames

    def _heartbeat(self, armed: bool) -> Any:
        px4 = self.autopilot == "px4"
        custom = (6 << 16) if px4 else 4  # OFFBOARD / GUIDED
        return self._mav.heartbeat_encode(
            2, 12 if px4 else 3, 1 | (128 if armed else 0), custom, 4, 3
        )

    def genuine_check(self) -> CheckResult:
        """A genuine ARMED heartbeat and a genuine ODOMETRY are still taken."""
        hb = self.factory.genuine(self._heartbeat(armed=True))
        hb_tries = _tries(lambda: self._send_heartbeat(hb), tries_for(len(hb)))
        if not hb_tries:
            raise Finding(f"genuine HEARTBEAT not taken after {tries_for(len(hb))} tries")
        self.profile.genuine_clock_us += 2_000_000  # ahead of every plausible hostile stamp
        t_us = self.profile.genuine_clock_us
        pos = (1.25, -2.5, -3.75)
        odo = self._mav.odometry_encode(
            t_us,
            1,
            1,
            *pos,
            [1.0, 0.0, 0.0, 0.0],
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
            [math.nan] * 21,
            [math.nan] * 21,
        )
        raw = self.factory.genuine(odo)

        def took_odometry() -> bool:
            self.side.feed(raw)
            s = self.side.state()
            return s is not None and abs(s[0] - t_us * 1e-6) < 1e-9 and s[1] == pos

        budget = tries_for(len(raw))
        tries = _tries(took_odometry, budget)
        known = None
        if not tries:
            s = self.side.state()
            if s is not None and s[0] > t_us * 1e-6:
                # the known latch: forget the hostile state, then the genuine frame must count
                self.side.forget_state()
                tries = _tries(took_odometry, budget)
                known = "odometry-future-timestamp-latch"
            if not tries:
                raise Finding(f"genuine ODOMETRY not taken after {budget} tries: {s}")
        self.side.housekeeping()
        return CheckResult(max(hb_tries, tries), known=known)

    def _send_heartbeat(self, raw: bytes) -> bool:
        self.side.feed(raw)
        custom = (6 << 16) if self.autopilot == "px4" else 4
        return self.side.heartbeat() == custom and self.side.armed()


def _tries(attempt: Callable[[], bool], budget: int) -> int:
    for i in range(1, budget + 1):
        if attempt():
            return i
    return 0


# --------------------------------------------------------------------------- emulator
EMULATOR_FOCUS = (
    "HEARTBEAT",
    "COMMAND_LONG",
    "COMMAND_INT",
    "SET_ATTITUDE_TARGET",
    "SET_POSITION_TARGET_LOCAL_NED",
    "SET_ACTUATOR_CONTROL_TARGET",
    "SYSTEM_TIME",
    "PARAM_SET",
    "PARAM_REQUEST_READ",
    "PARAM_REQUEST_LIST",
    "REQUEST_DATA_STREAM",
    "SET_MODE",
    "TIMESYNC",
    "MANUAL_CONTROL",
)


class EmulatorTarget:
    """Hostile ground-station traffic into the emulator endpoint (`sitl_plant/endpoint.py`),
    lockstep, in process (no socket): `Emulator._receive_chunk` is the datagram entry point.

    The endpoint guards every message with a broad `except Exception` (it must keep serving),
    which would hide bugs from a fuzzer; the harness wraps the endpoint's `_receive` and the
    personality's `handle` on this instance to record any exception they raise (the
    endpoint's own guard still runs), and reports it as a finding.
    """

    def __init__(self, autopilot: str = "px4", seed: int = 0) -> None:
        from pymavlink.dialects.v20 import ardupilotmega, common

        from sitl_plant.endpoint import Emulator, EmulatorConfig

        self.emu = Emulator(EmulatorConfig(autopilot=autopilot, lockstep=True, seed=seed))
        self.emu.outgoing = []
        names = tuple(
            n for n in self.emu.personality.params.names if n not in LINK_IMPAIRMENT_PARAMS
        )
        self.profile = LinkProfile(
            receiver=VEHICLE,
            sender=GCS,
            focus=EMULATOR_FOCUS,
            param_names=names,
            commands=EMULATOR_COMMANDS,
            extra_ids=(Endpoint(254, 190), Endpoint(255, 1)),
        )
        # ardupilotmega: its extra messages are unknown ids to the emulator's common dialect
        self.factory = FrameFactory(ardupilotmega, self.profile)
        self._mav: Any = common.MAVLink(None, GCS.sysid, GCS.compid)
        self.errors: list[str] = []
        self._wrap()
        self.frames = 0

    def _wrap(self) -> None:
        emu = self.emu
        receive, handle = emu._receive, emu.personality.handle
        errors = self.errors

        def guarded_receive(msg: Any) -> None:
            try:
                receive(msg)
            except Exception:
                errors.append(f"endpoint on {msg.get_type()}: {traceback.format_exc()}")
                raise

        def guarded_handle(msg: Any, t_ns: int) -> None:
            try:
                handle(msg, t_ns)
            except Exception:
                errors.append(f"personality on {msg.get_type()}: {traceback.format_exc()}")
                raise

        emu._receive = guarded_receive  # type: ignore[method-assign]
        emu.personality.handle = guarded_handle  # type: ignore[method-assign]

    def one_input(self, data: bytes) -> int:
        frames = feed_chunks(self.factory, data, self.emu._receive_chunk)
        if self.emu.signing.active:
            # a hostile SETUP_SIGNING set a key, as PX4 and ArduPilot let anyone do on a vehicle
            # without one (sitl_plant/link_signing.py); the genuine sender here does not sign
            self.emu.signing.disable()
        self._raise_errors()
        assert self.emu.outgoing is not None
        self.emu.outgoing.clear()
        self.profile.genuine_clock_us = self.emu.t_ns // 1000
        self.frames += frames
        return frames

    def _raise_errors(self) -> None:
        if self.errors:
            first = self.errors[0]
            self.errors.clear()
            raise Finding(first)

    def genuine_check(self) -> CheckResult:
        """A genuine arm command is still ACKed (any result), and the armed state agrees."""
        assert self.emu.outgoing is not None
        out = self.emu.outgoing
        out.clear()
        hb = self.factory.genuine(self._mav.heartbeat_encode(6, 8, 0, 0, 4, 3))
        arm = self.factory.genuine(
            self._mav.command_long_encode(
                1, 1, MAV_CMD_COMPONENT_ARM_DISARM, 0, 1.0, 0, 0, 0, 0, 0, 0
            )
        )
        acks: list[Any] = []

        def acked() -> bool:
            self.emu._receive_chunk(hb)
            self.emu._receive_chunk(arm)
            acks.extend(
                m
                for m in out
                if m.get_type() == "COMMAND_ACK" and m.command == MAV_CMD_COMPONENT_ARM_DISARM
            )
            return bool(acks)

        budget = tries_for(len(hb) + len(arm))
        tries = _tries(acked, budget)
        self._raise_errors()
        if not tries:
            raise Finding(f"genuine arm command not ACKed after {budget} tries")
        result = int(acks[-1].result)
        if result == 0 and not self.emu.personality.armed:
            raise Finding("arm ACKed ACCEPTED but the vehicle is not armed")
        out.clear()
        return CheckResult(tries, f"result {result}")
