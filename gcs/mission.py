"""Mission files (TOML): vehicle, trajectory, origin, yaw policy and limits -> a `Mission`.

Schema (every key is checked; unknown keys are errors):

    [mission]
    name = "paper"                 # required
    description = "..."            # optional
    vehicle = "ardrone"            # bundled vehicle name, or a path relative to this file
    origin = "takeoff"             # "takeoff" | "absolute" (see Mission.placed)
    takeoff_altitude_m = 0.0       # >= 0; 0 = the trajectory itself leaves the ground
    yaw_policy = "fixed"           # "fixed" (yaw_deg below) | "trajectory" (waypoint yaw_deg)
    yaw_deg = 0.0                  # required with yaw_policy = "fixed", else not allowed

    [trajectory]                   # type = "bezier": one Bezier curve per NED axis
    type = "bezier"
    duration_s = 10.0
    order = 8                      # optional, checked against the conditions
    free_points_ned_m = [[...], ...]   # the middle control points (may be [])
    [trajectory.start]             # derivatives at t = 0, contiguous from position:
    pos_ned_m = [0, 0, 0]          #   pos_ned_m, vel_ned_m_s, acc_ned_m_s2, jerk_ned_m_s3
    [trajectory.end]               # same keys, at t = duration_s
    # ... or instead of start/end/free_points_ned_m: control_points_ned_m = [[...], ...]

    [trajectory]                   # type = "waypoints": piecewise min-snap/jerk/acc
    type = "waypoints"
    cost = "snap"                  # "snap" | "jerk" | "acc"
    rescale_to_feasible = false    # stretch time until the vehicle/mission limits hold
    [[trajectory.waypoints]]
    pos_ned_m = [0, 0, 0]          # required
    t_s = 0.0                      # all waypoints or none (then [limits] allocates time)
    yaw_deg = 0.0                  # with yaw_policy = "trajectory"
    vel_ned_m_s = [0, 0, 0]        # optional: fixed 3-vector or "free"; also acc_ned_m_s2,
                                   # jerk_ned_m_s3 (orders below the cost order only)

    [limits]                       # optional; tightens the vehicle's own limits
    max_speed_m_s, max_acc_m_s2, max_tilt_deg, max_body_rate_rad_s, min_thrust_n, max_thrust_n

Errors are `UserError`s with one line naming the file, the key and the value.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, cast

import numpy as np
from numpy.typing import ArrayLike

from flightdefs.paths import BUNDLED_VEHICLES_DIR, bundled_data_dir, resolve_vehicle_path
from gcs.errors import UserError
from gcs.toml_files import (
    as_float,
    has_control_chars,
    key_text,
    load_toml_text,
    short_repr,
)
from gcs.vehicle_model import ControllerModel, load_controller_model
from trajectories import (
    COST_ORDERS,
    Bezier,
    BezierTrajectory,
    DerivativeConstraint,
    FeasibilityLimits,
    FeasibilityReport,
    FixedYaw,
    PiecewisePolynomial,
    Shifted,
    Trajectory,
    allocate_durations,
    check_feasibility,
    min_snap,
    rescale_until_feasible,
)

BUNDLED_MISSIONS_DIR = bundled_data_dir("missions")

# Bounds for files from anyone (docs/reliability.md, "Untrusted files"): every number is at most
# 1e6 in magnitude (1000 km, 11 days, 1e6 m/s), durations, time steps and limits at least 1e-3,
# so the polynomial maths stays finite (snap <= 1e6 m / (1e-3 s)^4); a Bezier of order > 30 has
# no meaningful shape in double precision, and 10,000 waypoints solve in about 0.7 s.
MAX_MISSION_NUMBER = 1e6
MIN_DURATION_S = 1e-3
MIN_LIMIT = 1e-3
MAX_BEZIER_ORDER = 30
MAX_WAYPOINTS = 10_000
DEFAULT_MISSION = BUNDLED_MISSIONS_DIR / "paper.toml"

Origin = Literal["takeoff", "absolute"]
YawPolicy = Literal["fixed", "trajectory"]

# Derivative keys of boundary conditions and waypoint constraints, by derivative order.
DERIVATIVE_KEYS = ("pos_ned_m", "vel_ned_m_s", "acc_ned_m_s2", "jerk_ned_m_s3")

_MISSION_KEYS = {
    "name",
    "description",
    "vehicle",
    "origin",
    "takeoff_altitude_m",
    "yaw_policy",
    "yaw_deg",
}
_BEZIER_KEYS = {"type", "duration_s", "order", "free_points_ned_m", "start", "end"}
_BEZIER_CP_KEYS = {"type", "duration_s", "order", "control_points_ned_m"}
_WAYPOINTS_KEYS = {"type", "cost", "rescale_to_feasible", "waypoints"}
_WAYPOINT_KEYS = {"pos_ned_m", "t_s", "yaw_deg", "vel_ned_m_s", "acc_ned_m_s2", "jerk_ned_m_s3"}
_LIMIT_KEYS = {
    "max_speed_m_s",
    "max_acc_m_s2",
    "max_tilt_deg",
    "max_body_rate_rad_s",
    "min_thrust_n",
    "max_thrust_n",
}


@dataclass(frozen=True, eq=False)
class Mission:
    """A loaded, validated mission. Positions are NED metres relative to the mission origin.

    `trajectory` starts at t = 0 s of mission time at its own start point; use `placed` to put
    it where and when the vehicle is. `solve_time_s` is the wall time spent building it.
    """

    path: Path
    text: str
    name: str
    description: str
    vehicle: str
    vehicle_model: ControllerModel
    trajectory: Trajectory
    kind: Literal["bezier", "waypoints"]
    segments: int
    origin: Origin
    takeoff_altitude_m: float
    yaw_policy: YawPolicy
    yaw_rad: float | None
    limits: FeasibilityLimits
    solve_time_s: float
    rescale_iterations: int

    def placed(self, start_pos_ned_m: ArrayLike, t0_s: float) -> Trajectory:
        """The trajectory as the vehicle flies it, beginning at vehicle time `t0_s`.

        origin = "takeoff": translated so that its first point is `start_pos_ned_m` (where the
        vehicle is when the trajectory begins, i.e. after the takeoff phase).
        origin = "absolute": positions are already in the autopilot's local NED frame;
        `start_pos_ned_m` is ignored (the flight code must bring the vehicle to the start).
        """
        return Shifted(self.trajectory, self.origin_offset_ned_m(start_pos_ned_m), t0_s)

    def origin_offset_ned_m(
        self, start_pos_ned_m: ArrayLike, trajectory_start_ned_m: ArrayLike | None = None
    ) -> np.ndarray[Any, np.dtype[np.float64]]:
        """The origin rule: what to add to the trajectory's positions to fly it from
        `start_pos_ned_m` ("takeoff": the first point moved there; "absolute": nothing).
        `trajectory_start_ned_m`: the trajectory's first point when the caller has it."""
        if self.origin == "absolute":
            return np.zeros(3)
        start = (
            self.trajectory.sample(self.trajectory.t0_s).pos_ned_m
            if trajectory_start_ned_m is None
            else trajectory_start_ned_m
        )
        offset: np.ndarray[Any, np.dtype[np.float64]] = np.subtract(
            np.asarray(start_pos_ned_m, dtype=float), start
        )
        return offset

    def feasibility(self) -> FeasibilityReport:
        """Check the trajectory against the vehicle and mission limits."""
        return check_feasibility(self.trajectory, self.limits)


