"""In-process closed loop: a control law flying a trajectory on a `sitl_plant` Simulator.

No MAVLink, no clock: the law runs every 1/control_rate_hz of simulated time on the
simulator's measurement, its validated setpoint is held (zero-order hold) until the next
step. Everything recorded is returned as arrays (`SimResult`); nothing else is touched but
the simulator object passed in.

Two states per step: the measurement the law saw (the estimate: truth plus the simulator's
configured noise) and, when the simulator exposes it (`truth`), the true state at the same
instant. Tracking metrics are reported against both (`Metrics`).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from flightdefs.rotations import euler_from_quat
from gcs.laws.base import ControlLaw
from gcs.smoothness import Smoothness, smoothness
from gcs.types import AttitudeThrustSetpoint, FloatArray, TorqueThrustSetpoint, VehicleState
from gcs.vehicle_model import ControllerModel
from trajectories import FlatOutput, Trajectory


class _Measurement(Protocol):
    t_ns: int
    pos_ned_m: FloatArray
    vel_ned_m_s: FloatArray
    q_ned_frd: FloatArray
    omega_frd_rad_s: FloatArray


class _TrueState(Protocol):
    pos_ned_m: FloatArray
    vel_ned_m_s: FloatArray
    q_ned_frd: FloatArray
    omega_frd_rad_s: FloatArray


class SimulatorLike(Protocol):
    """What the runner needs of `sitl_plant.simulator.Simulator`."""

    @property
    def t_ns(self) -> int: ...

    def measure(self) -> Any: ...

    def advance(self, duration_ns: int) -> None: ...

    def command_torque(self, thrust_n: float, torque_frd_nm: FloatArray) -> None: ...

    def command_attitude(
        self, q_ned_frd: FloatArray, thrust_n: float, omega_ff_frd_rad_s: FloatArray | None = None
    ) -> None: ...


@dataclass(frozen=True, eq=False)
class SimResult:
    """One closed-loop run, one row per control step (n rows).

    `pos_ned_m` ... `omega_frd_rad_s` are the measurement the law was given (the estimate);
    `truth_*` the simulator's true state at the same vehicle time, or None when the simulator
    has no `truth` (then only the estimate is known). Setpoint columns that a law's output kind
    lacks are NaN: `torque_frd_nm` for attitude laws, `q_sp_ned_frd` / `omega_ff_frd_rad_s` for
    torque laws.
    """

    law: str
    output_kind: str
    t_s: FloatArray  # (n,)
    pos_ned_m: FloatArray  # (n, 3) measured
    vel_ned_m_s: FloatArray  # (n, 3)
    q_ned_frd: FloatArray  # (n, 4)
    omega_frd_rad_s: FloatArray  # (n, 3)
    ref_pos_ned_m: FloatArray  # (n, 3)
    ref_vel_ned_m_s: FloatArray  # (n, 3)
    ref_acc_ned_m_s2: FloatArray  # (n, 3)
    ref_yaw_rad: FloatArray  # (n,)
    thrust_n: FloatArray  # (n,) validated setpoint
    torque_frd_nm: FloatArray  # (n, 3)
    q_sp_ned_frd: FloatArray  # (n, 4)
    omega_ff_frd_rad_s: FloatArray  # (n, 3)
    raw_thrust_n: FloatArray  # (n,) before validation
    sliding_surface: FloatArray  # (n, 4) NED axes + yaw
    v: FloatArray  # (n, 4)
    clamped: FloatArray  # (n,) bool
    clamp_reasons: tuple[str, ...]  # distinct reasons seen, in order
    truth_pos_ned_m: FloatArray | None = None  # (n, 3) true state, same instants
    truth_vel_ned_m_s: FloatArray | None = None  # (n, 3)
    truth_q_ned_frd: FloatArray | None = None  # (n, 4)
    truth_omega_frd_rad_s: FloatArray | None = None  # (n, 3)

    @property
    def pos_err_ned_m(self) -> FloatArray:
        """Measured (estimated) position minus reference: the error the law saw."""
        out: FloatArray = self.pos_ned_m - self.ref_pos_ned_m
        return out

    @property
    def pos_err_truth_ned_m(self) -> FloatArray | None:
        """True position minus reference (None when the truth was not recorded)."""
        if self.truth_pos_ned_m is None:
            return None
        out: FloatArray = self.truth_pos_ned_m - self.ref_pos_ned_m
        return out

    def __len__(self) -> int:
        return int(self.t_s.shape[0])


def state_from_measurement(m: _Measurement) -> VehicleState:
    """The law's input from a simulator measurement (ns -> s)."""
    return VehicleState(m.t_ns * 1e-9, m.pos_ned_m, m.vel_ned_m_s, m.q_ned_frd, m.omega_frd_rad_s)


