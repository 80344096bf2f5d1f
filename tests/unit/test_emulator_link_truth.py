"""Serial-radio bandwidth, the opt-in ground-truth stream and battery sag."""

from __future__ import annotations

import math

import numpy as np
import pytest
from personality_helpers import command_result, make_emulator, run_for, sent
from pymavlink.dialects.v20 import common as mav

from sitl_plant.endpoint import Emulator
from sitl_plant.link_impairment import ImpairedLink, ImpairmentConfig


def test_a_radio_link_serialises_packets_and_drops_at_its_full_queue() -> None:
    link: ImpairedLink[int] = ImpairedLink(
        ImpairmentConfig(bandwidth_bytes_s=5760.0, queue_bytes=200), seed=0
    )
    for i in range(10):  # 10 x 100 bytes offered at once
        link.submit(i, 0, 100)
    # 100 bytes take 17.36 ms at 5760 B/s; three fit (one on the air, 200 bytes queued).
    assert link.stats.overflowed == 7
    times = []
    t = 0
    while link.next_due_ns() is not None:
        t = link.next_due_ns() or t
        times.append((t, link.pop_due(t)))
    assert [p for _, ps in times for p in ps] == [0, 1, 2]
    per_packet = 100 / 5760 * 1e9
    assert [t for t, _ in times] == [pytest.approx(k * per_packet, abs=k) for k in (1, 2, 3)]


def _bytes_delivered(em: Emulator, seconds: float) -> int:
    run_for(em, seconds)
    return em.downlink.stats.delivered_bytes


def test_at_57600_baud_px4s_default_streams_do_not_fit_and_get_dropped() -> None:
    radio = ImpairmentConfig(bandwidth_bytes_s=5760.0)
    em = make_emulator("px4", downlink=radio)
    delivered = _bytes_delivered(em, 5.0)
    assert delivered <= 5.0 * 5760 + radio.queue_bytes
    assert delivered > 0.95 * 5.0 * 5760  # the radio is kept full
    assert em.downlink.stats.overflowed > 100
    again = make_emulator("px4", downlink=radio)
    assert _bytes_delivered(again, 5.0) == delivered  # lockstep-deterministic


def test_sim_truth_streams_only_when_asked_and_carries_the_true_state() -> None:
    em = make_emulator("px4", hardened=True, ekf_warmup_s=0.0, estimator_error=True)
    run_for(em, 1.0)
    assert not sent(em, "DEBUG_FLOAT_ARRAY")  # real autopilots never send it unasked
    assert command_result(em, mav.MAV_CMD_SET_MESSAGE_INTERVAL, 350, 20_000) == 0  # 50 Hz
    run_for(em, 1.0)
    arrays = sent(em, "DEBUG_FLOAT_ARRAY")
    assert len(arrays) == 50
    last = arrays[-1]
    assert last.name == "SIM_TRUTH" and last.time_usec == em.personality.t_ns // 1000  # type: ignore[attr-defined]
    truth = em.sim.truth
    want = np.concatenate(
        [truth.pos_ned_m, truth.vel_ned_m_s, truth.q_ned_frd, truth.omega_frd_rad_s]
    )
    assert np.allclose(last.data[:13], want, atol=1e-6)  # type: ignore[attr-defined]
    assert np.allclose(last.data[13:], 0.0)  # type: ignore[attr-defined]
    # The published estimate differs from it (estimator errors on).
    odo = sent(em, "ODOMETRY")[-1]
    assert math.hypot(odo.x - truth.pos_ned_m[0], odo.y - truth.pos_ned_m[1]) > 0.01  # type: ignore[attr-defined]
    ap = make_emulator("ardupilot", hardened=True)
    assert command_result(ap, mav.MAV_CMD_SET_MESSAGE_INTERVAL, 350, 20_000) == 0  # extension
    run_for(ap, 0.1)
    assert sent(ap, "DEBUG_FLOAT_ARRAY")


