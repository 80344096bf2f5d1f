"""The emulated autopilot's state estimator: warm-up, GPS, EKF origin and estimator-like errors.

Pure: explicit state, a seeded generator, no clock (the caller passes vehicle time). What it
models, with the sources the figures come from:

- Warm-up (`EstimatorConfig.warmup_s`, vehicle seconds after the emulator started): the
  attitude is usable after `min(ATTITUDE_ALIGN_S, warmup)`, the GPS is detected at 10 % and
  has a 3D fix at 50 % of the warm-up, the horizontal position (and, with GPS, the EKF origin)
  is valid at the end of it. ArduCopter SITL needs ~40 s (observed: DESIGN.md §4); PX4 SITL
  sets EKF2_REQ_GPS_H = 0.5 s ("Speedup SITL startup", ROMFS/px4fmu_common/init.d-posix/rcS)
  instead of the 10 s default (`_min_gps_health_time_us`, EKF/gps_checks.cpp), so SIH has a
  position a few seconds after boot: 5 s here (our figure: tilt alignment + GPS start + 0.5 s).
- Without GPS (motion capture: the autopilot fuses an external position we do not model), the
  local position is valid after the warm-up, but there is no EKF origin until a client sends
  SET_GPS_GLOBAL_ORIGIN (`set_origin`).
- Estimator errors (`EstimatorConfig.error`), all seeded first-order Gauss-Markov processes
  (w_{k+1} = a w_k + sigma sqrt(1 - a^2) n_k, a = exp(-dt/tau)), added to what the autopilot
  reports and flies on while the truth stays untouched:
  * horizontal velocity error, sigma 5 cm/s, tau 5 s; the horizontal position error is its
    leaky integral (p' = v_err - p / 10 s), about 0.3 m 1-sigma: "tens of cm" as PX4 SIH's EKF
    with its IMU noise (issue 10);
  * vertical: a 10 cm / 20 s process plus, while the vehicle stands on the ground, a drift of
    the estimate upward towards a seeded 0.25-0.35 m (time constant 10 s) that decays again in
    flight (5 s): the baro drift observed on PX4 SIH ("the estimate drifts up 0.3 m while
    landed", issue 12); the reported vertical velocity carries the drift's rate;
  * heading: a seeded bias of 3-6 degrees (random sign) plus a 1 degree / 60 s process.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from trajectories.rotations import FloatArray, quat_multiply

ATTITUDE_ALIGN_S = 1.0
"""Seconds after start before the attitude estimate is usable (tilt and yaw alignment)."""
GPS_DETECT_FRACTION = 0.1
GPS_FIX_FRACTION = 0.5

_SIGMA_V_XY = 0.05  # m/s
_TAU_V_XY = 5.0  # s
_TAU_P_XY = 10.0  # s, leak of the horizontal position error
_SIGMA_Z = 0.10  # m
_TAU_Z = 20.0  # s
_LANDED_DRIFT_M = (0.25, 0.35)  # upward drift of the estimate while on the ground
_TAU_DRIFT_LANDED = 10.0  # s
_TAU_DRIFT_AIR = 5.0  # s
_HEADING_BIAS_DEG = (3.0, 6.0)
_SIGMA_HEADING = math.radians(1.0)
_TAU_HEADING = 60.0  # s


@dataclass(frozen=True)
class EstimatorConfig:
    """What the estimator is like: warm-up time (s), GPS or not, errors on or off, seed."""

    warmup_s: float = 0.0
    gps: bool = True
    error: bool = False
    seed: int = 0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.warmup_s) and 0.0 <= self.warmup_s <= 86_400.0):
            raise ValueError(f"estimator warm-up {self.warmup_s!r} s: need 0 <= s <= 86400")


@dataclass(frozen=True)
class EstimatorStatus:
    """What the estimator can offer at one vehicle time."""

    attitude: bool  # attitude estimate usable (tilt and yaw aligned)
    gps_detected: bool
    gps_fix_3d: bool
    local_position: bool  # horizontal position and velocity valid
    origin_lla: tuple[float, float, float] | None  # EKF origin (deg, deg, m AMSL) once set

    @property
    def global_position(self) -> bool:
        return self.local_position and self.origin_lla is not None

    @property
    def gps_fix_type(self) -> int:
        """GPS_RAW_INT fix_type: 0 no GPS, 1 no fix, 3 3D fix."""
        return 3 if self.gps_fix_3d else (1 if self.gps_detected else 0)


class Estimator:
    """Warm-up state machine, EKF origin and the error processes of one vehicle."""

    def __init__(
        self, config: EstimatorConfig, start_ns: int, gps_origin_lla: tuple[float, float, float]
    ) -> None:
        self.config = config
        self.start_ns = start_ns
        self._gps_origin = gps_origin_lla
        self._origin: tuple[float, float, float] | None = None
        self._origin_set_ns: int | None = None
        rng = np.random.default_rng(np.random.SeedSequence([config.seed, 0x45535449]))
        self._rng = rng
        self._v_err = _SIGMA_V_XY * rng.standard_normal(2)
        self._p_err = 0.2 * rng.standard_normal(2)
        self._z_err = _SIGMA_Z * float(rng.standard_normal())
        self._drift = 0.0
        self._drift_target = -float(rng.uniform(*_LANDED_DRIFT_M))  # down axis: up is negative
        sign = 1.0 if rng.random() < 0.5 else -1.0
        self._heading_bias = sign * math.radians(float(rng.uniform(*_HEADING_BIAS_DEG)))
        self._heading_gm = _SIGMA_HEADING * float(rng.standard_normal())
        self._last_ns: int | None = None
        self._drift_rate = 0.0

    # ------------------------------------------------------------------ warm-up and origin
    def elapsed_s(self, t_ns: int) -> float:
        return (t_ns - self.start_ns) * 1e-9

    def milestones_s(self) -> dict[str, float]:
        """Start-relative times (s) of the warm-up milestones (for status texts)."""
        w = self.config.warmup_s
        out = {"attitude": min(ATTITUDE_ALIGN_S, w), "position": w}
        if self.config.gps:
            out["gps_detected"] = GPS_DETECT_FRACTION * w
            out["gps_fix"] = GPS_FIX_FRACTION * w
        return out

    def status(self, t_ns: int) -> EstimatorStatus:
        t = self.elapsed_s(t_ns)
        m = self.milestones_s()
        gps = self.config.gps
        local = t >= m["position"]
        origin = self._origin
        if gps and local:
            origin = self._gps_origin
        return EstimatorStatus(
            attitude=t >= m["attitude"],
            gps_detected=gps and t >= m["gps_detected"],
            gps_fix_3d=gps and t >= m["gps_fix"],
            local_position=local,
            origin_lla=origin,
        )

    def set_origin(self, lat_deg: float, lon_deg: float, alt_m: float) -> bool:
        """SET_GPS_GLOBAL_ORIGIN: taken only when GPS is not the position source."""
        values = (lat_deg, lon_deg, alt_m)
        if self.config.gps or not all(map(math.isfinite, values)):
            return False
        if not (-90.0 <= lat_deg <= 90.0 and -180.0 <= lon_deg <= 180.0):
            return False
        self._origin = values
        return True

    @property
    def heading_bias_rad(self) -> float:
        """Estimated minus true heading (rad); 0 without estimator errors."""
        if not self.config.error:
            return 0.0
        return self._heading_bias + self._heading_gm

    # ------------------------------------------------------------------ errors
    def apply(self, meas: Any, t_ns: int, on_ground: bool) -> Any:
        """The measurement `meas` (simulator.Measurement) as this estimator reports it."""
        if not self.config.error:
            return meas
        self._step(t_ns, on_ground)
        pos = np.array(meas.pos_ned_m, dtype=float)
        vel = np.array(meas.vel_ned_m_s, dtype=float)
        pos[:2] += self._p_err
        pos[2] += self._z_err + self._drift
        vel[:2] += self._v_err
        vel[2] += self._drift_rate
        q = yaw_rotated(meas.q_ned_frd, self.heading_bias_rad)
        return replace(meas, pos_ned_m=pos, vel_ned_m_s=vel, q_ned_frd=q)

    def _step(self, t_ns: int, on_ground: bool) -> None:
        last, self._last_ns = self._last_ns, t_ns
        if last is None or t_ns <= last:
            return
        dt = (t_ns - last) * 1e-9
        n = self._rng.standard_normal(4)
        self._v_err = _gm(self._v_err, _SIGMA_V_XY, _TAU_V_XY, dt, n[:2])
        self._p_err = self._p_err + (self._v_err - self._p_err / _TAU_P_XY) * dt
        self._z_err = float(_gm(np.array([self._z_err]), _SIGMA_Z, _TAU_Z, dt, n[2:3])[0])
        self._heading_gm = float(
            _gm(np.array([self._heading_gm]), _SIGMA_HEADING, _TAU_HEADING, dt, n[3:4])[0]
        )
        target, tau = (
            (self._drift_target, _TAU_DRIFT_LANDED) if on_ground else (0.0, _TAU_DRIFT_AIR)
        )
        new = target + (self._drift - target) * math.exp(-dt / tau)
        self._drift_rate = (new - self._drift) / dt
        self._drift = new


def _gm(x: FloatArray, sigma: float, tau: float, dt: float, noise: FloatArray) -> FloatArray:
    """One exact step of a stationary first-order Gauss-Markov process."""
    a = math.exp(-dt / tau)
    out: FloatArray = a * x + sigma * math.sqrt(1.0 - a * a) * noise
    return out


def yaw_rotated(q_ned_frd: FloatArray, yaw_rad: float) -> FloatArray:
    """q_ned_frd turned by `yaw_rad` about the world (NED) z axis."""
    if yaw_rad == 0.0:
        return np.asarray(q_ned_frd, dtype=float)
    half = 0.5 * yaw_rad
    qz = np.array([math.cos(half), 0.0, 0.0, math.sin(half)])
    out = quat_multiply(qz, np.asarray(q_ned_frd, dtype=float))
    return out if out[0] >= 0.0 else -out