def run_closed_loop(
    law: ControlLaw,
    trajectory: Trajectory,
    simulator: SimulatorLike,
    *,
    control_rate_hz: float,
    duration_s: float,
    progress: Callable[[float], None] | None = None,
) -> SimResult:
    """Fly `trajectory` with `law` on `simulator` for `duration_s` of simulated time.

    Trajectory time is the simulator's time (the trajectory should start at the simulator's
    current t). `progress`, if given, is called with the fraction done about 20 times. The
    simulator's `truth` (if it has one) is recorded next to each measurement.
    """
    if not control_rate_hz > 0.0:
        raise ValueError(f"control_rate_hz = {control_rate_hz!r}: must be > 0")
    dt_ns = round(1e9 / control_rate_hz)
    n = max(1, round(duration_s * 1e9 / dt_ns))
    rows: list[tuple[Any, ...]] = []  # one tuple per step, in the order of _COLUMNS
    with_truth = hasattr(simulator, "truth")
    truth_rows: list[tuple[FloatArray, ...]] = []
    reasons: list[str] = []
    law_state = law.initial_state()
    report_every = max(1, n // 20)
    nan3, nan4 = np.full(3, np.nan), np.full(4, np.nan)
    sample = trajectory.sample
    for i in range(n):
        st = state_from_measurement(simulator.measure())
        if with_truth:
            tr: _TrueState = simulator.truth  # type: ignore[attr-defined]
            truth_rows.append((tr.pos_ned_m, tr.vel_ned_m_s, tr.q_ned_frd, tr.omega_frd_rad_s))
        ref: FlatOutput = sample(st.t_s)
        out = law.step(law_state, st, ref)
        law_state = out.law_state
        sp = out.setpoint
        if isinstance(sp, TorqueThrustSetpoint):
            simulator.command_torque(sp.thrust_n, sp.torque_frd_nm)
            torque, q_sp, w_ff = sp.torque_frd_nm, nan4, nan3
        else:
            assert isinstance(sp, AttitudeThrustSetpoint)
            simulator.command_attitude(sp.q_ned_frd, sp.thrust_n, sp.omega_ff_frd_rad_s)
            torque, q_sp, w_ff = nan3, sp.q_ned_frd, sp.omega_ff_frd_rad_s
        d = out.diagnostics
        if d.clamped and d.clamp_reason not in reasons:
            reasons.append(d.clamp_reason)
        rows.append((
            st.t_s, st.pos_ned_m, st.vel_ned_m_s, st.q_ned_frd, st.omega_frd_rad_s,
            ref.pos_ned_m, ref.vel_ned_m_s, ref.acc_ned_m_s2, ref.yaw_rad, sp.thrust_n,
            torque, q_sp, w_ff, out.raw_setpoint.thrust_n, d.sliding_surface, d.v, d.clamped,
        ))  # fmt: skip
        simulator.advance(dt_ns)
        if progress is not None and (i + 1) % report_every == 0:
            progress((i + 1) / n)
    arrays = {
        k: np.array(v, dtype=bool if k == "clamped" else float)
        for k, v in zip(_COLUMNS, zip(*rows, strict=True), strict=True)
    }
    truth: dict[str, Any] = {}
    if with_truth:
        columns = zip(*truth_rows, strict=True)
        truth = {k: np.array(v, dtype=float) for k, v in zip(_TRUTH_COLUMNS, columns, strict=True)}
    return SimResult(
        law=law.name, output_kind=law.output_kind, clamp_reasons=tuple(reasons), **arrays, **truth
    )


_TRUTH_COLUMNS = (
    "truth_pos_ned_m",
    "truth_vel_ned_m_s",
    "truth_q_ned_frd",
    "truth_omega_frd_rad_s",
)
_COLUMNS = (
    "t_s",
    "pos_ned_m",
    "vel_ned_m_s",
    "q_ned_frd",
    "omega_frd_rad_s",
    "ref_pos_ned_m",
    "ref_vel_ned_m_s",
    "ref_acc_ned_m_s2",
    "ref_yaw_rad",
    "thrust_n",
    "torque_frd_nm",
    "q_sp_ned_frd",
    "omega_ff_frd_rad_s",
    "raw_thrust_n",
    "sliding_surface",
    "v",
    "clamped",
)


@dataclass(frozen=True)
class Metrics:
    """Tracking and control-quality figures of one run (see docs/theory.md (Part III)).

    `rms_pos_err_m`, `max_pos_err_m` and `final_pos_err_m` are against the estimate (the
    measured position the law saw), as they always were; `rms_pos_err_est_m` repeats the RMS
    under an explicit name, and the `*_truth_m` fields are the same figures against the true
    position (NaN when the run recorded no truth). Without measurement noise both agree.
    """

    rms_pos_err_m: float
    max_pos_err_m: float
    final_pos_err_m: float
    effort: float  # RMS collective thrust command, N
    chattering: float  # total variation per second of the normalised commands, 1/s
    rms_pos_err_est_m: float = math.nan
    rms_pos_err_truth_m: float = math.nan
    max_pos_err_truth_m: float = math.nan
    final_pos_err_truth_m: float = math.nan


def control_channels(result: SimResult, model: ControllerModel) -> FloatArray:
    """(n, 4) commands normalised to their range: thrust / F_max, then for torque laws the
    three torques / max torque, for attitude laws roll, pitch / max tilt and yaw rate
    feed-forward / max body rate."""
    thrust = result.thrust_n / model.max_collective_thrust_n
    if result.output_kind == "torque":
        rest = result.torque_frd_nm / np.asarray(model.max_torque_frd_nm)
    else:
        tilt = math.radians(model.max_tilt_deg)
        rp = np.array([euler_from_quat(q)[:2] for q in result.q_sp_ned_frd]) / tilt
        yaw_rate = result.omega_ff_frd_rad_s[:, 2:3] / model.max_body_rate_rad_s
        rest = np.hstack((rp, yaw_rate))
    out: FloatArray = np.column_stack((thrust, rest))
    return out


def compute_metrics(result: SimResult, model: ControllerModel) -> Metrics:
    """RMS / max / final position error (estimate and truth), RMS thrust, chattering index."""
    err = np.linalg.norm(result.pos_err_ned_m, axis=1)
    truth_err = result.pos_err_truth_ned_m
    nan = math.nan
    t_rms = t_max = t_final = nan
    if truth_err is not None:
        e = np.linalg.norm(truth_err, axis=1)
        t_rms, t_max, t_final = float(np.sqrt(np.mean(e**2))), float(np.max(e)), float(e[-1])
    duration = float(result.t_s[-1] - result.t_s[0]) if len(result) > 1 else 1.0
    u = control_channels(result, model)
    tv = float(np.sum(np.abs(np.diff(u, axis=0)))) if len(result) > 1 else 0.0
    rms = float(np.sqrt(np.mean(err**2)))
    return Metrics(
        rms_pos_err_m=rms,
        max_pos_err_m=float(np.max(err)),
        final_pos_err_m=float(err[-1]),
        effort=float(np.sqrt(np.mean(result.thrust_n**2))),
        chattering=tv / duration,
        rms_pos_err_est_m=rms,
        rms_pos_err_truth_m=t_rms,
        max_pos_err_truth_m=t_max,
        final_pos_err_truth_m=t_final,
    )


def setpoint_smoothness(result: SimResult, model: ControllerModel) -> Smoothness:
    """`gcs.smoothness` of a run's validated setpoints: thrust normalised by the vehicle's
    F_max (PX4's normalised thrust for a vehicle hovering at 0.5), the attitude setpoints of
    an attitude law (a torque law has none: its attitude figure is NaN)."""
    thrust = result.thrust_n / model.max_collective_thrust_n
    q_sp = None if result.output_kind == "torque" else result.q_sp_ned_frd
    return smoothness(result.t_s, thrust, q_sp)
