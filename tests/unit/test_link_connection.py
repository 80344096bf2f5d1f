"""Heartbeat binding, commands with ACK/retry, parameter reads, logging hooks (mock vehicle)."""

from __future__ import annotations

import struct
from typing import Any

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from gcs.link import FakeClock, LinkError, MavlinkLink, MockTransport, decode_param_value

V = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)


def px4_heartbeat() -> Any:
    return V.heartbeat_encode(2, 12, 1, 0, 3)


def make(handler: Any) -> tuple[MavlinkLink, MockTransport, FakeClock]:
    clock = FakeClock()
    transport = MockTransport(handler, clock)
    return MavlinkLink(transport, clock=clock), transport, clock


def test_binds_to_the_vehicle_heartbeat_and_ignores_other_gcs() -> None:
    def handler(msg: Any) -> list[Any]:
        if msg.get_type() == "HEARTBEAT":
            gcs = mavlink2.MAVLink(None, srcSystem=254, srcComponent=190)
            return [gcs.heartbeat_encode(6, 8, 0, 0, 0), px4_heartbeat()]
        return []

    link, _, _ = make(handler)
    hb = link.wait_heartbeat(1.0)
    assert hb.autopilot == 12
    assert (link.target_system, link.target_component) == (1, 1)
    assert link.bytewise_param_ints


def test_no_heartbeat_is_a_link_error_after_the_timeout() -> None:
    link, transport, clock = make(lambda m: [])
    start = clock.now_ns
    with pytest.raises(LinkError, match="no vehicle heartbeat within 2 s"):
        link.wait_heartbeat(2.0)
    assert 2.0 <= (clock.now_ns - start) / 1e9 < 2.2
    assert LinkError("x").exit_code == 3
    assert len(transport.sent_of_type("HEARTBEAT")) >= 2  # 1 Hz while waiting


def test_command_is_retried_until_acknowledged() -> None:
    seen: list[int] = []

    def handler(msg: Any) -> list[Any]:
        if msg.get_type() == "COMMAND_LONG":
            seen.append(msg.confirmation)
            if len(seen) == 3:
                return [V.command_ack_encode(msg.command, 0, 0, 0, 255, 190)]
        return []

    link, _, _ = make(handler)
    link.target_system = link.target_component = 1
    result = link.command_long(400, [1.0])
    assert result.accepted
    assert seen == [0, 1, 2]  # confirmation increments on each re-send


def test_command_without_ack_raises_and_in_progress_waits() -> None:
    link, _, _ = make(lambda m: [])
    link.target_system = link.target_component = 1
    with pytest.raises(LinkError, match="no COMMAND_ACK after 4 tries"):
        link.command_long(400, [1.0])

    def slow(msg: Any) -> list[Any]:
        if msg.get_type() == "COMMAND_LONG":
            return [
                V.command_ack_encode(msg.command, 5, 0, 0, 255, 190),
                V.command_ack_encode(msg.command, 4, 0, 0, 255, 190),
            ]
        return []

    link, _, _ = make(slow)
    link.target_system = link.target_component = 1
    result = link.command_long(22)
    assert result.name == "FAILED" and not result.accepted


def test_px4_integer_params_are_decoded_bytewise() -> None:
    as_float = struct.unpack("<f", struct.pack("<i", 8))[0]
    assert decode_param_value(as_float, 6, bytewise_ints=True) == 8.0
    assert decode_param_value(8.0, 6, bytewise_ints=False) == 8.0  # ArduPilot
    assert decode_param_value(0.5, 9, bytewise_ints=True) == 0.5  # REAL32 untouched


def test_read_params_skips_unknown_names() -> None:
    values = {
        "MPC_THR_HOVER": (0.42, 9),
        "COM_OBL_RC_ACT": (struct.unpack("<f", struct.pack("<i", 3))[0], 6),
    }

    def handler(msg: Any) -> list[Any]:
        if msg.get_type() == "PARAM_REQUEST_READ":
            name = msg.param_id
            if name in values:
                v, t = values[name]
                return [V.param_value_encode(name.encode(), v, t, 2, 0)]
        return []

    link, _, _ = make(handler)
    link.target_system = link.target_component = 1
    link.bytewise_param_ints = True
    got = link.read_params(["MPC_THR_HOVER", "COM_OBL_RC_ACT", "NOPE"])
    assert got == {"MPC_THR_HOVER": pytest.approx(0.42), "COM_OBL_RC_ACT": 3.0}