class _Ctx:
    """Builds one-line errors: '<file>: <key> = <value>: <why>'."""

    def __init__(self, path: Path) -> None:
        self.path = path

    def err(self, key: str, value: object, why: str) -> UserError:
        return UserError(f"{self.path}: {key} = {short_repr(value)}: {why}")

    def table(self, parent: dict[str, Any], key: str, name: str, required: bool) -> dict[str, Any]:
        if key not in parent:
            if required:
                raise UserError(f"{self.path}: {name} is missing")
            return {}
        value = parent[key]
        if not isinstance(value, dict):
            raise self.err(name, value, "expected a table")
        return cast(dict[str, Any], value)

    def keys(self, table: dict[str, Any], allowed: set[str], name: str) -> None:
        for key in table:
            if key not in allowed:
                raise self.err(
                    f"{name}.{key_text(key)}",
                    table[key],
                    f"unknown key (allowed: {', '.join(sorted(allowed))})",
                )

    def number(
        self, table: dict[str, Any], key: str, name: str, *, required: bool = True
    ) -> float | None:
        if key not in table:
            if required:
                raise UserError(f"{self.path}: {name}.{key} is missing")
            return None
        v = table[key]
        if isinstance(v, bool) or not isinstance(v, int | float):
            raise self.err(f"{name}.{key}", v, "expected a number")
        f = as_float(v)
        if not abs(f) <= MAX_MISSION_NUMBER:
            raise self.err(f"{name}.{key}", v, f"must be finite, at most {MAX_MISSION_NUMBER:g}")
        return f

    def req_number(self, table: dict[str, Any], key: str, name: str) -> float:
        v = self.number(table, key, name)
        assert v is not None
        return v

    def string(self, table: dict[str, Any], key: str, name: str, *, required: bool = True) -> str:
        if key not in table:
            if required:
                raise UserError(f"{self.path}: {name}.{key} is missing")
            return ""
        v = table[key]
        if not isinstance(v, str):
            raise self.err(f"{name}.{key}", v, "expected a string")
        if has_control_chars(v):
            raise self.err(f"{name}.{key}", v, "control characters are not allowed")
        return v

    def choice(self, table: dict[str, Any], key: str, name: str, options: tuple[str, ...]) -> str:
        v = self.string(table, key, name)
        if v not in options:
            raise self.err(f"{name}.{key}", v, f"must be one of {', '.join(options)}")
        return v

    def vec3(self, value: object, name: str) -> tuple[float, float, float]:
        if (
            not isinstance(value, list)
            or len(value) != 3
            or not all(isinstance(x, int | float) and not isinstance(x, bool) for x in value)
        ):
            raise self.err(name, value, "expected 3 numbers [north, east, down]")
        x, y, z = (as_float(v) for v in value)
        if not max(abs(x), abs(y), abs(z)) <= MAX_MISSION_NUMBER:
            raise self.err(name, value, f"must be finite, at most {MAX_MISSION_NUMBER:g}")
        return (x, y, z)

    def points(self, value: object, name: str) -> list[tuple[float, float, float]]:
        if not isinstance(value, list):
            raise self.err(name, value, "expected a list of [north, east, down] points")
        return [self.vec3(p, f"{name}[{i}]") for i, p in enumerate(value)]


