"""The batched engine: N flights of one law advanced together on numpy arrays.

It runs the closed loop of `gcs.sim.run_closed_loop` for N vehicles at once: at every control
instant the truth is recorded, each vehicle is measured (`sitl_plant.batch.BatchVehicles`,
the `Simulator` on arrays), the measurement goes through the link model
(`gcs.sweep.linkmodel`, same maths as `LinkedSimulator`), the reference is sampled, the
batched law steps (`gcs.sweep.laws`) and its validated setpoint is held for the physics steps
of one control period. The result columns are accumulated on the fly (`gcs.sweep.metrics`),
so memory does not grow with the flight. Vehicles whose flight is shorter (time_scale) keep
being simulated but stop counting.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from gcs.sweep.laws import BATCHED_LAWS, BatchRef, BatchState
from gcs.sweep.linkmodel import MAX_EXTRAPOLATION_S, used_indices
from gcs.sweep.metrics import MetricSet, StepData
from gcs.sweep.scenario import (
    CampaignConfig,
    FlightSetup,
    TimeScaled,
    build_setup,
    control_steps,
    scaled_sample,
)
from gcs.sweep.single import metric_context
from gcs.sweep.space import Sample
from sitl_plant.batch import BatchVehicles

Arr = np.ndarray[Any, np.dtype[np.float64]]


class _Link:
    """The link model for N vehicles: which measurement each law gets, moved to now."""

    def __init__(self, setups: list[FlightSetup], n_max: int, dt_ns: int) -> None:
        self.dt_ns = dt_ns
        self.transparent = all(s.link.transparent for s in setups)
        if self.transparent:
            return
        used = np.zeros((len(setups), n_max), dtype=np.int64)
        for i, s in enumerate(setups):
            _, n = control_steps_for(s, dt_ns)
            u = used_indices(s.link, s.seed, n, dt_ns)
            used[i, :n] = u
            used[i, n:] = np.arange(n, n_max)
        self.used = used
        self.depth = int(np.max(np.arange(n_max)[None, :] - used)) + 1
        self.hist = np.zeros((self.depth, 13, len(setups)))
        self.cols = np.arange(len(setups))

    def apply(self, k: int, meas: list[Arr]) -> list[Arr]:
        if self.transparent:
            return meas
        self.hist[k % self.depth] = np.stack(meas)
        j = self.used[:, k]
        src = self.hist[j % self.depth, :, self.cols].T  # (13, N)
        stale = j < k
        if not np.any(stale):
            return meas
        dt = np.minimum(((k - j) * self.dt_ns) * 1e-9, MAX_EXTRAPOLATION_S)
        out = [src[i].copy() for i in range(13)]
        pos = [src[i] + src[3 + i] * dt for i in range(3)]
        w0, w1, w2 = src[10], src[11], src[12]
        wn = np.sqrt(w0 * w0 + w1 * w1 + w2 * w2)
        rot = wn >= 1e-12
        half = 0.5 * wn * dt
        c = np.cos(half)
        sn = np.sin(half) / np.where(rot, wn, 1.0)
        bx, by, bz = sn * w0, sn * w1, sn * w2
        aw, ax, ay, az = src[6], src[7], src[8], src[9]
        rw = aw * c - ax * bx - ay * by - az * bz
        rx = aw * bx + ax * c + ay * bz - az * by
        ry = aw * by - ax * bz + ay * c + az * bx
        rz = aw * bz + ax * by - ay * bx + az * c
        inv = 1.0 / np.sqrt(rw * rw + rx * rx + ry * ry + rz * rz)
        inv = np.where(rw < 0.0, -inv, inv)
        moved = stale & (dt > 0.0)
        for i in range(3):
            out[i] = np.where(moved, pos[i], src[i])
        for i, comp in enumerate((rw, rx, ry, rz)):
            out[6 + i] = np.where(moved & rot, comp * inv, src[6 + i])
        fresh = ~stale
        return [np.where(fresh, meas[i], out[i]) for i in range(13)]


def control_steps_for(setup: FlightSetup, dt_ns: int) -> tuple[int, int]:
    return dt_ns, max(1, round(setup.duration_s * 1e9 / dt_ns))


class _Reference:
    """The reference of every vehicle at a control instant: one shared sample when no vehicle
    is time-scaled, else the base trajectory at each vehicle's own time."""

    def __init__(self, setups: list[FlightSetup]) -> None:
        self.n = len(setups)
        self.shared = all(s.time_scale == 1.0 for s in setups)
        self.traj = setups[0].trajectory
        base = setups[0].trajectory
        self.base = base.base if isinstance(base, TimeScaled) else base
        self.factors = np.array([s.time_scale for s in setups])

    def at(self, t_s: float) -> BatchRef:
        if self.shared:
            return BatchRef.from_flat(self.traj.sample(t_s), self.n)
        return BatchRef.from_batch(scaled_sample(self.base, np.full(self.n, t_s), self.factors))


