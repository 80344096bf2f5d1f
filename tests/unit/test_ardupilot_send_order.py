"""The emulator's ArduPilot personality sends the streams due at one instant in ArduPilot's order.

ArduPilot (`libraries/GCS_MAVLink/GCS_Common.cpp`): `update_send` sends HEARTBEAT (a
`deferred_message`) before any deferred-message bucket; `set_ap_message_interval` puts the
streams of one interval into one bucket (the first free one for a new interval);
`next_deferred_bucket_message_to_send` sends a bucket lowest `ap_message` id first
(`bucket_message_ids_to_send.first_set()`), and `find_next_bucket_to_send` takes the lower
bucket index of two equally due. `libraries/GCS_MAVLink/ap_message.h`: MSG_HEARTBEAT = 0,
MSG_ATTITUDE_QUATERNION = 2, MSG_SYSTEM_TIME = 25, MSG_LOCAL_POSITION = 49. So at one rate the
attitude goes out before the position, whatever order a ground station asked them in, and the
gcs's pair rule (a LOCAL_POSITION_NED completes a state with the newest ATTITUDE_QUATERNION,
`gcs/link/telemetry.py`) pairs the two of one period. In lockstep the end-of-tick marker
(SYSTEM_TIME) is the emulator's, not ArduPilot's: it goes last, so a tick's burst ends with it.
"""

from __future__ import annotations

from typing import Any

from pymavlink.dialects.v20 import common as mav

from flightdefs.mavlink_ids import MSG_DEBUG_FLOAT_ARRAY
from sitl_plant.endpoint import Emulator, EmulatorConfig
from sitl_plant.personality.ardupilot_send_order import ArduPilotSendOrder

AQ = mav.MAVLINK_MSG_ID_ATTITUDE_QUATERNION
LPN = mav.MAVLINK_MSG_ID_LOCAL_POSITION_NED
ST = mav.MAVLINK_MSG_ID_SYSTEM_TIME
HB = mav.MAVLINK_MSG_ID_HEARTBEAT
GPI = mav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT
MS = 1_000_000


def _emulator(autopilot: str, *, lockstep: bool, noise: bool = False) -> Emulator:
    emu = Emulator(EmulatorConfig(autopilot=autopilot, lockstep=lockstep, noise=noise,
                                  ekf_warmup_s=0.0, boot_uptime_s=1))  # fmt: skip
    emu.outgoing = []
    return emu


def _ask(emu: Emulator, msg_id: int, rate_hz: float) -> None:
    interval_us = 1e6 / rate_hz if rate_hz > 0 else -1.0
    emu.inject(mav.MAVLink_command_long_message(
        1, 1, mav.MAV_CMD_SET_MESSAGE_INTERVAL, 0, msg_id, interval_us, 0, 0, 0, 0, 0,
    ))  # fmt: skip


def _ticks(emu: Emulator, n: int) -> list[list[Any]]:
    """n lockstep ticks (SYSTEM_TIME from the ground station): each tick's burst."""
    assert emu.outgoing is not None
    emu.outgoing.clear()
    bursts = []
    for _ in range(n):
        emu.inject(mav.MAVLink_system_time_message(0, 0))
        bursts.append(list(emu.outgoing))
        emu.outgoing.clear()
    return bursts


def _names(burst: list[Any]) -> list[str]:
    return [m.get_type() for m in burst if m.get_type() != "COMMAND_ACK"]


def test_lockstep_attitude_before_position_of_one_period_and_the_marker_last() -> None:
    emu = _emulator("ardupilot", lockstep=True)
    # as gcs asks them (gcs/flight/pymavlink_port.py): the marker, then position, attitude
    for msg_id in (ST, LPN, AQ, MSG_DEBUG_FLOAT_ARRAY):
        _ask(emu, msg_id, 100.0)
    for burst in _ticks(emu, 5):
        assert _names(burst) == [
            "ATTITUDE_QUATERNION", "LOCAL_POSITION_NED", "DEBUG_FLOAT_ARRAY", "SYSTEM_TIME",
        ]  # fmt: skip
        att, pos, marker = burst[0], burst[1], burst[-1]
        assert att.time_boot_ms == pos.time_boot_ms == marker.time_boot_ms  # one period's


