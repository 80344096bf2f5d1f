"""A small mutable wrapper around the pure physics: one emulated vehicle with its inner loops.

The simulator owns its time: `t_ns` is an integer number of nanoseconds since the vehicle booted
(`start_ns` when the simulator is created: a vehicle that has been up for a while), advanced only
by `advance()` in fixed physics steps (no clock is read). A command is held until the next
one and acts at every physics step:
- `command_torque`: thrust + body torques straight to the mixer (the paper's u1..u4 level);
- `command_rates`: body-rate setpoint through the rate PID;
- `command_attitude`: attitude (+ body-rate feed-forward) through the PX4-style attitude loop
  and the rate PID, both at physics rate;
- `command_motors_off`: disarmed, rotor commands 0.
Thrust is the collective force in N; the mixer limits it to [0, F_max].

`model="full"` integrates the nonlinear 6-DoF model with rotor lag and mixer saturation
(`physics`); `model="paper"` integrates the paper's eqs. (1)-(6) (`paper_model`) with thrust
and torques applied directly. Both are seen through the same NED/FRD API.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass
from typing import Literal

import numpy as np

from flightdefs.rotations import FloatArray, quat_from_axis_angle, quat_multiply
from sitl_plant.attitude_control import attitude_rate_setpoint_f, d_filter_alpha, rate_pid_f
from sitl_plant.environment import NoiseConfig, WindConfig, WindField
from sitl_plant.ground_contact import contact_coeffs, ground_contact_f
from sitl_plant.mixer import mix_f, mixer_coeffs
from sitl_plant.paper_model import (
    inputs_from_frd,
    ned_from_paper_f,
    paper_accel_ned,
    paper_coeffs,
    paper_from_ned_f,
    paper_ground_contact_f,
    rk4_step_paper_f,
)
from sitl_plant.params import PlantParams
from sitl_plant.physics import (
    RigidBodyState,
    motor_lag,
    physics_coeffs,
    rk4_step_f,
    specific_force_f,
    state_from_floats,
    state_to_floats,
)

Model = Literal["full", "paper"]

_OFF, _TORQUE, _RATES, _ATTITUDE = 0, 1, 2, 3


@dataclass(frozen=True, eq=False)
class Measurement:
    """What the vehicle's estimator would report at `t_ns` (truth + configured noise)."""

    t_ns: int
    pos_ned_m: FloatArray
    vel_ned_m_s: FloatArray
    q_ned_frd: FloatArray
    omega_frd_rad_s: FloatArray
    specific_force_frd_m_s2: FloatArray
    landed: bool


def _finite(values: FloatArray, name: str, n: int) -> list[float]:
    """`values` as n Python floats, or a ValueError naming `name` (commands arrive often: plain
    float checks, not numpy reductions)."""
    arr = np.asarray(values, dtype=float)
    if arr.shape != (n,):
        raise ValueError(f"{name}: expected {n} numbers, got shape {arr.shape}")
    out: list[float] = arr.tolist()
    if not all(map(math.isfinite, out)):
        raise ValueError(f"{name} = {out!r}: not finite")
    return out


def _finite_scalar(value: float, name: str) -> float:
    x = float(value)
    if not math.isfinite(x):
        raise ValueError(f"{name} = {value!r}: not finite")
    return x


