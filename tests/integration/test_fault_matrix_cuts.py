"""Link cuts of 0.3, 0.9, 1.5, 3.5 and 6 s (issue 14): the vehicle's failsafes fire at the
documented times, and what the gcs does when the link goes.

Vehicle side, lockstep (exact vehicle time), the whole link cut (both directions, the
emulator's `cuts_ns`) while a scripted GCS streams setpoints over loopback UDP:

- PX4 (`src/modules/commander/HealthAndArmingChecks/checks/offboardCheck.cpp`): the offboard
  signal is lost once `now >= offboard_control_mode.timestamp + COM_OF_LOSS_T` (default 1 s);
  `failsafe/failsafe.cpp` `checkModeFallback` then takes the COM_OBL_RC_ACT action (default 0,
  Position mode; the emulator flies it as position hold, having no RC), `cannotBeDeferred()`:
  no COM_FAIL_ACT_T delay. So a cut shorter than 1 s changes nothing; a longer one fails safe
  1 s after the last setpoint that got through, within one autopilot loop.
- ArduPilot (`ArduCopter/mode_guided.cpp` `angle_control_run`: `tnow - update_time_ms >
  get_timeout_ms()`, `get_timeout_ms() = MAX(GUID_TIMEOUT, 0.1) * 1000`, GUID_TIMEOUT default
  3 s in `ArduCopter/Parameters.cpp`): 3 s after the last attitude target the vehicle levels
  (attitude target reset, climb rate 0), in GUIDED, without a STATUSTEXT.

Each within 0.1 s of vehicle time (the emulator checks every 4 ms). The gcs side, whole loop in
real time (a lockstep GCS cannot see a cut end: its vehicle's clock stops with the answers):
tests/slow/test_fault_matrix_cuts_long.py, with the strict xfails of what is missing.
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterator
from typing import Any

import pytest
from pymavlink.dialects.v20 import common as mav

from sitl_plant.endpoint import LENIENT_SETTINGS, Emulator, EmulatorConfig
from sitl_plant.link_impairment import ImpairmentConfig
from sitl_plant.testing import PlantClient

pytestmark = pytest.mark.integration

RATE_HZ = 100
PERIOD_NS = 1_000_000_000 // RATE_HZ
CUT_AT_S = 3.0  # vehicle s after the emulator's start: in OFFBOARD / GUIDED by then
CUTS_S = (0.3, 0.9, 1.5, 3.5, 6.0)
TOLERANCE_S = 0.1
COM_OF_LOSS_T_S = 1.0
GUID_TIMEOUT_S = 3.0
ROLL_RAD = 0.1  # ArduPilot: a tilted target, so that "levelled" is visible


class CutSession:
    """A lockstep emulator with both directions cut for `cut_s` from CUT_AT_S, driven tick by
    tick over loopback; the vehicle is read in-process after each tick has been served (the
    answers are lost during the cut, so the sync is the emulator's own step counter)."""

    def __init__(self, autopilot: str, cut_s: float) -> None:
        cut = ((round(CUT_AT_S * 1e9), round((CUT_AT_S + cut_s) * 1e9)),)
        link = ImpairmentConfig(cuts_ns=cut)
        params = (("GUID_OPTIONS", 8.0),) if autopilot == "ardupilot" else ()
        self.em = Emulator(EmulatorConfig(
            listen="udpin:127.0.0.1:0", autopilot=autopilot, lockstep=True,
            lockstep_rate_hz=RATE_HZ, uplink=link, downlink=link, params=params,
            **LENIENT_SETTINGS,
        ))  # fmt: skip
        self.t0_ns = self.em.t_ns
        self.client = PlantClient(self.em.start())
        self.ticks = 0
        self.timeline: list[tuple[float, str, float]] = []  # (vehicle s, mode, target roll)

    def close(self) -> None:
        self.client.close()
        self.em.stop()

    def elapsed_s(self) -> float:
        return (self.em.t_ns - self.t0_ns) / 1e9

    def _served(self) -> None:
        deadline = time.monotonic() + 10.0
        while self.em.stats.lockstep_steps < self.ticks:
            if time.monotonic() > deadline:
                raise AssertionError("the emulator stopped serving ticks")
            time.sleep(0.0002)
        self.client.drain()  # keep the socket empty (what the vehicle says is kept)
        target = self.em.personality.msg_attitude_target()
        w, x = float(target.q[0]), float(target.q[1])
        self.timeline.append((self.elapsed_s(), self.em.personality.mode, 2 * math.atan2(x, w)))

    def setpoint(self, thrust: float, roll_rad: float = 0.0) -> None:
        """One tick carrying an attitude setpoint (lost in the cut, the tick is not)."""
        q = [math.cos(roll_rad / 2), math.sin(roll_rad / 2), 0.0, 0.0]
        self.client.attitude_target(q=q, thrust=thrust, type_mask=0b111)
        self.ticks += 1
        self._served()

    def command(self, command: int, *params: float) -> None:
        """A command before the cut (answered at once, no tick)."""
        ack = self.client.command(command, *params)
        assert ack is not None and ack.result == mav.MAV_RESULT_ACCEPTED, (command, ack)


@pytest.fixture
def sessions() -> Iterator[list[CutSession]]:
    made: list[CutSession] = []
    yield made
    for s in made:
        s.close()


def first_change(timeline: list[tuple[float, str, float]], after_s: float,
                 pred: Any) -> float | None:  # fmt: skip
    return next((t for t, mode, roll in timeline if t > after_s and pred(mode, roll)), None)


def last_setpoint_before_cut_s() -> float:
    """The vehicle time of the last tick served before the cut window starts."""
    return CUT_AT_S - PERIOD_NS / 1e9


@pytest.mark.parametrize("cut_s", CUTS_S)
def test_px4_offboard_loss_fires_com_of_loss_t_after_the_last_setpoint(
    cut_s: float, sessions: list[CutSession]
) -> None:
    s = CutSession("px4", cut_s)
    sessions.append(s)
    s.client.heartbeat()
    assert s.client.recv("HEARTBEAT", 5.0) is not None
    s.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    while s.elapsed_s() < 1.5:
        s.setpoint(0.6)  # > 1 s of stream: OFFBOARD becomes available
    s.command(mav.MAV_CMD_DO_SET_MODE, 1 | 128, 6)
    while s.elapsed_s() < CUT_AT_S + cut_s + 2.0:
        s.setpoint(0.5)  # the GCS keeps streaming through the cut and after it
    fired = first_change(s.timeline, CUT_AT_S - 0.5, lambda mode, _: mode != "OFFBOARD")
    if cut_s < COM_OF_LOSS_T_S:
        assert fired is None, s.timeline[-1]  # silence shorter than COM_OF_LOSS_T: nothing
        return
    expected = last_setpoint_before_cut_s() + COM_OF_LOSS_T_S
    assert fired is not None and abs(fired - expected) <= TOLERANCE_S, (fired, expected)
    assert s.em.personality.mode == "POSCTL"  # COM_OBL_RC_ACT 0, kept after the link is back
    # the failsafe's STATUSTEXT went into the cut (lost, as on a real link); the GCS learns the
    # mode from the first HEARTBEAT after it
    texts = [m.text for m in s.client.received if m.get_type() == "STATUSTEXT"]
    assert not any("Failsafe" in t for t in texts)
    beats = [m for m in s.client.received if m.get_type() == "HEARTBEAT" and m.autopilot != 8]
    assert beats[-1].custom_mode == 3 << 16  # POSCTL


@pytest.mark.parametrize("cut_s", CUTS_S)
def test_ardupilot_guid_timeout_levels_guid_timeout_after_the_last_setpoint(
    cut_s: float, sessions: list[CutSession]
) -> None:
    s = CutSession("ardupilot", cut_s)
    sessions.append(s)
    s.client.heartbeat()
    assert s.client.recv("HEARTBEAT", 5.0) is not None
    s.command(mav.MAV_CMD_DO_SET_MODE, 1, 4)  # GUIDED
    s.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    while s.elapsed_s() < CUT_AT_S + cut_s:
        s.setpoint(0.45, ROLL_RAD)  # tilted target, climbing slowly (GUID_OPTIONS bit 3)
    end_of_cut = s.elapsed_s()
    for _ in range(20):
        s.setpoint(0.45, ROLL_RAD)  # the stream resumes after the cut
    levelled = first_change(s.timeline, CUT_AT_S - 0.5, lambda _, roll: abs(roll) < 1e-6)
    assert all(mode == "GUIDED" for _, mode, _ in s.timeline)  # never a mode change
    if cut_s <= GUID_TIMEOUT_S:
        assert levelled is None  # shorter than GUID_TIMEOUT: the last target is flown
        return
    expected = last_setpoint_before_cut_s() + GUID_TIMEOUT_S
    assert levelled is not None and abs(levelled - expected) <= TOLERANCE_S, (levelled, expected)
    # a fresh target after the cut is flown again (ArduPilot has no latch on the timeout)
    assert abs(s.timeline[-1][2] - ROLL_RAD) < 1e-6 and s.timeline[-1][0] > end_of_cut
