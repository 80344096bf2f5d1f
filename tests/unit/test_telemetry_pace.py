"""`--pace telemetry` at the port (mock vehicle, fake link clock): what completes a state, and
the watchdog deadline that wakes the loop when none comes.

ArduPilot sends the state as two messages, both asked at one interval, so they share one of its
deferred-message buckets, sent lowest `ap_message` id first (`libraries/GCS_MAVLink/
GCS_Common.cpp`, `next_deferred_bucket_message_to_send`: `bucket_message_ids_to_send.
first_set()`; `libraries/GCS_MAVLink/ap_message.h`: MSG_ATTITUDE_QUATERNION = 2 before
MSG_LOCAL_POSITION = 49). So LOCAL_POSITION_NED is the second of each pair and completes the
state (gcs/link/telemetry.py), with the attitude sent just before it. Each message stamps its
own `AP_HAL::millis()`, so the two `time_boot_ms` may differ when the bucket's pass crosses a
millisecond: the rule does not ask them to match.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from gcs.autopilot import AutopilotKind
from gcs.flight import FlightConfig
from gcs.flight.config import STATE_GAP_INTERVALS
from gcs.flight.ports import SetpointCommand
from gcs.flight.pymavlink_port import PymavlinkPort
from gcs.flightlog import FlightLogWriter
from gcs.link import FakeClock, MavlinkLink, MockTransport
from gcs.mission import DEFAULT_MISSION, load_mission
from gcs.types import AttitudeThrustSetpoint

V = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
RATE_HZ = 100.0
PERIOD_NS = 10_000_000
MAV_AUTOPILOT_ARDUPILOTMEGA = 3
MAV_TYPE_QUADROTOR = 2


def attitude(t_ms: int, q: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0)) -> Any:
    return V.attitude_quaternion_encode(t_ms, *q, 0.0, 0.0, 0.1)


def position(t_ms: int, north_m: float = 0.0) -> Any:
    return V.local_position_ned_encode(t_ms, north_m, 0.0, -1.0, 0.0, 0.0, 0.0)


@pytest.fixture
def port(tmp_path: Path) -> Any:
    clock = FakeClock()
    transport = MockTransport(None, clock)
    link = MavlinkLink(transport, clock=clock)
    mission = load_mission(DEFAULT_MISSION)
    config = FlightConfig(mission=mission, rate_hz=RATE_HZ, pace="telemetry")
    log = FlightLogWriter(tmp_path / "f.mcap")
    p = PymavlinkPort(link, config, log)
    transport.push(V.heartbeat_encode(MAV_TYPE_QUADROTOR, MAV_AUTOPILOT_ARDUPILOTMEGA, 1, 4, 3))
    p.connect(1.0)
    p.bind(AutopilotKind.ARDUPILOT)
    p.wait_tick()  # the first wake-up: the watchdog deadline from now (no state yet)
    assert p.tel.state is None and p.state_missing_ticks == 1
    yield p, transport, clock
    log.close()


def test_the_position_after_its_attitude_completes_an_ardupilot_state(port: Any) -> None:
    p, transport, clock = port
    q = (0.9950041652780258, 0.0, 0.0, 0.09983341664682815)  # 0.2 rad of yaw
    transport.push(attitude(1000, q))
    transport.push(position(1000, north_m=2.0))
    t0 = clock.now_ns
    assert p.wait_tick() == 0.0  # woken by the state, not by a deadline
    assert clock.now_ns == t0  # no wait: both were queued
    st = p.tel.state
    assert st is not None and st.t_s == 1.0 and st.pos_ned_m[0] == 2.0
    assert st.q_ned_frd[3] == pytest.approx(q[3])  # the pair's attitude
    assert p.state_missing_ticks == 0

    # an attitude alone completes nothing: the loop wakes on the watchdog deadline
    transport.push(attitude(1010))
    t1 = clock.now_ns
    lateness_s = p.wait_tick()
    assert lateness_s >= 0.0
    assert clock.now_ns - t1 == round(STATE_GAP_INTERVALS * PERIOD_NS)
    assert p.state_missing_ticks == 1 and p.tel.state.t_s == 1.0
    # still none: one period later, then every period (the deadline loop)
    t2 = clock.now_ns
    p.wait_tick()
    assert clock.now_ns - t2 == PERIOD_NS and p.state_missing_ticks == 2

    # the position arrives: a state, with the attitude that came before it
    transport.push(position(1011, north_m=2.5))
    assert p.wait_tick() == 0.0
    assert p.state_missing_ticks == 0
    assert p.tel.state.t_s == pytest.approx(1.011) and p.tel.state.pos_ned_m[0] == 2.5


def test_a_burst_of_states_wakes_the_loop_once_on_the_newest(port: Any) -> None:
    p, transport, _ = port
    for k in range(3):  # a link that held three pairs back delivers them together
        transport.push(attitude(2000 + 10 * k))
        transport.push(position(2000 + 10 * k, north_m=float(k)))
    assert p.wait_tick() == 0.0
    assert p.tel.state.t_s == pytest.approx(2.02) and p.tel.state.pos_ned_m[0] == 2.0
    before = p.tel.updates
    p.wait_tick()  # nothing new queued: a missing state, not the burst again
    assert p.tel.updates == before and p.state_missing_ticks == 1


def test_a_datagram_of_unread_ids_does_not_end_the_drain(port: Any) -> None:
    """PX4 sends one message a datagram (`src/modules/mavlink/mavlink_main.cpp`,
    `Mavlink::send_packet`: one `sendto` a message), its ATTITUDE stream among them. The link
    reads only the ids it uses, so such a datagram hands out no message; the drain after a
    state must still read on to the newer state queued behind it, or the step runs on a state
    one period old."""
    p, transport, _ = port
    transport.push(attitude(3000))
    transport.push(position(3000, north_m=1.0))
    transport.push(V.attitude_encode(3005, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0))  # an id nobody reads
    transport.push(attitude(3010))
    transport.push(position(3010, north_m=2.0))
    assert p.wait_tick() == 0.0
    assert p.tel.state.t_s == pytest.approx(3.01) and p.tel.state.pos_ned_m[0] == 2.0


def test_the_hold_sends_the_newest_setpoint_again(port: Any) -> None:
    p, transport, _ = port
    assert not p.hold_setpoint()  # nothing sent yet: nothing to hold
    link = p.link
    sp = link.mav.set_attitude_target_encode(
        1234, 1, 1, 0, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.1, 0.6
    )
    p.send_setpoint(sp)
    assert p.hold_setpoint()
    sent = transport.sent_of_type("SET_ATTITUDE_TARGET")
    assert len(sent) == 2 and p.setpoints_held == 1
    assert sent[0].to_dict() == sent[1].to_dict()  # the same setpoint, a new frame
    assert sent[0].get_seq() != sent[1].get_seq()


def test_the_cli_default_pace_is_the_flight_cores() -> None:
    import argparse

    from gcs.commands.fly import add_arguments
    from gcs.flight.config import DEFAULT_PACE

    parser = argparse.ArgumentParser()
    add_arguments(parser)
    assert parser.parse_args([]).pace == DEFAULT_PACE  # hard-coded there for a light --help
    assert f"default {DEFAULT_PACE}" in " ".join(parser.format_help().split())
    assert FlightConfig(mission=load_mission(DEFAULT_MISSION), rate_hz=RATE_HZ).pace == (
        DEFAULT_PACE
    )


def test_the_hold_repacks_the_flights_setpoint_with_a_new_sequence_number(port: Any) -> None:
    """The flight's own setpoint (validated arguments, packed into the preallocated frame):
    the hold sends the same setpoint again in a new frame, and both are logged."""
    p, transport, _ = port
    cmd = SetpointCommand(
        AttitudeThrustSetpoint(np.array([1.0, 0.0, 0.0, 0.0]), np.array([0.0, 0.0, 0.1]), 5.0),
        0.6, None, 0.0,
    )  # fmt: skip
    encoded = p.encode_setpoint(cmd)
    p.send_setpoint(encoded)
    assert p.hold_setpoint()
    sent = transport.sent_of_type("SET_ATTITUDE_TARGET")
    assert len(sent) == 2 and sent[0].to_dict() == sent[1].to_dict()
    assert sent[0].get_seq() != sent[1].get_seq()
    assert sent[0].thrust == pytest.approx(0.6) and sent[0].type_mask == 0  # ArduPilot: all rates
