"""Mission files: the bundled missions load and fly; every bad input gives a one-line error."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from mission_toml import bezier_mission_toml

from gcs.errors import UserError
from gcs.mission import BUNDLED_MISSIONS_DIR, DEFAULT_MISSION, load_mission

DATA = Path(__file__).resolve().parents[1] / "data"

WAYPOINTS = """\
[mission]
name = "wp"
vehicle = "ardrone"
origin = "takeoff"
takeoff_altitude_m = 1.0
yaw_policy = "trajectory"

[trajectory]
type = "waypoints"
cost = "snap"

[[trajectory.waypoints]]
pos_ned_m = [0.0, 0.0, 0.0]
t_s = 0.0
yaw_deg = 0.0

[[trajectory.waypoints]]
pos_ned_m = [1.0, 0.0, 0.0]
t_s = 2.0
yaw_deg = 90.0

[[trajectory.waypoints]]
pos_ned_m = [1.0, 1.0, 0.0]
t_s = 4.0
yaw_deg = 180.0
"""

BEZIER = bezier_mission_toml("bz", 10.0, [[0.5, -2.0, -1.4], [1.0, -4.0, -1.4], [1.5, -6.0, -1.4]],
                             [2.0, -8.0, 0.0])  # fmt: skip


def test_paper_mission_reproduces_section_v() -> None:
    assert DEFAULT_MISSION == BUNDLED_MISSIONS_DIR / "paper.toml"
    m = load_mission(DEFAULT_MISSION)
    assert (m.name, m.vehicle, m.kind, m.segments) == ("paper", "ardrone", "bezier", 1)
    assert m.text == DEFAULT_MISSION.read_text()
    assert m.trajectory.duration_s == 10.0
    start, end = m.trajectory.sample(0.0), m.trajectory.sample(10.0)
    assert np.allclose(start.pos_ned_m, 0.0)
    assert np.allclose(end.pos_ned_m, [2.0, -8.0, 0.0])  # paper x = 2, y = 8 (y left = -east)
    for s in (start, end):
        assert np.allclose(s.vel_ned_m_s, 0.0) and np.allclose(s.acc_ned_m_s2, 0.0)
    mid = m.trajectory.sample(5.0)
    assert -1.1 < mid.pos_ned_m[2] < -0.9  # up about 1 m, back down at the end
    assert m.limits.mass_kg == 0.5 and m.limits.max_thrust_n == pytest.approx(9.81)


@pytest.mark.parametrize("path", sorted(BUNDLED_MISSIONS_DIR.glob("*.toml")), ids=lambda p: p.stem)
def test_every_bundled_mission_loads_and_is_feasible(path: Path) -> None:
    m = load_mission(path)
    assert m.feasibility().feasible


def test_waypoint_mission_yaw_unwrapped_and_times_kept(tmp_path: Path) -> None:
    f = tmp_path / "wp.toml"
    f.write_text(WAYPOINTS.replace("yaw_deg = 180.0", "yaw_deg = -170.0"))
    m = load_mission(f)
    assert m.segments == 2 and m.trajectory.duration_s == 4.0
    assert m.trajectory.sample(4.0).yaw_rad == pytest.approx(math.radians(190.0))  # short turn


def test_relative_vehicle_path_and_origins() -> None:
    m = load_mission(DATA / "missions_relative_vehicle.toml")
    assert Path(m.vehicle).is_absolute() and m.vehicle.endswith("ardrone.toml")
    assert m.origin == "absolute"
    placed = m.placed([5.0, 5.0, -1.0], t0_s=100.0)
    assert np.allclose(placed.sample(100.0).pos_ned_m, [0.0, 0.0, -2.0])  # absolute: no shift
    assert placed.sample(100.0).yaw_rad == pytest.approx(math.pi / 2)
    paper = load_mission(DEFAULT_MISSION).placed([5.0, 5.0, -1.0], t0_s=100.0)
    assert np.allclose(paper.sample(100.0).pos_ned_m, [5.0, 5.0, -1.0])  # takeoff: start there
    assert np.allclose(paper.sample(110.0).pos_ned_m, [7.0, -3.0, -1.0])


# (template, old, new, expected key in the message, expected value in the message)
BAD = {
    "unknown key": (
        BEZIER,
        "yaw_deg = 0.0",
        'yaw_deg = 0.0\ncolour = "red"',
        "[mission].colour",
        "'red'",
    ),
    "unknown table": (
        BEZIER,
        "[mission]",
        "[extra]\na = 1\n\n[mission]",
        "(top level).extra",
        "{'a': 1}",
    ),
    "non-increasing times": (
        WAYPOINTS,
        "t_s = 4.0",
        "t_s = 2.0",
        "[trajectory.waypoints][2].t_s",
        "2.0",
    ),
    "one waypoint": (
        WAYPOINTS,
        WAYPOINTS[WAYPOINTS.index("[[trajectory.waypoints]]\npos_ned_m = [1.0, 0.0") :],
        "",
        "[[trajectory.waypoints]]",
        "1",
    ),
    "nan": (BEZIER, "duration_s = 10.0", "duration_s = nan", "[trajectory].duration_s", "nan"),
    "inf": (
        WAYPOINTS,
        "[1.0, 1.0, 0.0]",
        "[1.0, inf, 0.0]",
        "[trajectory.waypoints][2].pos_ned_m[1]",
        "inf",
    ),
    "inconsistent conditions": (
        BEZIER,
        "vel_ned_m_s = [0.0, 0.0, 0.0]\nacc_ned_m_s2 = [0.0, 0.0, 0.0]\n\n[trajectory.end]",
        "acc_ned_m_s2 = [0.0, 0.0, 0.0]\n\n[trajectory.end]",
        "[trajectory.start].acc_ned_m_s2",
        "[0.0, 0.0, 0.0]",
    ),
    "free point count": (
        BEZIER,
        "[0.5, -2.0, -1.4], ",
        "",
        "[trajectory].free_points_ned_m",
        "[[1.0, -4.0, -1.4]",
    ),
    "bezier order too low": (BEZIER, "order = 8", "order = 4", "[trajectory].order", "4"),
    "waypoint order too low": (
        WAYPOINTS.replace('cost = "snap"', 'cost = "acc"'),
        "t_s = 2.0",
        "t_s = 2.0\nacc_ned_m_s2 = [0.0, 0.0, 0.0]",
        "[trajectory.waypoints][1].acc_ned_m_s2",
        "[0.0, 0.0, 0.0]",
    ),
    "times on some waypoints": (
        WAYPOINTS,
        "t_s = 2.0\n",
        "",
        "[trajectory.waypoints][1].t_s",
        "missing",
    ),
    "yaw with fixed policy": (
        WAYPOINTS.replace('yaw_policy = "trajectory"', 'yaw_policy = "fixed"\nyaw_deg = 0.0'),
        "",
        "",
        "[trajectory.waypoints][0].yaw_deg",
        "0.0",
    ),
    "no limits for time allocation": (
        WAYPOINTS.replace("t_s = 0.0\n", "").replace("t_s = 2.0\n", "").replace("t_s = 4.0\n", ""),
        "",
        "",
        "[limits].max_speed_m_s",
        "missing",
    ),
    "bad origin": (BEZIER, 'origin = "takeoff"', 'origin = "home"', "[mission].origin", "'home'"),
    "negative limit": (
        BEZIER + "\n[limits]\nmax_speed_m_s = -1.0\n",
        "",
        "",
        "[limits].max_speed_m_s",
        "-1.0",
    ),
    "unknown vehicle": (
        BEZIER,
        'vehicle = "ardrone"',
        'vehicle = "nope"',
        "[mission].vehicle",
        "'nope'",
    ),
    "invalid toml": (BEZIER, "order = 8", "order = = 8", "invalid TOML", ""),
}


def bad_input_error(tmp_path: Path, case: str) -> tuple[Path, str, str, str]:
    template, old, new, key, value = BAD[case]
    f = tmp_path / "mission.toml"
    text = template.replace(old, new, 1) if old else template
    assert text != template or not old
    f.write_text(text)
    with pytest.raises(UserError) as info:
        load_mission(f)
    return f, str(info.value), key, value


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_input_gives_one_line_naming_file_key_and_value(tmp_path: Path, case: str) -> None:
    f, msg, key, value = bad_input_error(tmp_path, case)
    assert "\n" not in msg
    assert msg.startswith(f"{f}: ")
    assert key in msg
    assert value in msg


def test_missing_file(tmp_path: Path) -> None:
    with pytest.raises(UserError, match="not found"):
        load_mission(tmp_path / "absent.toml")
