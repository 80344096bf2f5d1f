"""Mission files the tests write: a bundled-style mission TOML from the few numbers a test
varies (test modules must not import each other; this is the one place they share it).

`bezier_mission_toml` is the shape every short test mission takes: the ardrone from the take-off
point, fixed yaw, an order-8 Bezier from rest at the origin to rest at `end_pos_ned_m` through
three free control points. Flights from the ground end on it too when the end's down is 0.
"""

from __future__ import annotations

from collections.abc import Sequence

Vec3 = Sequence[float]


def bezier_mission_toml(
    name: str,
    duration_s: float,
    free_points_ned_m: Sequence[Vec3],
    end_pos_ned_m: Vec3,
    yaw_deg: float = 0.0,
) -> str:
    """The TOML text of a rest-to-rest Bezier mission (see the module docstring)."""
    free = ", ".join(_vec(p) for p in free_points_ned_m)
    rest = "vel_ned_m_s = [0.0, 0.0, 0.0]\nacc_ned_m_s2 = [0.0, 0.0, 0.0]"
    return f"""
[mission]
name = "{name}"
vehicle = "ardrone"
origin = "takeoff"
takeoff_altitude_m = 0.0
yaw_policy = "fixed"
yaw_deg = {float(yaw_deg)!r}

[trajectory]
type = "bezier"
duration_s = {float(duration_s)!r}
order = 8
free_points_ned_m = [{free}]

[trajectory.start]
pos_ned_m = [0.0, 0.0, 0.0]
{rest}

[trajectory.end]
pos_ned_m = {_vec(end_pos_ned_m)}
{rest}
"""


def _vec(v: Vec3) -> str:
    return "[" + ", ".join(repr(float(x)) for x in v) + "]"


SWEEP_HOP_TOML = bezier_mission_toml(
    "hop",
    2.0,
    [[0.1, -0.1, -0.7], [0.2, -0.2, -0.7], [0.3, -0.3, -0.7]],
    [0.4, -0.4, -0.3],
    yaw_deg=20.0,
)
"""The sweep tests' short mission: a 2 s climb to 0.3 m that lifts off, seconds per campaign."""
