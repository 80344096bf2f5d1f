"""A plain pymavlink GCS against the emulator over loopback UDP, in lockstep."""

from __future__ import annotations

import itertools
import math
import struct
from collections.abc import Iterator
from typing import Any

import pytest
from pymavlink.dialects.v20 import common as mav

from sitl_plant.endpoint import LENIENT_SETTINGS, Emulator, EmulatorConfig
from sitl_plant.testing import PlantClient

pytestmark = pytest.mark.integration

RATE_HZ = 250
PERIOD_US = 1_000_000 // RATE_HZ


def _start(autopilot: str, **kw: object) -> tuple[Emulator, PlantClient]:
    cfg = EmulatorConfig(
        listen="udpin:127.0.0.1:0",
        autopilot=autopilot,
        lockstep=True,
        lockstep_rate_hz=RATE_HZ,
        **{**LENIENT_SETTINGS, **kw},  # type: ignore[arg-type]
    )
    em = Emulator(cfg)
    client = PlantClient(em.start())
    client.heartbeat()
    assert client.recv("HEARTBEAT", 5.0) is not None
    return em, client


@pytest.fixture
def px4() -> Iterator[tuple[Emulator, PlantClient]]:
    em, client = _start("px4")
    yield em, client
    client.close()
    em.stop()


@pytest.fixture
def ardupilot() -> Iterator[tuple[Emulator, PlantClient]]:
    em, client = _start("ardupilot")
    yield em, client
    client.close()
    em.stop()


def _steps(client: PlantClient, n: int, *, thrust: float | None = 0.5,
           q: tuple[float, ...] = (1.0, 0.0, 0.0, 0.0),
           stamp: str = "ODOMETRY") -> Any:  # fmt: skip
    """Send n setpoints (or SYSTEM_TIME ticks when thrust is None), waiting for each step's
    `stamp` message (ODOMETRY; ArduPilot has none: HIGHRES_IMU)."""
    last = None
    for _ in range(n):
        before = client.last_time_usec
        if thrust is None:
            client.tick()
        else:
            client.attitude_target(q=q, thrust=thrust)
        last = client.wait_time(before + PERIOD_US, stamp)
        assert last is not None, "no telemetry for the new step"
        client.last_time_usec = last.time_usec
    return last


def _odometry_at_lockstep_rate(client: PlantClient) -> None:
    ack = client.set_interval(mav.MAVLINK_MSG_ID_ODOMETRY, RATE_HZ)
    assert ack is not None and ack.result == mav.MAV_RESULT_ACCEPTED
    client.last_time_usec = 0


def _imu_at_lockstep_rate(client: PlantClient) -> None:
    """ArduPilot has no ODOMETRY ("No ap_message for mavlink id (331)"): step on HIGHRES_IMU."""
    ack = client.set_interval(mav.MAVLINK_MSG_ID_HIGHRES_IMU, RATE_HZ)
    assert ack is not None and ack.result == mav.MAV_RESULT_ACCEPTED
    client.last_time_usec = 0