def test_battery_sag_takes_thrust_per_command_over_armed_time_uncompensated() -> None:
    em = make_emulator(
        "px4", ekf_warmup_s=0.0, battery_sag_pct_per_min=5.0, params=(("COM_DISARM_PRFLT", -1.0),)
    )
    p = em.personality
    full = p.thrust_n(0.5)
    run_for(em, 60.0)  # disarmed: no sag
    assert p.thrust_n(0.5) == pytest.approx(full)
    assert command_result(em, mav.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0
    run_for(em, 120.0)  # armed on the ground for 2 min (auto-disarm off)
    assert p.armed
    minutes = p._armed_time_ns / 60e9
    assert minutes == pytest.approx(2.0, abs=0.05)
    assert p.thrust_n(0.5) == pytest.approx(full * (1.0 - 0.05 * minutes), rel=1e-6)
    assert p.params.get("MC_BAT_SCALE_EN") == 0  # PX4 does not compensate by default
    status = sent(em, "SYS_STATUS")[-1]
    assert status.battery_remaining == round(100 * (1.0 - 0.05 * minutes))  # type: ignore[attr-defined]
    assert status.voltage_battery < 16200  # type: ignore[attr-defined]


def test_an_express_marker_jumps_the_radio_queue_with_its_bytes_charged() -> None:
    """Lockstep markers (sitl_plant/link_impairment.py): an express frame behind a full queue
    leaves at once and is not dropped, but the transmitter is busy for its air time after the
    frames already queued, so the frames behind it are delayed exactly as if it had queued."""
    per_100_ns = math.ceil(100 * 1e9 / 5760.0)
    link: ImpairedLink[str] = ImpairedLink(
        ImpairmentConfig(bandwidth_bytes_s=5760.0, queue_bytes=200), seed=0
    )
    for i in range(3):
        link.submit(f"t{i}", 0, 100)  # one on the air, two queued: the queue is full
    link.submit("marker", 0, 100, express=True)
    link.submit("t3", 0, 100)  # behind a full queue: dropped
    assert link.pop_due(0) == ["marker"]
    assert link.stats.overflowed == 1
    link.submit("t4", 4 * per_100_ns, 100)  # the marker's air time came after t2's
    assert link.next_due_ns() == per_100_ns
    order = []
    while (due := link.next_due_ns()) is not None:
        order.extend((p, due) for p in link.pop_due(due))
    assert order == [("t0", per_100_ns), ("t1", 2 * per_100_ns), ("t2", 3 * per_100_ns),
                     ("t4", 5 * per_100_ns)]  # fmt: skip
    lossy: ImpairedLink[str] = ImpairedLink(
        ImpairmentConfig(bandwidth_bytes_s=5760.0, cut=True), seed=0
    )
    lossy.submit("marker", 0, 100, express=True)
    assert lossy.pop_due(10**12) == [] and lossy.stats.lost == 1  # a cut still loses it


def test_lockstep_over_a_full_radio_every_tick_ends_with_its_marker() -> None:
    """PX4's unasked streams keep a 57600 baud radio full, yet the SYSTEM_TIME a lockstep GCS
    streams at the tick rate leaves at the end of its own tick, every tick (it is what the GCS
    waits for before the next tick), while the telemetry still gets no more than the radio's
    bandwidth. Without the express path the marker would wait ~0.35 s behind the queue."""
    radio = ImpairmentConfig(bandwidth_bytes_s=5760.0)
    em = make_emulator("px4", downlink=radio)
    period_ns = em.config.lockstep_period_ns
    assert command_result(em, mav.MAV_CMD_SET_MESSAGE_INTERVAL, 2, period_ns / 1000) == 0
    run_for(em, 1.0)  # the queue fills
    delivered: list[tuple[int, bytes]] = []
    pop_due = em.downlink.pop_due

    def spy(now_ns: int) -> list[bytes]:
        out = pop_due(now_ns)
        delivered.extend((now_ns, p) for p in out)
        return out

    em.downlink.pop_due = spy  # type: ignore[method-assign]
    parser = mav.MAVLink(None)
    bytes_before = em.downlink.stats.delivered_bytes
    ticks = 200
    for _ in range(ticks):
        em.step()
        markers = [(t, m) for t, p in delivered for m in parser.parse_buffer(p) or []
                   if m.get_type() == "SYSTEM_TIME"]  # fmt: skip
        delivered.clear()
        assert len(markers) == 1
        t_ns, marker = markers[0]
        assert t_ns == em.t_ns and marker.time_boot_ms == em.t_ns // 1_000_000
    sent_bytes = em.downlink.stats.delivered_bytes - bytes_before
    assert sent_bytes <= ticks * period_ns * 1e-9 * 5760.0 + radio.queue_bytes
    assert em.downlink.stats.overflowed > 100  # still over budget: the radio drops