def _check_finite(ctx: _Ctx, node: object, table: str = "", label: str = "", key: str = "") -> None:
    """Reject NaN/inf anywhere in the document, naming the key as "[table].key[i]"."""
    if isinstance(node, float) and not math.isfinite(node):
        raise ctx.err(f"{label}.{key}" if label else key, node, "must be finite")
    if isinstance(node, dict):
        for k, v in node.items():
            sub = f"{table}.{key_text(k)}" if table else key_text(k)
            if isinstance(v, dict):
                _check_finite(ctx, v, sub, f"[{sub}]")
            elif isinstance(v, list) and v and all(isinstance(x, dict) for x in v):
                for i, item in enumerate(v):
                    _check_finite(ctx, item, sub, f"[{sub}][{i}]")
            else:
                _check_finite(ctx, v, table, label, key_text(k))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            _check_finite(ctx, v, table, label, f"{key}[{i}]")


def _load_vehicle(ctx: _Ctx, value: str) -> tuple[str, ControllerModel]:
    path = resolve_vehicle_path(value, ctx.path.parent)
    bundled = path == BUNDLED_VEHICLES_DIR / f"{value}.toml"
    # a bundled vehicle keeps its name; a file is recorded by its absolute path
    ref = value if bundled else str(path.resolve())
    try:
        return ref, load_controller_model(path)
    except UserError as exc:
        raise ctx.err("[mission].vehicle", value, str(exc)) from None


def _conditions(ctx: _Ctx, table: dict[str, Any], name: str) -> list[tuple[float, float, float]]:
    """Boundary derivatives from pos_ned_m upwards; they must be contiguous."""
    ctx.keys(table, set(DERIVATIVE_KEYS), name)
    if "pos_ned_m" not in table:
        raise UserError(f"{ctx.path}: {name}.pos_ned_m is missing")
    out: list[tuple[float, float, float]] = []
    gap: str | None = None
    for key in DERIVATIVE_KEYS:
        if key in table:
            if gap is not None:
                raise ctx.err(
                    f"{name}.{key}", table[key], f"inconsistent conditions: {gap} is not given"
                )
            out.append(ctx.vec3(table[key], f"{name}.{key}"))
        elif gap is None:
            gap = key
    return out


