"""TIMESYNC clock mapping."""

from __future__ import annotations

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from gcs.link import FakeClock, MavlinkLink, MockTransport, TimesyncEstimator

VEHICLE_OFFSET_NS = 7_000_000_000  # vehicle clock = local clock + 7 s


def test_symmetric_exchange_recovers_the_offset() -> None:
    est = TimesyncEstimator()
    sent, rtt = 1_000_000_000, 4_000_000
    est.add_reply(sent + rtt // 2 + VEHICLE_OFFSET_NS, sent, sent + rtt)
    assert est.offset_ns == VEHICLE_OFFSET_NS
    assert est.rtt_ns == rtt
    assert est.to_vehicle_ns(5) == 5 + VEHICLE_OFFSET_NS
    assert est.to_local_ns(est.to_vehicle_ns(123)) == 123


def test_smallest_round_trip_wins() -> None:
    est = TimesyncEstimator()
    # a delayed (queued) reply on the way back biases the offset; the fast one is trusted
    est.add_reply(1_000 + 1_000_000 + VEHICLE_OFFSET_NS, 1_000, 1_000 + 30_000_000)
    est.add_reply(50_000_000 + 500_000 + VEHICLE_OFFSET_NS, 50_000_000, 51_000_000)
    assert est.rtt_ns == 1_000_000
    assert est.offset_ns == VEHICLE_OFFSET_NS


def test_implausible_replies_are_rejected() -> None:
    est = TimesyncEstimator()
    assert est.add_reply(0, 10, 20) is None  # tc1 = 0 is a request, not a reply
    assert est.add_reply(5, 100, 50) is None  # negative round trip
    assert est.add_reply(5, 0, 5_000_000_000) is None  # > 1 s round trip
    assert not est.valid and est.rejected == 3


def test_link_answers_requests_and_maps_the_vehicle_clock() -> None:
    clock = FakeClock()
    vehicle = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)

    def handler(msg: object) -> list[object]:
        if getattr(msg, "get_type", lambda: "")() == "TIMESYNC" and msg.tc1 == 0:  # type: ignore[attr-defined]
            clock.advance(1_000_000)  # 1 ms each way
            reply = vehicle.timesync_encode(clock.now_ns + VEHICLE_OFFSET_NS, msg.ts1)  # type: ignore[attr-defined]
            clock.advance(1_000_000)
            return [reply]
        return []

    transport = MockTransport(handler, clock)
    link = MavlinkLink(transport, clock=clock)
    link.target_system, link.target_component = 1, 1
    assert link.sync_clock(exchanges=3)
    assert link.timesync.offset_ns == VEHICLE_OFFSET_NS
    assert link.timesync.rtt_ns == 2_000_000
    # a request from the vehicle gets our clock back with its ts1 echoed
    transport.push(vehicle.timesync_encode(0, 42))
    link.poll(0.0)
    answer = transport.sent_of_type("TIMESYNC")[-1]
    assert answer.ts1 == 42 and answer.tc1 == clock.now_ns
