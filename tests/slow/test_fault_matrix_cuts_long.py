"""Link cuts of 0.3, 0.9, 1.5, 3.5 and 6 s, the gcs side (issue 14): a real-time `gcs fly`
against `sitl-plant --cut 12:S` (both directions lost from vehicle second 12, mid-track). The
vehicle side (failsafes at COM_OF_LOSS_T / GUID_TIMEOUT, lockstep):
tests/integration/test_fault_matrix_cuts.py.

What the gcs does, pinned: silence longer than --stale-after (0.5 s) is "comm lost" (a stale
state while nothing at all arrives: gcs/flight/checks.py `comm_lost_abort`); it aborts (exit 1),
stops streaming and commands LAND (lost in the cut, retried; a 6 s cut outlasts the retries and
the vehicle's own failsafe takes over), says on stderr that it will not re-engage offboard by
itself, and keeps that promise (the vehicle's log of what it received holds one OFFBOARD
request only, before the cut). A cut shorter than --stale-after is flown through.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from fault_matrix_helpers import FlightRun, FlightSpec, fly_all
from pymavlink.dialects.v20 import common as mav

pytestmark = [pytest.mark.slow, pytest.mark.long]  # real time, minutes: python -m pytest -m long

CUT_AT_S = 12.0  # vehicle s since the emulator started (--uptime 0)
CUTS_S = (0.3, 0.9, 1.5, 3.5, 6.0)
STALE_AFTER_S = 0.5  # gcs fly's default --stale-after
PX4_OFFBOARD_MAIN_MODE = 6
_runs: dict[float, FlightRun] = {}


def run(cut_s: float, tmp_path_factory: pytest.TempPathFactory) -> FlightRun:
    if not _runs:
        specs = [FlightSpec(f"cut {c:g} s", plant_args=["--cut", f"{CUT_AT_S:g}:{c:g}"])
                 for c in CUTS_S]  # fmt: skip
        workdir: Path = tmp_path_factory.mktemp("cuts")
        for c, flown in zip(CUTS_S, fly_all(specs, workdir, parallel=1, report=print),
                            strict=True):  # fmt: skip
            _runs[c] = flown
    return _runs[cut_s]


def offboard_requests_s(r: FlightRun) -> list[float]:
    """Vehicle times of every DO_SET_MODE(OFFBOARD) the vehicle received (before the cut's
    loss is applied: what the gcs sent)."""
    parser = mav.MAVLink(None)
    out = []
    for t_ns, msgid, frame in r.received_by_vehicle():
        if msgid != mav.MAVLINK_MSG_ID_COMMAND_LONG:
            continue
        msg = parser.decode(bytearray(frame))
        if msg.command == mav.MAV_CMD_DO_SET_MODE and round(msg.param2) == PX4_OFFBOARD_MAIN_MODE:
            out.append(t_ns / 1e9)
    return out


def tracking_at_the_cut(r: FlightRun) -> bool:
    """The flight was tracking when the cut began (not aborted before it by the host's load)."""
    phases = r.summary["phases"]
    started = any(p["phase"] == "track" and p["t_vehicle_s"] < CUT_AT_S for p in phases)
    return started and not any(p["phase"] == "aborted" and p["t_vehicle_s"] < CUT_AT_S
                               for p in phases)  # fmt: skip


@pytest.mark.parametrize("cut_s", CUTS_S)
def test_what_the_gcs_does_when_the_link_goes(
    cut_s: float, tmp_path_factory: pytest.TempPathFactory
) -> None:
    r = run(cut_s, tmp_path_factory)
    if not tracking_at_the_cut(r):
        pytest.skip(f"the flight was not tracking at the cut (host load?): {r.row()}")
    requests = offboard_requests_s(r)
    assert requests and max(requests) < CUT_AT_S, requests  # never re-engaged by itself
    if cut_s < STALE_AFTER_S:
        assert r.code == 0 and r.summary["completed"], r.row()
        return
    assert r.code == 1 and r.summary["abort_reason"] == "comm lost", r.row()
    assert "flight aborted: comm lost" in r.stderr
    # handed over: by the gcs's HOLD/LAND when it gets through, else by the vehicle's own
    # failsafe (a 6 s cut outlasts the command's retries: the gcs then exits saying "autopilot
    # did not confirm land: now OFFBOARD", its last news); either way not left in OFFBOARD
    assert r.truth()[-1]["mode"].lower() != "offboard", r.truth()[-1]
    # the stream stopped at the abort: nothing reaches the vehicle after the link is back
    # but the handover's commands
    back_s = CUT_AT_S + cut_s
    after = [m for t, m, _ in r.received_by_vehicle() if t / 1e9 > back_s + 0.5]
    assert mav.MAVLINK_MSG_ID_SET_ATTITUDE_TARGET not in after


def test_the_gcs_declares_comm_lost_and_says_it_will_not_re_engage(
    tmp_path_factory: pytest.TempPathFactory,
) -> None:
    r = run(3.5, tmp_path_factory)
    text = r.stderr.lower()
    assert ("comm lost" in text or "link lost" in text) and "re-engage" in text, r.stderr