def _bezier(ctx: _Ctx, tr: dict[str, Any], yaw_rad: float) -> BezierTrajectory:
    name = "[trajectory]"
    duration = ctx.req_number(tr, "duration_s", name)
    if duration < MIN_DURATION_S:
        raise ctx.err(f"{name}.duration_s", tr["duration_s"], f"must be >= {MIN_DURATION_S:g} s")
    order: int | None = None
    if "order" in tr:
        o = tr["order"]
        if isinstance(o, bool) or not isinstance(o, int) or not 1 <= o <= MAX_BEZIER_ORDER:
            raise ctx.err(f"{name}.order", o, f"expected an integer in 1..{MAX_BEZIER_ORDER}")
        order = o
    if "control_points_ned_m" in tr:
        ctx.keys(tr, _BEZIER_CP_KEYS, name)
        pts = ctx.points(tr["control_points_ned_m"], f"{name}.control_points_ned_m")
        if not 2 <= len(pts) <= MAX_BEZIER_ORDER + 1:
            raise ctx.err(
                f"{name}.control_points_ned_m",
                tr["control_points_ned_m"],
                f"need 2..{MAX_BEZIER_ORDER + 1} points",
            )
        if order is not None and order != len(pts) - 1:
            raise ctx.err(
                f"{name}.order", order, f"{len(pts)} control points make order {len(pts) - 1}"
            )
        return BezierTrajectory(Bezier(pts, duration), yaw_rad)
    ctx.keys(tr, _BEZIER_KEYS, name)
    start = _conditions(ctx, ctx.table(tr, "start", f"{name}.start", True), "[trajectory.start]")
    end = _conditions(ctx, ctx.table(tr, "end", f"{name}.end", True), "[trajectory.end]")
    if "free_points_ned_m" not in tr:
        raise UserError(f"{ctx.path}: {name}.free_points_ned_m is missing (may be [])")
    free = ctx.points(tr["free_points_ned_m"], f"{name}.free_points_ned_m")
    a, b = len(start), len(end)
    if a + b + len(free) - 1 > MAX_BEZIER_ORDER:
        raise ctx.err(
            f"{name}.free_points_ned_m",
            f"{len(free)} points",
            f"with the start/end conditions that is order {a + b + len(free) - 1}, "
            f"above {MAX_BEZIER_ORDER}",
        )
    if order is not None:
        if order < a + b - 1:
            raise ctx.err(
                f"{name}.order",
                order,
                f"order too low for {a} start + {b} end conditions (needs >= {a + b - 1})",
            )
        if len(free) != order + 1 - a - b:
            raise ctx.err(
                f"{name}.free_points_ned_m",
                tr["free_points_ned_m"],
                f"order {order} with {a} start + {b} end conditions needs "
                f"{order + 1 - a - b} free points, got {len(free)}",
            )
    pos = Bezier.from_boundary_conditions(start, end, np.array(free).reshape(-1, 3), duration)
    return BezierTrajectory(pos, yaw_rad)


@dataclass
class _WaypointRows:
    """What the waypoint tables give, row by row, before the trajectory is solved."""

    pos: list[tuple[float, float, float]] = field(default_factory=list)
    times: list[float] = field(default_factory=list)
    yaws: list[float] = field(default_factory=list)
    constraints: list[DerivativeConstraint] = field(default_factory=list)


def _waypoint_row(
    ctx: _Ctx, rows: _WaypointRows, w: dict[str, Any], i: int, timed: bool,
    yaw_policy: YawPolicy, cost: str,
) -> None:  # fmt: skip
    """Parse waypoint `i` into `rows` (position, time, yaw, derivative constraints)."""
    wn = f"[trajectory.waypoints][{i}]"
    ctx.keys(w, _WAYPOINT_KEYS, wn)
    if "pos_ned_m" not in w:
        raise UserError(f"{ctx.path}: {wn}.pos_ned_m is missing")
    rows.pos.append(ctx.vec3(w["pos_ned_m"], f"{wn}.pos_ned_m"))
    if timed and "t_s" not in w:
        raise UserError(f"{ctx.path}: {wn}.t_s is missing (give t_s for all waypoints or none)")
    if timed:
        t = ctx.req_number(w, "t_s", wn)
        times = rows.times
        if times and t < times[-1] + MIN_DURATION_S:
            raise ctx.err(
                f"{wn}.t_s",
                w["t_s"],
                f"times must increase by >= {MIN_DURATION_S:g} s (previous {times[-1]})",
            )
        times.append(t)
    if yaw_policy == "trajectory":
        rows.yaws.append(math.radians(ctx.req_number(w, "yaw_deg", wn)))
    elif "yaw_deg" in w:
        raise ctx.err(f"{wn}.yaw_deg", w["yaw_deg"], "inconsistent: yaw_policy is 'fixed'")
    r = COST_ORDERS[cost]
    for order, key in enumerate(DERIVATIVE_KEYS[1:], start=1):
        if key not in w:
            continue
        if order >= r:
            raise ctx.err(
                f"{wn}.{key}",
                w[key],
                f"order too low: cost = {cost!r} can constrain derivatives up to order {r - 1}",
            )
        value = None if w[key] == "free" else ctx.vec3(w[key], f"{wn}.{key}")
        rows.constraints.append(DerivativeConstraint(i, order, value))