class Simulator:
    """One emulated quadrotor: truth model, mixer, attitude/rate loops, wind and noise."""

    def __init__(
        self,
        params: PlantParams,
        *,
        model: Model = "full",
        physics_rate_hz: float = 1000.0,
        initial_state: RigidBodyState | None = None,
        wind: WindConfig | None = None,
        noise: NoiseConfig | None = None,
        seed: int = 0,
        start_ns: int = 0,
    ) -> None:
        if model not in ("full", "paper"):
            raise ValueError(f"model = {model!r}: expected 'full' or 'paper'")
        if not (math.isfinite(physics_rate_hz) and physics_rate_hz > 0.0):
            raise ValueError(f"physics_rate_hz = {physics_rate_hz!r}: must be > 0")
        dt_ns = round(1e9 / physics_rate_hz)
        if dt_ns < 1:
            raise ValueError(f"physics_rate_hz = {physics_rate_hz!r}: too high")
        if isinstance(start_ns, bool) or not isinstance(start_ns, int | np.integer) or start_ns < 0:
            raise ValueError(f"start_ns = {start_ns!r}: expected an integer >= 0")
        if model == "paper" and wind is not None:
            raise ValueError("wind has no effect on model='paper' (it has no aerodynamic terms)")
        self._params = params
        self._model: Model = model
        self._dt_ns = dt_ns
        self._dt_s = dt_ns * 1e-9
        self._start_ns = int(start_ns)
        self._steps = 0
        self._pending_ns = 0

        self._c = physics_coeffs(params)
        self._cc = contact_coeffs(params)
        self._lag = motor_lag(self._c, self._dt_s)
        self._mixc = mixer_coeffs(params)
        self._pc = paper_coeffs(params)
        g = params.attitude_control
        self._att_p = (float(g.attitude_p_1_s[0]), float(g.attitude_p_1_s[1]))
        self._yaw_w = g.yaw_weight
        self._max_rate = g.max_body_rate_rad_s
        self._kp = _tuple3(g.rate_p_nm_s_rad)
        self._ki = _tuple3(g.rate_i_nm_rad)
        self._kd = _tuple3(g.rate_d_nm_s2_rad)
        self._ilim = _tuple3(g.rate_integrator_limit_nm)
        self._d_alpha = d_filter_alpha(g.rate_d_cutoff_hz, self._dt_s)
        # rate_pid_f's trailing arguments, in order (one tuple: fewer look-ups per step).
        self._rate_gains = (self._kp, self._ki, self._kd, self._ilim, self._d_alpha, self._dt_s)

        wind_seq, noise_seq = np.random.SeedSequence(seed).spawn(2)
        self._wind = (
            None if wind is None else WindField(wind, self._dt_s, np.random.default_rng(wind_seq))
        )
        self._noise = noise
        self._noise_rng = np.random.default_rng(noise_seq)

        state = initial_state if initial_state is not None else RigidBodyState.at_rest()
        s, f = state_to_floats(state)
        self._s: list[float] = s
        self._f: list[float] = f
        # A motors-off, windless step's fixed point (`_step_full`): while `_s` and `_f` are
        # these very lists, a motors-off step is skipped (it would return them unchanged).
        self._rest_s: list[float] | None = None
        self._rest_f: list[float] | None = None
        self._ps: list[float] = paper_from_ned_f(s) if model == "paper" else []
        self._u = (0.0, 0.0, 0.0, 0.0)

        self._mode = _OFF
        self._thrust = 0.0
        self._torque = (0.0, 0.0, 0.0)
        self._rate_sp = (0.0, 0.0, 0.0)
        self._q_sp = (1.0, 0.0, 0.0, 0.0)
        self._omega_ff = (0.0, 0.0, 0.0)
        self._pid = [0.0] * 10
        self._motor_cmd = [0.0] * 4
        self._landed = self._initial_contact()
        # Rate-integrator freeze: None = while in ground contact (in-process default); an
        # emulated autopilot sets it from its own land detector (`freeze_rate_integrators`).
        self._freeze_i: bool | None = None

    # ------------------------------------------------------------------ properties

    @property
    def params(self) -> PlantParams:
        return self._params

    @property
    def model(self) -> Model:
        return self._model

    @property
    def dt_ns(self) -> int:
        """Physics step (ns)."""
        return self._dt_ns

    @property
    def t_ns(self) -> int:
        """Vehicle time since boot (ns) of the current truth state: `start_ns` plus whole steps."""
        return self._start_ns + self._steps * self._dt_ns

    @property
    def start_ns(self) -> int:
        """Vehicle time since boot (ns) at which this simulator was created."""
        return self._start_ns

    @property
    def pending_ns(self) -> int:
        """Time requested by `advance` but shorter than a step, carried to the next call."""
        return self._pending_ns

    @property
    def truth(self) -> RigidBodyState:
        """The true state. With model="paper", rotor thrusts read u1/4 each (no rotors)."""
        if self._model == "paper":
            u1 = self._u[0]
            return state_from_floats(ned_from_paper_f(self._ps), [0.25 * u1] * 4)
        return state_from_floats(list(self._s), list(self._f))

    def truth_floats(self) -> list[float]:
        """The true pos NED (m), vel NED (m/s), q NED->FRD and omega FRD (rad/s) as 13 floats:
        `truth`'s values, bit for bit, without building its arrays (the truth stream)."""
        if self._model == "paper":
            return ned_from_paper_f(self._ps)
        return self._s[:]

    @property
    def landed(self) -> bool:
        """The ground carries the vehicle (some contact point touches it and is not lifting off);
        also true for a vehicle lying on its side."""
        return self._landed

    @property
    def wind_ned_m_s(self) -> FloatArray:
        """Wind (NED, m/s) acting during the next step."""
        return np.array(self._wind.current if self._wind is not None else (0.0, 0.0, 0.0))

    @property
    def motor_command_n(self) -> FloatArray:
        """Rotor thrust commands of the last step after the mixer (N); zeros for "paper"."""
        return np.array(self._motor_cmd)

    # ------------------------------------------------------------------ commands

    def command_torque(self, thrust_n: float, torque_frd_nm: FloatArray) -> None:
        """Hold a collective thrust (N) and body torques (N m, FRD) until the next command."""
        t = _finite(torque_frd_nm, "torque_frd_nm", 3)
        self._thrust = _finite_scalar(thrust_n, "thrust_n")
        self._torque = (t[0], t[1], t[2])
        if self._mode != _TORQUE:
            self._reset_pid()
        self._mode = _TORQUE

    def command_rates(self, omega_frd_rad_s: FloatArray, thrust_n: float) -> None:
        """Hold a body-rate setpoint (FRD, rad/s) and thrust; the rate PID makes the torque."""
        w = _finite(omega_frd_rad_s, "omega_frd_rad_s", 3)
        self._thrust = _finite_scalar(thrust_n, "thrust_n")
        lim = self._max_rate
        self._rate_sp = (_clip(w[0], lim), _clip(w[1], lim), _clip(w[2], lim))
        if self._mode not in (_RATES, _ATTITUDE):
            self._reset_pid()
        self._mode = _RATES

    def command_attitude(
        self, q_ned_frd: FloatArray, thrust_n: float, omega_ff_frd_rad_s: FloatArray | None = None
    ) -> None:
        """Hold an attitude setpoint (normalised here), thrust and body-rate feed-forward."""
        q = _finite(q_ned_frd, "q_ned_frd", 4)
        n = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
        if n < 1e-6:
            raise ValueError(f"q_ned_frd = {q!r}: zero quaternion")
        ff = (
            [0.0, 0.0, 0.0]
            if omega_ff_frd_rad_s is None
            else _finite(omega_ff_frd_rad_s, "omega_ff_frd_rad_s", 3)
        )
        self._thrust = _finite_scalar(thrust_n, "thrust_n")
        self._q_sp = (q[0] / n, q[1] / n, q[2] / n, q[3] / n)
        self._omega_ff = (ff[0], ff[1], ff[2])
        if self._mode not in (_RATES, _ATTITUDE):
            self._reset_pid()
        self._mode = _ATTITUDE

    def command_motors_off(self) -> None:
        """Disarm: rotor commands 0 (the rotors spin down with their lag)."""
        self._mode = _OFF
        self._thrust = 0.0
        self._reset_pid()

    def freeze_rate_integrators(self, frozen: bool | None) -> None:
        """Hold the rate-PID integrators (True), let them run (False), or freeze them while the
        vehicle is in ground contact (None, the default). Autopilots freeze them while their
        land detector says landed (PX4 mc_rate_control: `_maybe_landed || _landed`)."""
        self._freeze_i = frozen

    # ------------------------------------------------------------------ time

    def advance(self, duration_ns: int) -> None:
        """Run whole physics steps covering `duration_ns` (the remainder is carried over)."""
        if isinstance(duration_ns, bool) or not isinstance(duration_ns, int | np.integer):
            raise TypeError(f"duration_ns = {duration_ns!r}: expected an integer")
        if duration_ns < 0:
            raise ValueError(f"duration_ns = {duration_ns}: must be >= 0")
        total = self._pending_ns + int(duration_ns)
        n, self._pending_ns = divmod(total, self._dt_ns)
        step = self._step_paper if self._model == "paper" else self._step_full
        for _ in range(n):
            step()
        self._steps += n

    def measure(self) -> Measurement:
        """The current state as sensed: truth plus the configured, seeded noise."""
        if self._model == "paper":
            s = ned_from_paper_f(self._ps)
            if self._landed:
                sf = specific_force_f(s, [0.0] * 4, self._c, True, (0.0, 0.0, 0.0))
            else:
                an, ae, ad = paper_accel_ned(self._ps, self._u, self._pc)
                sf = _to_body(s, an, ae, ad - self._c.gravity)
        else:
            s = self._s
            wind = self._wind.current if self._wind is not None else (0.0, 0.0, 0.0)
            sf = specific_force_f(s, self._f, self._c, self._landed, wind)
        pos = np.array(s[0:3])
        vel = np.array(s[3:6])
        q = np.array(s[6:10])
        omega = np.array(s[10:13])
        acc = np.array(sf)
        nz = self._noise
        if nz is not None:
            rng = self._noise_rng
            pos = pos + nz.pos_std_m * rng.standard_normal(3)
            vel = vel + nz.vel_std_m_s * rng.standard_normal(3)
            omega = omega + nz.gyro_std_rad_s * rng.standard_normal(3)
            acc = acc + nz.accel_std_m_s2 * rng.standard_normal(3)
            if nz.att_std_rad > 0.0:
                rot = nz.att_std_rad * rng.standard_normal(3)
                dq = quat_from_axis_angle(rot, float(np.linalg.norm(rot)))
                q = quat_multiply(q, dq)
                q = q / np.linalg.norm(q)
                if q[0] < 0.0:
                    q = -q
        return Measurement(self.t_ns, pos, vel, q, omega, acc, self._landed)

    # ------------------------------------------------------------------ internals

    def _initial_contact(self) -> bool:
        if self._model == "paper":
            return paper_ground_contact_f(self._ps)
        return ground_contact_f(self._s, self._cc)

    def _reset_pid(self) -> None:
        self._pid = [0.0] * 10

    def _loop_torque(self, s: list[float]) -> tuple[float, float, float]:
        """Torque from the inner loops (attitude -> rates -> rate PID) for rigid-body floats s.

        The attitude setpoint is tracked as given, on the ground too: an autopilot's attitude
        controller does not level an offboard setpoint in ground contact (PX4 levels only what
        its own position controller asks for, `MulticopterPositionControl`
        `limit_thrust_during_landing`; the personalities do that themselves).
        """
        omega = (s[10], s[11], s[12])
        if self._mode == _ATTITUDE:
            roll_p, pitch_p = self._att_p
            rate_sp = attitude_rate_setpoint_f(
                (s[6], s[7], s[8], s[9]),
                self._q_sp,
                self._omega_ff,
                roll_p,
                pitch_p,
                self._yaw_w,
                self._max_rate,
            )
        else:
            rate_sp = self._rate_sp
        pid = self._pid
        frozen = self._landed if self._freeze_i is None else self._freeze_i
        if frozen:
            # No integration while landed (PX4 RateControl::update(..., landed)), so the
            # integrators do not wind up against the ground before a take-off.
            held = (pid[0], pid[1], pid[2])
            torque = rate_pid_f(pid, rate_sp, omega, *self._rate_gains)
            pid[0], pid[1], pid[2] = held
            return torque
        return rate_pid_f(pid, rate_sp, omega, *self._rate_gains)

    def _step_full(self) -> None:
        s = self._s
        mode = self._mode
        wind = self._wind
        if mode == _OFF:
            if s is self._rest_s and self._f is self._rest_f:
                # Parked, motors off, no wind: the previous step gave back its input bit for
                # bit, and the step is a pure function of (s, f, command), so this one would
                # too (the estimator warm-up before arming: ~5,000 steps). `_landed` holds.
                self._motor_cmd = [0.0, 0.0, 0.0, 0.0]
                return
            cmd = [0.0, 0.0, 0.0, 0.0]
        else:
            tx, ty, tz = self._torque if mode == _TORQUE else self._loop_torque(s)
            cmd = mix_f(self._thrust, tx, ty, tz, self._mixc)
        self._motor_cmd = cmd
        if wind is not None:
            wn, we, wd = wind.current
            wind.step()
        else:
            wn = we = wd = 0.0
        f = self._f
        new, self._f = rk4_step_f(s, f, cmd, self._c, self._lag, self._dt_s, wn, we, wd)
        self._landed = ground_contact_f(new, self._cc, s)
        self._s = new
        if mode == _OFF and wind is None and _same_bits(new, s) and _same_bits(self._f, f):
            self._rest_s, self._rest_f = new, self._f

    def _step_paper(self) -> None:
        mode = self._mode
        if mode == _OFF:
            u = (0.0, 0.0, 0.0, 0.0)
        else:
            if mode == _TORQUE:
                tx, ty, tz = self._torque
            else:
                tx, ty, tz = self._loop_torque(ned_from_paper_f(self._ps))
            u = inputs_from_frd(self._thrust, tx, ty, tz, self._pc.arm)
        self._u = u
        ps = rk4_step_paper_f(self._ps, u, self._pc, self._dt_s)
        self._landed = paper_ground_contact_f(ps, self._ps)
        self._ps = ps


