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
- Estimator errors (`EstimatorConfig.error`), seeded, added to what the autopilot reports and
  flies on while the truth stays untouched. Which of them act depends on the flags the
  autopilot's land detector hands its EKF every loop (`EstimatorFlags`; PX4 EKF2
  `Ekf::controlFusionModes` takes `at_rest`, `in_air` and `gnd_effect` from
  `vehicle_land_detected`):
  * horizontal velocity error, a first-order Gauss-Markov process (w_{k+1} = a w_k +
    sigma sqrt(1 - a^2) n_k, a = exp(-dt/tau)), sigma 5 cm/s, tau 5 s; the horizontal position
    error is its leaky integral (p' = v_err - p / 10 s), about 0.3 m 1-sigma: "tens of cm" as
    PX4 SIH's EKF with its IMU noise (issue 10). At rest (landed, motors idle or off) EKF2
    fuses a zero velocity (`controlZeroVelocityUpdate` on `vehicle_at_rest`): the velocity
    error decays (0.5 s) and gets no new noise, so the estimate sits still where it is; once
    the motors spin on the ground it wanders again.
  * vertical: a 10 cm / 20 s Gauss-Markov process, plus the height channel of the EKF fusing
    the barometer (`Estimator._height_step`, 50 Hz): with the motors spinning the height
    prediction drifts at a seeded rate (0.12-0.22 m/s, random sign; vibration and accelerometer
    errors, our figure), corrected by the baro (white noise 5 cm, gain 0.05 per sample: 0.4 s)
    and pulled back by the GPS height (2 s). While the land detector reports ground effect the
    EKF applies its baro deadzone (`height_fusion`/`baro_height_control.cpp`: "compensate for
    positive static pressure transients (negative vertical position innovations) caused by
    rotor wash ground interaction", EKF2_GND_EFF_DZ, several metres) for GNDEFFECT_TIMEOUT =
    10 s after the last report and only in air (`Ekf::updateGroundEffect`): negative
    innovations are dropped, so an upward drift is no longer corrected and the baro noise is
    rectified upward. Sitting on the ground with the motors spinning (PX4 in OFFBOARD with a
    thrust above the land detector's threshold: in air, ground effect below LNDMC_ALT_GND)
    the estimate climbs about 0.3 m in 2 s in the seeds where the drift points up, as PX4 SIH
    showed ("the estimate drifts up 0.3 m while landed", issue 12); in flight outside ground
    effect the same drift leaves ~5 cm. The reported vertical velocity carries the rate.
  * heading: a seeded bias of 3-6 degrees (random sign) plus a 1 degree / 60 s process.
  The magnitudes are ours, chosen from those observations.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from flightdefs.rotations import FloatArray, quat_multiply

ATTITUDE_ALIGN_S = 1.0
"""Seconds after start before the attitude estimate is usable (tilt and yaw alignment)."""
GPS_DETECT_FRACTION = 0.1
GPS_FIX_FRACTION = 0.5

_SIGMA_V_XY = 0.05  # m/s
_TAU_V_XY = 5.0  # s
_TAU_P_XY = 10.0  # s, leak of the horizontal position error
_TAU_ZUPT = 0.5  # s, zero-velocity fusion at rest
_SIGMA_Z = 0.10  # m
_TAU_Z = 20.0  # s
BARO_PERIOD_NS = 20_000_000
"""The height channel's step: one baro sample (50 Hz)."""
_SIGMA_BARO = 0.05  # m, white baro noise per sample
_BARO_GAIN = 0.05  # EKF height correction per baro sample (0.4 s)
_TAU_GPS_HGT = 2.0  # s, GPS height pulling the estimate back (two-sided)
_SPIN_DRIFT_M_S = (0.12, 0.22)  # height prediction drift while the motors spin, seeded sign
GND_EFFECT_DEADZONE_M = 4.0
"""EKF2_GND_EFF_DZ: negative baro innovations up to this size are dropped in ground effect."""
GND_EFFECT_TIMEOUT_NS = 10_000_000_000
"""EKF2 GNDEFFECT_TIMEOUT: the EKF's ground-effect flag lasts 10 s after the last report."""
_TAU_VZ_REPORT = 0.2  # s, the reported vertical velocity error: the height error's rate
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
class EstimatorFlags:
    """What the land detector tells the EKF each loop (PX4 `vehicle_land_detected` ->
    `Ekf::controlFusionModes`): at rest (zero-velocity fusion), in air, ground effect expected."""

    at_rest: bool = True
    in_air: bool = False
    ground_effect: bool = False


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
        sign = 1.0 if rng.random() < 0.5 else -1.0
        self._heading_bias = sign * math.radians(float(rng.uniform(*_HEADING_BIAS_DEG)))
        self._heading_gm = _SIGMA_HEADING * float(rng.standard_normal())
        up = 1.0 if rng.random() < 0.5 else -1.0
        self.spin_drift_up_m_s = up * float(rng.uniform(*_SPIN_DRIFT_M_S))
        """Height prediction drift (m/s, up positive) while the motors spin (seeded)."""
        self.height_err_up_m = 0.0
        """The baro-fused height channel's error (estimate minus truth, m, up positive)."""
        self._vz_err_up = 0.0  # its rate, as the reported vertical velocity carries it
        self._gnd_effect_ns: int | None = None  # vehicle ns of the last ground-effect report
        self.gnd_effect_active = False
        """The EKF's ground-effect flag (baro deadzone on) after the last step."""
        self._last_ns: int | None = None
        self._last_baro_ns: int | None = None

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
    def apply(self, meas: Any, t_ns: int, flags: EstimatorFlags) -> Any:
        """The measurement `meas` (simulator.Measurement) as this estimator reports it, given
        what the land detector reported (`flags`, vehicle time `t_ns`)."""
        if not self.config.error:
            return meas
        self._step(t_ns, flags)
        pos = np.array(meas.pos_ned_m, dtype=float)
        vel = np.array(meas.vel_ned_m_s, dtype=float)
        pos[:2] += self._p_err
        pos[2] += self._z_err - self.height_err_up_m  # down axis
        vel[:2] += self._v_err
        vel[2] -= self._vz_err_up
        q = yaw_rotated(meas.q_ned_frd, self.heading_bias_rad)
        return replace(meas, pos_ned_m=pos, vel_ned_m_s=vel, q_ned_frd=q)

    def _step(self, t_ns: int, flags: EstimatorFlags) -> None:
        last, self._last_ns = self._last_ns, t_ns
        if self._last_baro_ns is None:
            self._last_baro_ns = t_ns  # the baro samples' grid starts at the first call
        if last is None or t_ns <= last:
            return
        dt = (t_ns - last) * 1e-9
        n = self._rng.standard_normal(4)
        if flags.at_rest:  # zero-velocity fusion: the velocity error decays, the position holds
            self._v_err = self._v_err * math.exp(-dt / _TAU_ZUPT)
            self._p_err = self._p_err + self._v_err * dt
        else:
            self._v_err = _gm(self._v_err, _SIGMA_V_XY, _TAU_V_XY, dt, n[:2])
            self._p_err = self._p_err + (self._v_err - self._p_err / _TAU_P_XY) * dt
        self._z_err = float(_gm(np.array([self._z_err]), _SIGMA_Z, _TAU_Z, dt, n[2:3])[0])
        self._heading_gm = float(
            _gm(np.array([self._heading_gm]), _SIGMA_HEADING, _TAU_HEADING, dt, n[3:4])[0]
        )
        if flags.in_air and flags.ground_effect:
            self._gnd_effect_ns = t_ns
        self.gnd_effect_active = (
            flags.in_air
            and self._gnd_effect_ns is not None
            and t_ns - self._gnd_effect_ns <= GND_EFFECT_TIMEOUT_NS
        )
        before = self.height_err_up_m
        samples = (t_ns - self._last_baro_ns) // BARO_PERIOD_NS
        if samples > 0:
            self._last_baro_ns += samples * BARO_PERIOD_NS
            self.height_err_up_m = self._height_step(
                before, int(samples), not flags.at_rest, self.gnd_effect_active
            )
        rate = (self.height_err_up_m - before) / dt
        self._vz_err_up += (rate - self._vz_err_up) * (dt / (dt + _TAU_VZ_REPORT))

    def _height_step(self, err_up_m: float, samples: int, spinning: bool, deadzone: bool) -> float:
        """`samples` baro periods of the EKF's height channel, from the height error `err_up_m`
        (estimate minus truth, up positive): the prediction drifts while the motors spin, each
        baro sample corrects by `_BARO_GAIN` times its innovation (truth + noise - estimate),
        negative innovations dropped within the deadzone, and the GPS height pulls back."""
        period_s = BARO_PERIOD_NS * 1e-9
        drift = self.spin_drift_up_m_s * period_s if spinning else 0.0
        leak = period_s / _TAU_GPS_HGT
        for noise in _SIGMA_BARO * self._rng.standard_normal(samples):
            err_up_m += drift
            innovation = float(noise) - err_up_m
            if deadzone and innovation < 0.0:
                innovation = (
                    innovation + GND_EFFECT_DEADZONE_M
                    if innovation <= -GND_EFFECT_DEADZONE_M
                    else 0.0
                )
            err_up_m += _BARO_GAIN * innovation - leak * err_up_m
        return err_up_m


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