def _segment_durations(
    ctx: _Ctx, rows: _WaypointRows, wp: np.ndarray[Any, np.dtype[np.float64]],
    limits: FeasibilityLimits,
) -> np.ndarray[Any, np.dtype[np.float64]]:  # fmt: skip
    """The given times' differences, else durations allocated from the speed/acc limits."""
    if rows.times:
        out: np.ndarray[Any, np.dtype[np.float64]] = np.diff(np.array(rows.times))
        return out
    if limits.max_speed_m_s is None or limits.max_acc_m_s2 is None:
        missing = "max_speed_m_s" if limits.max_speed_m_s is None else "max_acc_m_s2"
        raise UserError(
            f"{ctx.path}: [limits].{missing} is missing (needed to allocate time: "
            "the waypoints have no t_s)"
        )
    return allocate_durations(wp, limits.max_speed_m_s, limits.max_acc_m_s2)


def _waypoints(
    ctx: _Ctx,
    tr: dict[str, Any],
    yaw_policy: YawPolicy,
    yaw_rad: float | None,
    limits: FeasibilityLimits,
) -> tuple[Trajectory, int]:
    name = "[trajectory]"
    ctx.keys(tr, _WAYPOINTS_KEYS, name)
    cost = ctx.choice(tr, "cost", name, tuple(COST_ORDERS)) if "cost" in tr else "snap"
    r = COST_ORDERS[cost]
    rescale = tr.get("rescale_to_feasible", False)
    if not isinstance(rescale, bool):
        raise ctx.err(f"{name}.rescale_to_feasible", rescale, "expected true or false")
    raw = tr.get("waypoints")
    if not isinstance(raw, list) or not all(isinstance(w, dict) for w in raw):
        raise ctx.err("[[trajectory.waypoints]]", raw, "expected an array of tables")
    if not 2 <= len(raw) <= MAX_WAYPOINTS:
        raise ctx.err("[[trajectory.waypoints]]", len(raw), f"need 2..{MAX_WAYPOINTS} waypoints")
    rows = _WaypointRows()
    timed = any("t_s" in w for w in raw)
    for i, w in enumerate(raw):
        _waypoint_row(ctx, rows, w, i, timed, yaw_policy, cost)
    wp = np.array(rows.pos)
    yaw_arr: np.ndarray[Any, np.dtype[np.float64]] | None = (
        np.unwrap(np.array(rows.yaws)) if rows.yaws else None
    )
    t0 = rows.times[0] if rows.times else 0.0
    durations = _segment_durations(ctx, rows, wp, limits)
    constraints = rows.constraints

    def build(T: np.ndarray[Any, np.dtype[np.float64]]) -> PiecewisePolynomial:
        try:
            return min_snap(wp, T, yaw_rad=yaw_arr, cost_order=r, constraints=constraints, t0_s=t0)
        except ValueError as exc:
            raise ctx.err(f"{name}.waypoints", f"{len(wp)} waypoints", str(exc)) from None

    iterations = 0
    traj: PiecewisePolynomial
    if rescale:
        res = rescale_until_feasible(build, durations, limits)
        traj, iterations = res.trajectory, res.iterations
    else:
        traj = build(durations)
    out: Trajectory = traj if yaw_rad is None else FixedYaw(traj, yaw_rad)
    return out, iterations