def test_the_gcs_pairs_the_attitude_and_position_of_one_period() -> None:
    """Fed to the gcs's own tracker, each state is the position with its period's attitude."""
    from gcs.link import FakeClock, MavlinkLink, MockTransport
    from gcs.link.telemetry import TelemetryTracker

    emu = _emulator("ardupilot", lockstep=True, noise=True)  # each period's attitude differs
    for msg_id in (ST, LPN, AQ):
        _ask(emu, msg_id, 100.0)
    clock = FakeClock()
    tracker = TelemetryTracker(MavlinkLink(MockTransport(None, clock), clock=clock), None)
    paired = 0
    previous_q: tuple[float, ...] = ()
    for burst in _ticks(emu, 20):
        for msg in burst:
            tracker.handle(msg)
        att = next(m for m in burst if m.get_type() == "ATTITUDE_QUATERNION")
        st = tracker.state
        assert st is not None and round(st.t_s * 1000) == att.time_boot_ms
        q = (att.q1, att.q2, att.q3, att.q4)
        assert max(abs(a - b) for a, b in zip(st.q_ned_frd, q, strict=True)) < 1e-6
        assert q != previous_q
        previous_q = q
        paired += 1
    assert paired == 20


def test_real_time_system_time_goes_at_its_ap_message_place() -> None:
    emu = _emulator("ardupilot", lockstep=False)
    for msg_id in (LPN, ST, AQ, GPI):
        _ask(emu, msg_id, 50.0)
    emu.outgoing.clear()
    emu._advance_to(emu.t_ns + 20 * MS)
    names = _names(emu.outgoing)
    assert names[-4:] == [
        "ATTITUDE_QUATERNION", "GLOBAL_POSITION_INT", "SYSTEM_TIME", "LOCAL_POSITION_NED",
    ]  # fmt: skip


def test_px4_keeps_the_order_asked() -> None:
    """The PX4 personality is unchanged: its streams go in the order they were first asked
    (its default streams first; PX4's own order is not modelled)."""
    emu = _emulator("px4", lockstep=True)
    for msg_id in (ST, LPN, AQ):
        _ask(emu, msg_id, 100.0)
    sent = [m.id for m in _ticks(emu, 3)[-1]]
    assert ST in sent and LPN in sent and AQ in sent
    assert sent == [i for i in emu.personality.streams if i in sent]


def test_buckets_of_different_intervals_go_in_bucket_order() -> None:
    order = ArduPilotSendOrder()
    order.set_interval(LPN, 20 * MS)  # bucket 0
    order.set_interval(AQ, 10 * MS)  # bucket 1
    order.set_interval(ST, 20 * MS)  # joins bucket 0
    assert order.order([AQ, ST, LPN, HB]) == [HB, ST, LPN, AQ]
    # the position moves to the attitude's interval: bucket 1, after the attitude
    order.set_interval(LPN, 10 * MS)
    assert order.order([AQ, ST, LPN]) == [ST, AQ, LPN]
    # bucket 0 freed once empty: the next new interval takes it again, ahead of bucket 1
    order.remove(ST)
    order.set_interval(GPI, 5 * MS)
    assert order.order([AQ, LPN, GPI]) == [GPI, AQ, LPN]


def test_extensions_after_ardupilots_own_and_the_marker_last() -> None:
    order = ArduPilotSendOrder(frozenset({MSG_DEBUG_FLOAT_ARRAY}))
    for msg_id in (ST, MSG_DEBUG_FLOAT_ARRAY, LPN, AQ, mav.MAVLINK_MSG_ID_HIGHRES_IMU):
        order.set_interval(msg_id, 10 * MS)
    got = order.order([ST, MSG_DEBUG_FLOAT_ARRAY, LPN, AQ, mav.MAVLINK_MSG_ID_HIGHRES_IMU], ST)
    assert got == [AQ, LPN, mav.MAVLINK_MSG_ID_HIGHRES_IMU, MSG_DEBUG_FLOAT_ARRAY, ST]
    assert order.order([ST, LPN, AQ]) == [AQ, ST, LPN]  # no marker (real time): ap_message order