def test_set_param_returns_the_echoed_value() -> None:
    def handler(msg: Any) -> list[Any]:
        if msg.get_type() == "PARAM_SET":
            return [V.param_value_encode(msg.param_id.encode(), msg.param_value, 6, 1, 0)]
        return []

    link, _, _ = make(handler)
    link.target_system = link.target_component = 1
    assert link.set_param("GUID_OPTIONS", 8, 6) == 8.0


def test_every_message_in_and_out_reaches_the_observers() -> None:
    log: list[tuple[str, str, int]] = []
    link, transport, _ = make(lambda m: [px4_heartbeat()] if m.get_type() == "HEARTBEAT" else [])
    link.observers.append(lambda d, t, raw, msg: log.append((d, msg.get_type(), len(raw))))
    link.wait_heartbeat(1.0)
    assert ("out", "HEARTBEAT", len(transport.raw_sent[0])) == log[0]
    assert any(d == "in" and t == "HEARTBEAT" for d, t, _ in log)


def test_garbage_bytes_do_not_break_parsing() -> None:
    link, transport, _ = make(lambda m: [])
    transport.push_bytes(b"garbage\x00\x01\xfe\x02")
    transport.push_bytes(b"\xfd\x09\x00\x00\x00\x01\x01\x00\x00\x00" + b"\xff" * 11)  # bad CRC
    for _ in range(3):
        transport.push(px4_heartbeat())
    msgs = [m for _ in range(5) for m in link.poll(0)]
    assert [m.get_type() for m in msgs][-2:] == ["HEARTBEAT", "HEARTBEAT"]


def test_sequence_gaps_count_as_lost() -> None:
    link, transport, _ = make(lambda m: [])
    link.target_system = link.target_component = 1
    for i in range(5):
        raw = bytes(px4_heartbeat().pack(V))
        V.seq = (V.seq + 1) % 256
        if i == 2:
            continue  # dropped on the way
        transport.push_bytes(raw)
    for _ in range(5):
        link.poll(0)
    assert link.lost == 1 and link.received == 4


def test_reordered_frames_are_not_counted_lost() -> None:
    """A frame overtaken by a later one (jitter; a lockstep marker that jumps a radio's queue)
    is counted lost when its successor arrives and taken back when it comes; a duplicate and a
    frame really lost stay as they are."""
    link, transport, _ = make(lambda m: [])
    link.target_system = link.target_component = 1
    raws = []
    for _ in range(8):
        raws.append(bytes(px4_heartbeat().pack(V)))
        V.seq = (V.seq + 1) % 256
    for i in (0, 3, 1, 2, 2, 4, 6, 7):  # 3 jumps ahead of 1 and 2; 2 twice; 5 never comes
        transport.push_bytes(raws[i])
    for _ in range(8):
        link.poll(0)
    assert link.received == 8 and link.lost == 1


# ------------------------------------------------------------------ lockstep pacing
def lockstep_link(bursts: dict[int, list[int]]) -> MavlinkLink:
    """A link in lockstep against a vehicle that answers tick n (1, 2, ...) with SYSTEM_TIME
    markers stamped at the given vehicle milliseconds (10 ms periods)."""
    ticks = [0]

    def handler(msg: Any) -> list[Any]:
        if msg.get_type() != "SYSTEM_TIME":
            return []
        ticks[0] += 1
        return [V.system_time_encode(0, ms) for ms in bursts.get(ticks[0], [])]

    link, _, _ = make(handler)
    link.tick = lambda: link.send(link.mav.system_time_encode(0, 0))
    link.lockstep_period_ns = 10_000_000
    return link


def test_lockstep_wait_reads_a_tick_up_to_its_marker() -> None:
    link = lockstep_link({1: [10], 2: [20]})
    assert link.tick is not None
    link.tick()
    msgs, answered = link.settle()
    assert answered and [m.time_boot_ms for m in msgs] == [10]
    assert not link.awaiting_tick
    link.tick()
    assert link.awaiting_tick
    msgs, answered = link.settle()
    assert answered and [m.time_boot_ms for m in msgs] == [20]


def test_lockstep_pacing_resynchronises_after_a_late_burst(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Tick 2's burst comes only after tick 3 was sent (a vehicle stalled past the silence
    bound): its marker, stamped one period after tick 1's, must not be taken for tick 3's."""
    import gcs.link.connection as connection

    monkeypatch.setattr(connection, "LOCKSTEP_SILENCE_S", 0.01)
    link = lockstep_link({1: [10], 3: [20, 30]})
    assert link.tick is not None
    link.tick()
    assert link.settle()[1]
    link.tick()
    msgs, answered = link.settle()
    assert not answered and msgs == []  # a missed period, given up
    link.tick()
    msgs, answered = link.settle()
    assert answered and [m.time_boot_ms for m in msgs] == [20, 30]  # read on to tick 3's