def _limits(ctx: _Ctx, doc: dict[str, Any], model: ControllerModel) -> FeasibilityLimits:
    table = ctx.table(doc, "limits", "[limits]", False)
    ctx.keys(table, _LIMIT_KEYS, "[limits]")
    vals: dict[str, float | None] = {}
    for key in sorted(_LIMIT_KEYS):
        v = ctx.number(table, key, "[limits]", required=False)
        if v is not None and (v < 0.0 or (v < MIN_LIMIT and key != "min_thrust_n")):
            raise ctx.err(f"[limits].{key}", table[key], f"must be >= {MIN_LIMIT:g}")
        vals[key] = v

    def tighter(v: float | None, vehicle: float) -> float:
        return vehicle if v is None else min(v, vehicle)

    min_thrust = vals["min_thrust_n"] or 0.0
    max_thrust = tighter(vals["max_thrust_n"], model.max_collective_thrust_n)
    if min_thrust >= max_thrust:
        raise ctx.err("[limits].min_thrust_n", min_thrust, f"must be below max thrust {max_thrust}")
    return FeasibilityLimits(
        mass_kg=model.mass_kg,
        gravity_m_s2=model.gravity_m_s2,
        max_thrust_n=max_thrust,
        min_thrust_n=min_thrust,
        max_tilt_deg=tighter(vals["max_tilt_deg"], model.max_tilt_deg),
        max_body_rate_rad_s=tighter(vals["max_body_rate_rad_s"], model.max_body_rate_rad_s),
        max_speed_m_s=vals["max_speed_m_s"],
        max_acc_m_s2=vals["max_acc_m_s2"],
    )


def load_mission(path: Path) -> Mission:
    """Read and validate a mission file, build its trajectory (timed), merge its limits."""
    path = Path(path)
    ctx = _Ctx(path)
    text, doc = load_toml_text(path, "mission")
    _check_finite(ctx, doc)
    ctx.keys(doc, {"mission", "trajectory", "limits"}, "(top level)")
    m = ctx.table(doc, "mission", "[mission]", True)
    ctx.keys(m, _MISSION_KEYS, "[mission]")
    name = ctx.string(m, "name", "[mission]")
    description = ctx.string(m, "description", "[mission]", required=False)
    vehicle, model = _load_vehicle(ctx, ctx.string(m, "vehicle", "[mission]"))
    origin = cast(Origin, ctx.choice(m, "origin", "[mission]", ("takeoff", "absolute")))
    takeoff_alt = ctx.req_number(m, "takeoff_altitude_m", "[mission]")
    if takeoff_alt < 0.0:
        raise ctx.err("[mission].takeoff_altitude_m", m["takeoff_altitude_m"], "must be >= 0")
    yaw_policy = cast(YawPolicy, ctx.choice(m, "yaw_policy", "[mission]", ("fixed", "trajectory")))
    yaw_rad: float | None = None
    if yaw_policy == "fixed":
        yaw_rad = math.radians(ctx.req_number(m, "yaw_deg", "[mission]"))
    elif "yaw_deg" in m:
        raise ctx.err("[mission].yaw_deg", m["yaw_deg"], "inconsistent: yaw_policy is 'trajectory'")
    limits = _limits(ctx, doc, model)
    tr = ctx.table(doc, "trajectory", "[trajectory]", True)
    kind = ctx.choice(tr, "type", "[trajectory]", ("bezier", "waypoints"))
    started = time.perf_counter()
    build: Callable[[], tuple[Trajectory, int]]
    if kind == "bezier":
        if yaw_policy != "fixed":
            raise ctx.err("[mission].yaw_policy", yaw_policy, "a bezier trajectory needs 'fixed'")
        assert yaw_rad is not None
        fixed_yaw = yaw_rad

        def build() -> tuple[Trajectory, int]:
            return _bezier(ctx, tr, fixed_yaw), 0
    else:

        def build() -> tuple[Trajectory, int]:
            return _waypoints(ctx, tr, yaw_policy, yaw_rad, limits)

    try:
        trajectory, iterations = build()
    except ValueError as exc:  # a condition the checks above did not anticipate
        raise ctx.err("[trajectory]", kind, str(exc)) from None
    solve_time = time.perf_counter() - started
    inner = trajectory.base if isinstance(trajectory, FixedYaw) else trajectory
    segments = inner.segments if isinstance(inner, PiecewisePolynomial | BezierTrajectory) else 1
    return Mission(
        path=path,
        text=text,
        name=name,
        description=description,
        vehicle=vehicle,
        vehicle_model=model,
        trajectory=trajectory,
        kind=cast(Literal["bezier", "waypoints"], kind),
        segments=int(segments),
        origin=origin,
        takeoff_altitude_m=takeoff_alt,
        yaw_policy=yaw_policy,
        yaw_rad=yaw_rad,
        limits=limits,
        solve_time_s=solve_time,
        rescale_iterations=iterations,
    )
