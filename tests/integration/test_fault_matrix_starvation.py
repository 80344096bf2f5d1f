"""CPU starvation, the emulator half (issue 14): a real-time emulator that the host starves
keeps its vehicle clock on the wall clock, as a real vehicle's clock does, and catches the
backlog up period by period, reading the link in between.

Before: a stall of more than 0.5 s made the emulator restart its clock from where it stopped
(vehicle time silently lost against the wall), which put every client's TIMESYNC mapping off by
the stall (the gcs took 0.4-1 s old states for fresh ones: the embedded `gcs fly` beside four
busy processes aborted on the tracking error) and left setpoints that arrived during a stall
waiting until the whole backlog was integrated. Now only a stall longer than REALTIME_REBASE_S
(a debugger, a suspended laptop) holds the clock, and it says so in a STATUSTEXT.

The whole flight beside 2, 4 and 8 busy processes: tests/slow/test_fault_matrix_starvation_long.py.
"""

from __future__ import annotations

import time
from collections.abc import Iterator

import pytest
from pymavlink.dialects.v20 import common as mav

from sitl_plant import endpoint
from sitl_plant.endpoint import LENIENT_SETTINGS, Emulator, EmulatorConfig

pytestmark = pytest.mark.integration

STALL_S = 0.8


@pytest.fixture
def emulator() -> Iterator[Emulator]:
    emu = Emulator(EmulatorConfig(listen="udpin:127.0.0.1:0", **LENIENT_SETTINGS))
    yield emu
    emu.stop()


def stall_once(emu: Emulator, after_s: float, stall_s: float) -> None:
    """Block the emulator's own loop once, `after_s` vehicle seconds in (what a starved
    process sees: no CPU for `stall_s`)."""
    pers = emu.personality
    original = pers.on_time
    start_ns = emu.t_ns
    done = [False]

    def on_time(t_ns: int) -> None:
        original(t_ns)
        if not done[0] and t_ns - start_ns >= after_s * 1e9:
            done[0] = True
            time.sleep(stall_s)

    pers.on_time = on_time  # type: ignore[method-assign]


def lag_after(emu: Emulator, wall_s: float) -> float:
    """Serve for at least `wall_s` of wall time, then until the backlog is caught up (at most
    5 s more: a loaded host catches up slowly); returns wall minus vehicle time elapsed (s)."""
    emu.outgoing = []
    v0 = emu.t_ns
    w0 = time.monotonic()
    emu.start()
    time.sleep(wall_s)
    deadline = time.monotonic() + 5.0
    while True:
        now = time.monotonic()
        lag = (now - w0) - (emu.t_ns - v0) / 1e9
        if now > deadline or emu.stats.realtime_rebases or lag < 0.05:
            return lag
        time.sleep(0.02)


def texts(emu: Emulator) -> list[tuple[int, str]]:
    out = []
    for m in emu.outgoing or []:
        if m.get_type() == "STATUSTEXT":
            text = m.text.decode() if isinstance(m.text, bytes) else str(m.text)
            out.append((int(m.severity), text.rstrip("\x00")))
    return out


def test_a_stalled_emulator_catches_up_without_moving_its_clock(emulator: Emulator) -> None:
    stall_once(emulator, 0.3, STALL_S)
    lag_s = lag_after(emulator, 1.5)
    assert emulator.stats.realtime_max_behind_ns >= 0.9 * STALL_S * 1e9  # the stall happened
    assert emulator.stats.realtime_rebases == 0
    assert lag_s < 0.05  # caught up: the vehicle clock kept to the wall clock
    assert not any("behind real time" in t for _, t in texts(emulator))


def test_a_stall_beyond_the_bound_holds_the_clock_and_says_so(
    emulator: Emulator, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setattr(endpoint, "REALTIME_REBASE_S", 0.5)
    stall_once(emulator, 0.3, STALL_S)
    lag_s = lag_after(emulator, 1.5)
    time.sleep(0.3)
    assert emulator.stats.realtime_rebases == 1
    assert lag_s == pytest.approx(STALL_S, abs=0.1)  # held: the stall is not caught up
    said = [(sev, t) for sev, t in texts(emulator) if "behind real time: clock held" in t]
    assert said and all(sev == mav.MAV_SEVERITY_WARNING for sev, _ in said), texts(emulator)
    assert "behind real time" in capsys.readouterr().err