def fly_setups(cfg: CampaignConfig, setups: list[FlightSetup]) -> list[dict[str, float]]:
    """Fly the setups (one law) together; the metric columns of each."""
    name = setups[0].law_name
    dt_ns, _ = control_steps(cfg, setups[0].duration_s)
    n_steps = np.array([control_steps(cfg, s.duration_s)[1] for s in setups])
    n_max = int(n_steps.max())
    plant = BatchVehicles(
        [s.params for s in setups],
        [s.initial_state for s in setups],
        model=cfg.plant,
        physics_rate_hz=cfg.physics_rate_hz,
        winds=[s.wind for s in setups],
        noises=[s.noise for s in setups],
        seeds=[s.seed for s in setups],
    )
    law = BATCHED_LAWS[name]([s.law for s in setups])
    link = _Link(setups, n_max, dt_ns)
    reference = _Reference(setups)
    scale = np.array([s.thrust_scale for s in setups])
    metrics = MetricSet(metric_context(cfg, [s.law for s in setups], dt_ns * 1e-9, n_max))
    law_state = law.initial_state()
    nan3 = np.full((len(setups), 3), np.nan)
    nan4 = np.full((len(setups), 4), np.nan)
    with np.errstate(all="ignore"):
        for k in range(n_max):
            t_s = (k * dt_ns) * 1e-9
            truth_pos, truth_q = plant.truth()
            m = link.apply(k, plant.measure())
            st = BatchState(
                t_s,
                (m[0], m[1], m[2]),
                (m[3], m[4], m[5]),
                (m[6], m[7], m[8], m[9]),
                (m[10], m[11], m[12]),
            )
            ref = reference.at(t_s)
            out, law_state = law.step(law_state, st, ref)
            if out.q is not None:
                assert out.omega_ff is not None
                plant.command_attitude(out.q, out.thrust_n * scale, out.omega_ff)
                q_sp, torque = np.stack(out.q, axis=1), nan3
            else:
                assert out.torque is not None
                plant.command_torque(out.thrust_n, out.torque)
                q_sp, torque = nan4, np.stack(out.torque, axis=1)
            metrics.update(
                StepData(
                    t_s=t_s,
                    active=k < n_steps,
                    truth_pos_ned_m=truth_pos,
                    truth_q_ned_frd=truth_q,
                    est_pos_ned_m=np.stack(st.pos, axis=1),
                    ref_pos_ned_m=np.stack(ref.pos, axis=1),
                    thrust_n=out.thrust_n,
                    raw_thrust_n=out.raw_thrust_n,
                    q_sp_ned_frd=q_sp,
                    torque_frd_nm=torque,
                    clamped=out.clamped,
                )
            )
            plant.advance(dt_ns)
    cols = metrics.finish()
    return [{c: float(v[i]) for c, v in cols.items()} for i in range(len(setups))]


def fly_batch(cfg: CampaignConfig, law: str, samples: list[Sample]) -> list[dict[str, float]]:
    """The metric columns of `law` on every sample, flown together (one row per sample)."""
    return fly_setups(cfg, [build_setup(cfg, law, s) for s in samples])
