"""The one-by-one reference flight: today's `gcs.sim.run_closed_loop` on a `Simulator`.

The only things added around it are the documented measurement model (`LinkedSimulator`:
link delay/jitter/loss, hover thrust scale, truth recording) and, for the worst-case logs, a
law wrapper that keeps every step. With a transparent link and hover=nominal this is exactly
`gcs.sim` as `gcs paper` uses it. The batched engine is checked against this path.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from gcs.laws.base import ControlLaw, LawStep, OutputKind
from gcs.sim import SimResult, run_closed_loop
from gcs.sweep.linkmodel import LinkedSimulator
from gcs.sweep.metrics import MetricContext, MetricSet, StepData
from gcs.sweep.scenario import CampaignConfig, FlightSetup, control_steps, mission_of
from gcs.types import VehicleState
from sitl_plant.simulator import Simulator
from trajectories import FlatOutput


@dataclass
class RecordingLaw:
    """A law that remembers every (state, reference, step) it was given (for MCAP logs)."""

    law: ControlLaw
    steps: list[tuple[VehicleState, FlatOutput, LawStep]] = field(default_factory=list)

    @property
    def name(self) -> str:
        return self.law.name

    @property
    def output_kind(self) -> OutputKind:
        return self.law.output_kind

    def initial_state(self) -> Any:
        return self.law.initial_state()

    def step(self, law_state: Any, state: VehicleState, ref: FlatOutput) -> LawStep:
        out = self.law.step(law_state, state, ref)
        self.steps.append((state, ref, out))
        return out


@dataclass(frozen=True, eq=False)
class SingleFlight:
    """One flight flown alone: the closed-loop result (with the truth at every control step,
    `SimResult.truth_*`), its wall time, and every law step when recorded."""

    setup: FlightSetup
    result: SimResult
    wall_s: float
    steps: list[tuple[VehicleState, FlatOutput, LawStep]] | None = None

    @property
    def truth_pos_ned_m(self) -> np.ndarray[Any, Any]:
        """(n, 3) true position at each control step (gcs.sim's record)."""
        out = self.result.truth_pos_ned_m
        assert out is not None  # LinkedSimulator exposes the truth
        return out

    @property
    def truth_q_ned_frd(self) -> np.ndarray[Any, Any]:
        """(n, 4) true attitude at each control step."""
        out = self.result.truth_q_ned_frd
        assert out is not None
        return out


def make_simulator(cfg: CampaignConfig, setup: FlightSetup) -> Simulator:
    return Simulator(
        setup.params,
        model=cfg.plant,
        physics_rate_hz=cfg.physics_rate_hz,
        initial_state=setup.initial_state,
        wind=setup.wind,
        noise=setup.noise,
        seed=setup.seed,
    )


def fly_single(cfg: CampaignConfig, setup: FlightSetup, *, record: bool = False) -> SingleFlight:
    """Fly `setup` alone with `gcs.sim.run_closed_loop`."""
    dt_ns, n = control_steps(cfg, setup.duration_s)
    sim = make_simulator(cfg, setup)
    linked = LinkedSimulator(sim, setup.link, setup.seed, n, dt_ns, setup.thrust_scale)
    law: Any = RecordingLaw(setup.law) if record else setup.law
    t0 = time.perf_counter()
    result = run_closed_loop(
        law,
        setup.trajectory,
        linked,
        control_rate_hz=cfg.control_rate_hz,
        duration_s=setup.duration_s,
    )
    wall = time.perf_counter() - t0
    return SingleFlight(setup, result, wall, law.steps if record else None)


def metric_context(
    cfg: CampaignConfig, laws: list[ControlLaw], dt_s: float, n_steps: int
) -> MetricContext:
    """The accumulators' context for a batch of flights of one law (one entry per flight;
    `n_steps`: control steps of the longest)."""
    model = mission_of(cfg).vehicle_model
    limits = [law.limits for law in laws]  # type: ignore[attr-defined]
    return MetricContext(
        n=len(laws),
        dt_s=dt_s,
        output_kind=laws[0].output_kind,
        max_thrust_n=np.array([lim.max_thrust_n for lim in limits]),
        min_thrust_n=np.array([lim.min_thrust_n for lim in limits]),
        max_collective_thrust_n=model.max_collective_thrust_n,
        max_torque_frd_nm=np.asarray(model.max_torque_frd_nm, dtype=float),
        fail_error_m=cfg.fail_error_m,
        n_steps=n_steps,
    )


def single_metrics(cfg: CampaignConfig, flight: SingleFlight) -> dict[str, float]:
    """The result columns of one flight (the same accumulators as the batched engine)."""
    r = flight.result
    dt_ns, n = control_steps(cfg, flight.setup.duration_s)
    ms = MetricSet(metric_context(cfg, [flight.setup.law], dt_ns * 1e-9, n))
    one = np.ones(1, dtype=bool)
    truth_pos, truth_q = flight.truth_pos_ned_m, flight.truth_q_ned_frd
    for k in range(len(r)):
        ms.update(
            StepData(
                t_s=float(r.t_s[k]),
                active=one,
                truth_pos_ned_m=truth_pos[k : k + 1],
                truth_q_ned_frd=truth_q[k : k + 1],
                est_pos_ned_m=r.pos_ned_m[k : k + 1],
                ref_pos_ned_m=r.ref_pos_ned_m[k : k + 1],
                thrust_n=r.thrust_n[k : k + 1],
                raw_thrust_n=r.raw_thrust_n[k : k + 1],
                q_sp_ned_frd=r.q_sp_ned_frd[k : k + 1],
                torque_frd_nm=r.torque_frd_nm[k : k + 1],
                clamped=r.clamped[k : k + 1].astype(bool),
            )
        )
    return {k: float(v[0]) for k, v in ms.finish().items()}
