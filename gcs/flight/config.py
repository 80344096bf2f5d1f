"""What one flight is told: the frozen, typed configuration of the flight core, the geofence,
the phase timers and the exit codes.

Clocks: every timer below says which clock it runs on. "vehicle" = the vehicle's clock (its
telemetry stamps, TIMESYNC-mapped; in lockstep the tick counter, so a slow host changes nothing);
it is unknown until the first state or TIMESYNC answer, so nothing before that (CONNECT,
PREFLIGHT) is timed on it. "link" = the clock that stamps the log (host monotonic; in lockstep
the lockstep clock, which advances one period per tick sent: vehicle time without the
vehicle's boot offset), known from the start. "wall" = the host's monotonic clock (bounds on
how long a human waits, also in lockstep).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Literal

import numpy as np

if TYPE_CHECKING:
    from gcs.mission import Mission
    from trajectories import FeasibilityReport

EXIT_OK = 0
EXIT_ABORTED = 1  # the flight started and was aborted (vehicle handed to HOLD/LAND or pilot)
EXIT_BAD_INPUT = 2  # bad input or refused by our preflight (UserError)
EXIT_LINK = 3  # link failure: unreachable endpoint, no heartbeat, no answers
EXIT_REFUSED = 4  # the vehicle refused: arming, takeoff or the offboard mode

# phase timers (vehicle clock unless the name or comment says link or wall)
PRESTREAM_S = 1.2  # PX4 wants > 2 Hz for > 1 s before OFFBOARD
HOLD_SETTLE_S = 1.0
TRACK_SETTLE_S = 0.5  # hover at the end point before handing over
TAKEOFF_TIMEOUT_S = 30.0
LAND_TIMEOUT_S = 60.0
MODE_TIMEOUT_S = 3.0
HANDOVER_TIMEOUT_S = 3.0  # vehicle; the handover wait is also bounded on the wall clock
# link clock, and the same on the wall clock: how long the preflight waits for the vehicle's
# position estimate (--preflight-timeout). ArduCopter SITL needs ~40 s for its EKF origin, a
# real GPS outdoors from a cold start up to a few minutes (a cold-start TTFF of 30-60 s, then
# the EKF's own checks): 300 s covers a cold start and still ends a forgotten session.
PREFLIGHT_TIMEOUT_S = 300.0
PREFLIGHT_NOTE_EVERY_S = 10.0  # link: repeat the "waiting for ..." event this often
EKF_ORIGIN_RESEND_S = 1.0  # link: SET_GPS_GLOBAL_ORIGIN again until the vehicle confirms it
SYS_STATUS_WAIT_S = 3.0  # link: wait this long for a SYS_STATUS (is there a GPS?) before flying
ARM_TIMEOUT_WALL_S = 5.0
DISARM_HEARTBEAT_LAG_S = 0.5  # vehicle: a disarmed heartbeat this early in TAKEOFF may lag
DISARM_RETRY_S = 1.0  # vehicle: a refused disarm is asked again this often
MAX_EXTRAPOLATION_S = 0.2
# vehicle: the link's round trip (TIMESYNC, smallest recent) above which the core hands over
# (--max-delay), held that long before it does; also the predictor's longest horizon
MAX_LOOP_DELAY_S = 0.3
DELAY_BOUND_HOLD_S = 0.5
# the autopilot's attitude loop as a first-order lag (s), for the delay predictor: PX4's
# MC_ROLL_P / MC_PITCH_P default 6.5 (rate setpoint per rad of error) is a 0.15 s lag; the
# emulator's bundled vehicles run 12-16 (0.06-0.08 s); ArduCopter's ATC_ANG_RLL_P 4.5: 0.22 s
ATTITUDE_LAG_S = 0.1
STATUS_PERIOD_WALL_S = 0.2

TAKEOFF_MIN_TOLERANCE_M = 0.2  # a real vehicle's altitude hold wanders by about 0.1 m
TAKEOFF_REL_TOLERANCE = 0.1
TAKEOFF_STILL_M_S = 0.2  # nearly still: a real estimator hovering shows ~0.1 m/s of noise
GEOFENCE_MARGIN_M = 3.0

AutopilotChoice = Literal["auto", "px4", "ardupilot"]


@dataclass(frozen=True)
class Geofence:
    """A cylinder around the mission origin: horizontal radius and height above it (m).

    The centre is where the mission is placed, in the EKF's local frame (LOCAL_POSITION_NED):
    the placed trajectory's start, i.e. for origin "takeoff" where the vehicle stood when it
    armed, whatever the EKF origin or home are (a second flight starts where the first ended)."""

    radius_m: float
    max_height_m: float

    def breached(self, pos_ned_m: np.ndarray[Any, Any], centre_ned_m: np.ndarray[Any, Any]) -> str:
        """Why the fence is breached ("" when inside)."""
        p, c = pos_ned_m.tolist(), centre_ned_m.tolist()  # plain floats: called every step
        d = math.hypot(p[0] - c[0], p[1] - c[1])
        h = c[2] - p[2]
        if d > self.radius_m:
            return f"{d:.1f} m from the mission origin (fence {self.radius_m:.1f} m)"
        if h > self.max_height_m:
            return f"{h:.1f} m above the mission origin (fence {self.max_height_m:.1f} m)"
        return ""


def geofence_for(mission: Mission, radius_m: float | None, height_m: float | None) -> Geofence:
    """A cylinder around the mission origin covering the mission's extent plus 3 m (either
    dimension overridden by `--fence-radius` / `--fence-height`)."""
    traj = mission.trajectory
    pts = traj.sample_many(np.linspace(traj.t0_s, traj.t0_s + traj.duration_s, 400)).pos_ned_m
    rel = pts - pts[0]
    extent = float(np.max(np.hypot(rel[:, 0], rel[:, 1])))
    top = float(np.max(-rel[:, 2])) + mission.takeoff_altitude_m
    return Geofence(
        radius_m=radius_m if radius_m is not None else extent + GEOFENCE_MARGIN_M,
        max_height_m=height_m if height_m is not None else top + GEOFENCE_MARGIN_M,
    )


Pace = Literal["deadline", "telemetry"]
PACES: tuple[Pace, ...] = ("deadline", "telemetry")
# the pace that tracked as well or better under --delay-ms 10 on both personalities
# (docs/theory.md Part IV §6, "The loop's pace"; benchmarks/README.md)
DEFAULT_PACE: Pace = "deadline"
# telemetry pace: a state is missing when none came within this many state intervals of the
# previous one (half an interval over one: the stream's own jitter is not a gap)
STATE_GAP_INTERVALS = 1.5


@dataclass(frozen=True)
class FlightConfig:
    """Everything the flight core needs besides the vehicle port, the law and the log."""

    mission: Mission
    rate_hz: float
    lockstep: bool = False
    autopilot: AutopilotChoice = "auto"
    allow_set_params: bool = False  # --yes: gcs may set GUID_OPTIONS and ATC_ANGLE_BOOST
    allow_torque_control: bool = False
    max_pos_err_m: float = 1.0
    stale_after_s: float = 0.5  # age of the newest state: receive age (link) or stamp (vehicle)
    geofence: Geofence | None = None
    heartbeat_timeout_s: float = 3.0  # link clock: age of the newest vehicle heartbeat
    invert_thr_mdl_fac: bool = False
    hover_thrust_norm: float | None = None  # --hover-thrust: only if the parameter is unreadable
    status: bool = True
    preflight_timeout_s: float = PREFLIGHT_TIMEOUT_S  # link clock (and wall): the position wait
    ekf_origin: tuple[float, float, float] | None = None  # --ekf-origin: lat, lon deg, alt m AMSL
    link_capacity_bytes_s: float | None = None  # --baud N / a serial URL: N / 10 bytes/s
    estimate_hover: bool = True  # the online hover-thrust estimate feeds the thrust map
    # vehicle s: the link's round trip above which the core hands the vehicle to HOLD
    # (--max-delay); also the predictor's longest horizon
    max_loop_delay_s: float = MAX_LOOP_DELAY_S
    attitude_lag_s: float = ATTITUDE_LAG_S  # the delay predictor's attitude-loop lag (s)
    predict_delay: bool = True  # predict over the measured delay (gcs/flight/predictor.py)
    # wall: a control loop silent this long while streaming has hung (gcs/flight/watchdog.py)
    loop_watchdog_s: float = 0.5
    # what wakes the real-time loop (gcs/flight/pymavlink_port.py): "deadline", an absolute
    # deadline per period; "telemetry", a complete new state (the deadline then only watches
    # for missing telemetry). Lockstep is paced by the vehicle's ticks either way.
    pace: Pace = DEFAULT_PACE

    @property
    def period_s(self) -> float:
        return 1.0 / self.rate_hz

    @property
    def takeoff_altitude_m(self) -> float:
        return float(self.mission.takeoff_altitude_m)

    @property
    def feasibility(self) -> Callable[[], FeasibilityReport]:
        return self.mission.feasibility