def test_px4_heartbeat_mode_encoding_and_offboard_entry_rules(
    px4: tuple[Emulator, PlantClient],
) -> None:
    em, client = px4
    hb = client.recv("HEARTBEAT", 5.0)
    assert hb.autopilot == mav.MAV_AUTOPILOT_PX4 and hb.type == mav.MAV_TYPE_QUADROTOR
    assert hb.custom_mode == (4 << 16) | (3 << 24)  # AUTO / LOITER (Hold)
    assert hb.get_srcSystem() == 1 and hb.get_srcComponent() == 1
    _odometry_at_lockstep_rate(client)
    assert client.command(400, 1).result == mav.MAV_RESULT_ACCEPTED

    # Offboard before any setpoint, armed: ACKed ACCEPTED (as PX4 main SIH does), but the
    # vehicle stays in HOLD (offboardCheck.cpp: no setpoint newer than COM_OF_LOSS_T): only
    # the HEARTBEAT tells.
    assert client.command(176, 1 | 128, 6).result == mav.MAV_RESULT_ACCEPTED
    client.heartbeat()
    hb = client.recv("HEARTBEAT", 2.0)
    assert hb is not None and hb.custom_mode == (4 << 16) | (3 << 24)
    # After 0.2 s of setpoints the same request switches (heartbeat within 1 s).
    _steps(client, RATE_HZ // 5, thrust=0.45)
    assert client.command(176, 1 | 128, 6).result == mav.MAV_RESULT_ACCEPTED
    client.heartbeat()
    hb = client.recv("HEARTBEAT", 1.0, condition=lambda m: m.custom_mode == 6 << 16)
    assert hb is not None and hb.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED

    # Climb with thrust above hover: the vehicle leaves the ground (truth and telemetry agree).
    odo = _steps(client, RATE_HZ, thrust=0.6)
    assert odo.z < -0.3 and em.sim.truth.pos_ned_m[2] < -0.3
    assert odo.frame_id == mav.MAV_FRAME_LOCAL_NED
    assert odo.child_frame_id == mav.MAV_FRAME_BODY_FRD


def test_px4_offboard_loss_failsafe_after_one_vehicle_second(
    px4: tuple[Emulator, PlantClient],
) -> None:
    em, client = px4
    _odometry_at_lockstep_rate(client)
    client.command(400, 1)
    _steps(client, 300, thrust=0.55)
    assert client.command(176, 1, 6).result == mav.MAV_RESULT_ACCEPTED
    _steps(client, 200, thrust=0.5)
    # Silence (only SYSTEM_TIME ticks): still OFFBOARD just before COM_OF_LOSS_T = 1 s ...
    _steps(client, RATE_HZ - 5, thrust=None)
    assert em.personality.mode == "OFFBOARD"
    # ... and the failsafe (COM_OBL_RC_ACT = 0: position hold) right after it.
    _steps(client, 10, thrust=None)
    assert em.personality.mode == "POSCTL"
    # PX4 `commander/failsafe/framework.cpp` `notifyUser`: "Failsafe activated", CRITICAL (the
    # cause and the action only in the events protocol)
    text = client.seen("STATUSTEXT", lambda m: "Failsafe" in m.text)
    assert text is not None and text.text == "Failsafe activated"
    assert text.severity == mav.MAV_SEVERITY_CRITICAL


def test_px4_param_read_write_uses_bytewise_int_encoding(px4: tuple[Emulator, PlantClient]) -> None:
    _, client = px4
    client.mav.param_request_read_send(1, 1, b"COM_OBL_RC_ACT", -1)
    pv = client.param_value("COM_OBL_RC_ACT")
    assert pv.param_type == mav.MAV_PARAM_TYPE_INT32
    assert struct.unpack("<i", struct.pack("<f", pv.param_value))[0] == 0
    bits = struct.unpack("<f", struct.pack("<i", 4))[0]
    client.mav.param_set_send(1, 1, b"COM_OBL_RC_ACT", bits, mav.MAV_PARAM_TYPE_INT32)
    pv = client.param_value("COM_OBL_RC_ACT")
    assert struct.unpack("<i", struct.pack("<f", pv.param_value))[0] == 4
    client.mav.param_request_read_send(1, 1, b"MPC_THR_HOVER", -1)
    hover = client.param_value("MPC_THR_HOVER")
    assert hover.param_type == mav.MAV_PARAM_TYPE_REAL32
    assert hover.param_value == pytest.approx(0.5, abs=0.01)
    client.mav.param_request_list_send(1, 1)
    first = client.recv("PARAM_VALUE", 2.0)
    assert first.param_count > 20


def test_px4_set_message_interval_250_hz_one_odometry_per_step(
    px4: tuple[Emulator, PlantClient],
) -> None:
    _, client = px4
    _odometry_at_lockstep_rate(client)
    client.drain()
    stamps = []
    for _ in range(50):
        before = client.last_time_usec
        client.attitude_target(thrust=0.3)
        odo = client.wait_time(before + PERIOD_US)
        stamps.append(odo.time_usec)
        client.last_time_usec = odo.time_usec
    diffs = {b - a for a, b in itertools.pairwise(stamps)}
    assert diffs == {PERIOD_US}
    assert sum(1 for m in client.drain() if m.get_type() == "ODOMETRY") == 0


def test_lockstep_is_deterministic() -> None:
    runs = []
    for _ in range(2):
        em, client = _start("px4", noise=True, seed=3)
        try:
            _odometry_at_lockstep_rate(client)
            client.command(400, 1)
            _steps(client, 300, thrust=0.55)
            client.command(176, 1, 6)
            roll = 0.1
            q = (math.cos(roll / 2), math.sin(roll / 2), 0.0, 0.0)
            _steps(client, 100, thrust=0.55, q=q)
            runs.append([(m.time_usec, m.x, m.y, m.z, tuple(m.q)) for m in client.received
                         if m.get_type() == "ODOMETRY"])  # fmt: skip
        finally:
            client.close()
            em.stop()
    assert runs[0] == runs[1] and len(runs[0]) >= 400


def test_ardupilot_ignores_attitude_targets_outside_guided(
    ardupilot: tuple[Emulator, PlantClient],
) -> None:
    em, client = ardupilot
    hb = client.recv("HEARTBEAT", 5.0)
    assert hb.autopilot == mav.MAV_AUTOPILOT_ARDUPILOTMEGA and hb.custom_mode == 0
    _imu_at_lockstep_rate(client)
    assert client.command(400, 1).result == mav.MAV_RESULT_ACCEPTED  # armed in STABILIZE
    client.drain()
    _steps(client, 200, thrust=1.0, stamp="HIGHRES_IMU")  # outside GUIDED: dropped silently
    assert em.sim.truth.pos_ned_m[2] == pytest.approx(0.0, abs=0.01)
    assert em.personality.setpoint_silence_ns() is None
    assert not [m for m in client.drain() if m.get_type() in ("COMMAND_ACK", "STATUSTEXT")]
    assert client.command(176, 1, 4).result == mav.MAV_RESULT_ACCEPTED
    _steps(client, 250, thrust=0.7, stamp="HIGHRES_IMU")  # climb rate: 0.7 -> +1 m/s
    assert em.sim.truth.pos_ned_m[2] < -0.5


@pytest.mark.parametrize("options", [0, 8])
def test_ardupilot_guid_options_thrust_semantics(options: int) -> None:
    em, client = _start("ardupilot", params=(("GUID_OPTIONS", float(options)),))
    try:
        _imu_at_lockstep_rate(client)
        client.command(176, 1, 20)  # GUIDED_NOGPS
        assert client.command(400, 1).result == mav.MAV_RESULT_ACCEPTED
        _steps(client, 2 * RATE_HZ, thrust=0.7, stamp="HIGHRES_IMU")
        vz_up = -float(em.sim.truth.vel_ned_m_s[2])
        if options == 0:  # climb rate (0.7 - 0.5) * 2 * WPNAV_SPEED_UP 2.5 m/s = 1 m/s
            assert vz_up == pytest.approx(1.0, abs=0.15)
        else:  # thrust 0.7 of 2 m g: accelerates upward at ~0.4 g
            assert vz_up > 4.0
    finally:
        client.close()
        em.stop()