_BITS13 = struct.Struct("<13d")
_BITS4 = struct.Struct("<4d")


def _same_bits(a: list[float], b: list[float]) -> bool:
    """a and b hold the same floats bit for bit (-0.0 is not 0.0; equal NaNs are equal)."""
    if len(a) != len(b):
        return False
    packer = _BITS13 if len(a) == 13 else _BITS4 if len(a) == 4 else struct.Struct(f"<{len(a)}d")
    return packer.pack(*a) == packer.pack(*b)


def _tuple3(v: FloatArray) -> tuple[float, float, float]:
    return float(v[0]), float(v[1]), float(v[2])


def _clip(x: float, lim: float) -> float:
    return lim if x > lim else (-lim if x < -lim else x)


def _to_body(s: list[float], an: float, ae: float, ad: float) -> tuple[float, float, float]:
    """R^T v for q = s[6:10]."""
    qw, qx, qy, qz = s[6], s[7], s[8], s[9]
    return (
        (1 - 2 * (qy * qy + qz * qz)) * an
        + 2 * (qx * qy + qw * qz) * ae
        + 2 * (qx * qz - qw * qy) * ad,
        2 * (qx * qy - qw * qz) * an
        + (1 - 2 * (qx * qx + qz * qz)) * ae
        + 2 * (qy * qz + qw * qx) * ad,
        2 * (qx * qz + qw * qy) * an
        + 2 * (qy * qz - qw * qx) * ae
        + (1 - 2 * (qx * qx + qy * qy)) * ad,
    )
