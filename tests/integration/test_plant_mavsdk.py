"""The real MAVSDK (4.x) flies the emulator in real time: connect, arm, take off, Offboard.

MAVSDK runs on the wall clock (0.5 s command timeouts, 20 Hz setpoint re-send), so the emulator
runs free in real time here, not in lockstep.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterator
from typing import Any

import pytest

mavsdk = pytest.importorskip("mavsdk")
from mavsdk import ComponentType, Configuration, Mavsdk  # noqa: E402
from mavsdk.plugins.action import Action  # noqa: E402
from mavsdk.plugins.offboard import Attitude, Offboard  # noqa: E402
from mavsdk.plugins.telemetry import FlightMode, Telemetry  # noqa: E402

from sitl_plant.endpoint import LENIENT_SETTINGS, Emulator, EmulatorConfig  # noqa: E402

pytestmark = pytest.mark.integration


def _until(predicate: Callable[[], bool], timeout_s: float) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.05)
    return False


@pytest.fixture
def session(request: pytest.FixtureRequest) -> Iterator[tuple[Emulator, Any, Any, Any, Any]]:
    autopilot = request.param
    em = Emulator(
        EmulatorConfig(listen="udpin:127.0.0.1:0", autopilot=autopilot, **LENIENT_SETTINGS)
    )
    url = em.start()
    sdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    sdk.add_any_connection(f"udpout://127.0.0.1:{url.rsplit(':', 1)[1]}")
    try:
        system = sdk.first_autopilot(10.0)
        assert system is not None, "MAVSDK did not discover the emulator"
        yield em, system, Telemetry(system), Action(system), Offboard(system)
    finally:
        sdk.destroy()
        em.stop()


def _stream_ran(em: Emulator, min_age_ns: int) -> bool:
    """The emulator has seen an unbroken setpoint stream for at least `min_age_ns`."""
    age = em.personality.setpoint_stream_age_ns()
    return age is not None and age >= min_age_ns


def _fly(
    em: Emulator,
    telemetry: Any,
    action: Any,
    offboard: Any,
    hold: FlightMode,
    min_stream_ns: int,
) -> None:
    action.arm()
    assert _until(telemetry.armed, 3.0)
    action.takeoff()
    assert _until(lambda: em.sim.truth.pos_ned_m[2] < -1.0, 8.0), "no takeoff"
    assert _until(lambda: telemetry.flight_mode() == hold, 5.0)
    offboard.set_attitude(Attitude(0.0, 0.0, 0.0, 0.5))
    # MAVSDK re-sends at 20 Hz; wait (bounded) until the emulator has seen the stream run as
    # long as the autopilot demands before it accepts OFFBOARD (PX4: 1 s)
    assert _until(lambda: _stream_ran(em, min_stream_ns), 5.0), "no setpoint stream"
    offboard.start()
    assert _until(lambda: telemetry.flight_mode() == FlightMode.OFFBOARD, 3.0)
    assert telemetry.armed()
    pv = telemetry.position_velocity_ned()
    assert pv.position.down_m < -0.5
    assert pv.position.down_m == pytest.approx(float(em.sim.truth.pos_ned_m[2]), abs=0.5)
    q = telemetry.attitude_quaternion()
    assert math.isfinite(q.w) and abs(q.w) > 0.9


@pytest.mark.parametrize("session", ["px4"], indirect=True)
def test_mavsdk_px4_connect_arm_takeoff_offboard(
    session: tuple[Emulator, Any, Any, Any, Any],
) -> None:
    em, system, telemetry, action, offboard = session
    assert system.is_connected()
    assert _until(lambda: telemetry.flight_mode() == FlightMode.HOLD, 3.0)
    assert not telemetry.armed()
    _fly(em, telemetry, action, offboard, FlightMode.HOLD, min_stream_ns=1_000_000_000)
    assert em.personality.mode == "OFFBOARD"


@pytest.mark.parametrize("session", ["ardupilot"], indirect=True)
def test_mavsdk_ardupilot_connect_arm_takeoff_offboard(
    session: tuple[Emulator, Any, Any, Any, Any],
) -> None:
    em, system, telemetry, action, offboard = session
    assert system.is_connected()
    # ArduPilot streams nothing until asked; MAVSDK asks through SET_MESSAGE_INTERVAL.
    telemetry.set_rate_position_velocity_ned(20.0)
    telemetry.set_rate_attitude_quaternion(20.0)
    telemetry.set_rate_position(5.0)
    assert _until(lambda: telemetry.flight_mode() == FlightMode.STABILIZED, 3.0)
    # MAVSDK's takeoff switches ArduPilot to GUIDED (shown as OFFBOARD) and sends a relative
    # altitude; ArduPilot's GUIDED keeps holding after the climb.
    _fly(em, telemetry, action, offboard, FlightMode.OFFBOARD, min_stream_ns=0)
    assert em.personality.mode == "GUIDED"


@pytest.mark.parametrize("session", ["px4"], indirect=True)
def test_mavsdk_example_one_set_attitude_then_offboard_start_on_px4(
    session: tuple[Emulator, Any, Any, Any, Any],
) -> None:
    """MAVSDK's own offboard examples send one setpoint and start Offboard at once. PX4's
    commander allows it (`HealthAndArmingChecks/checks/offboardCheck.cpp`: offboard is available
    as soon as a setpoint newer than COM_OF_LOSS_T has arrived), so the emulator must too: no
    COMMAND_DENIED (OffboardError) from start(), OFFBOARD in the heartbeat."""
    em, _system, telemetry, action, offboard = session
    assert _until(lambda: telemetry.flight_mode() == FlightMode.HOLD, 3.0)
    action.arm()
    assert _until(telemetry.armed, 3.0)
    offboard.set_attitude(Attitude(0.0, 0.0, 0.0, 0.05))
    offboard.start()  # raises OffboardError on a COMMAND_DENIED / TEMPORARILY_REJECTED
    assert _until(lambda: telemetry.flight_mode() == FlightMode.OFFBOARD, 3.0)
    assert em.personality.mode == "OFFBOARD" and em.personality.armed
    offboard.stop()
