"""What the flight core needs from a vehicle: the `VehiclePort` protocol.

The core (gcs/flight/core.py) decides; a port only moves data: it connects, reads the
vehicle's identity and parameters, keeps a live view of the telemetry, paces the loop, starts
commands without blocking the loop and reports how they ended, and sends setpoints. Two ports
exist: `PymavlinkPort` (our own MAVLink link; lockstep capable) and `MavsdkPort` (the `mavsdk`
package owns the protocol). A new backend is a new class with these members.

Clocks: `vehicle_now_s()` is the vehicle clock (TIMESYNC-mapped, or the newest state stamp plus
its age), meaningful only once `vehicle_clock_known`; `link_now_ns()` is the clock that stamps
the log and the link's own timeouts (host monotonic, or the lockstep clock, which advances one
period per tick sent, in lockstep), known from the start; ages are on the link clock.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Protocol

if TYPE_CHECKING:
    from gcs.autopilot import AutopilotFacts, AutopilotKind, Mode
    from gcs.flight.result import LinkCounts
    from gcs.link.budget import LinkPlan
    from gcs.link.telemetry import EstimatorView
    from gcs.types import Setpoint, VehicleState


@dataclass(frozen=True)
class CommandStatus:
    """The newest command a port started: what it was and how it ended (None: pending)."""

    label: str  # "arm", "takeoff", "mode offboard", "mode hold", "mode land", "disarm"
    outcome: str | None = None  # "ACCEPTED" (or MAVSDK's "SUCCESS") when it worked
    ok: bool = False
    unanswered: bool = False  # the vehicle never answered (no COMMAND_ACK, MAVSDK TIMEOUT)

    @property
    def failed(self) -> bool:
        """Answered with a refusal, or not answered at all."""
        return self.outcome is not None and not self.ok


@dataclass(frozen=True)
class Identity:
    """What the port learnt of the vehicle before the parameters."""

    is_emulator: bool
    metadata: dict[str, str] = field(default_factory=dict)  # the log's "autopilot" record


@dataclass(frozen=True, slots=True)
class SetpointCommand:
    """A law's setpoint in the autopilot's units: normalised thrust (and torques), plus the
    reference yaw rate (PX4 reads SET_ATTITUDE_TARGET's yaw rate as a world-z feed-forward)."""

    setpoint: Setpoint
    thrust_norm: float
    torque_norm: list[float] | None
    ref_yaw_rate_rad_s: float


class Telemetry(Protocol):
    """The port's live view of the vehicle (updated as its messages are read)."""

    @property
    def state(self) -> VehicleState | None: ...
    @property
    def armed(self) -> bool: ...
    @property
    def mode(self) -> Mode: ...
    @property
    def mode_name(self) -> str: ...
    @property
    def landed(self) -> bool | None:
        """On the ground as the vehicle reports it (None: it reports no landed state)."""
        ...

    @property
    def amsl_m(self) -> float | None: ...
    @property
    def statustexts(self) -> list[str]: ...
    @property
    def truth(self) -> VehicleState | None:
        """The emulator's true state (SIM_TRUTH), vehicle time; None from a real vehicle."""
        ...


class VehiclePort(Protocol):
    """A vehicle, as the flight core drives it."""

    backend: str  # "pymavlink" | "mavsdk"
    # something re-sends the last setpoint without the loop (MAVSDK's 20 Hz): a hung loop must
    # be stopped by the watchdog's thread (gcs/flight/watchdog.py)
    resends_setpoints: bool

    @property
    def tel(self) -> Telemetry: ...
    @property
    def command(self) -> CommandStatus | None:
        """The newest command started (None before any)."""
        ...

    # ---------------------------------------------------------------- clocks and health
    @property
    def vehicle_clock_known(self) -> bool:
        """A state or a TIMESYNC answer has arrived: `vehicle_now_s` means something."""
        ...

    def vehicle_now_s(self) -> float: ...
    def link_now_ns(self) -> int: ...
    def state_age_s(self) -> float:
        """Age of the newest state on the link clock (inf before any)."""
        ...

    def heartbeat_age_s(self) -> float | None:
        """Age of the newest vehicle heartbeat (None: not watched, e.g. in lockstep)."""
        ...

    def uplink_delay_s(self) -> float | None:
        """Estimated one-way delay of a setpoint to the vehicle (link clock seconds): half the
        smallest recent TIMESYNC round trip; None when not measured (no TIMESYNC)."""
        ...

    @property
    def link_stalled(self) -> bool:
        """The vehicle stopped answering (lockstep: three periods unanswered)."""
        ...

    # ---------------------------------------------------------------- connect, preflight
    def connect(self, timeout_s: float) -> tuple[AutopilotKind | None, int]:
        """Wait for the vehicle's heartbeat: the autopilot it says (None: one we do not
        know) and its MAV_AUTOPILOT number."""
        ...

    def bind(self, kind: AutopilotKind) -> AutopilotFacts:
        """Fly `kind` from now on (mode decoding, parameters, ...)."""
        ...

    def identify(self) -> Identity: ...
    def read_params(self, names: tuple[str, ...]) -> dict[str, float]: ...
    def set_param(self, name: str, value: float, param_type: int) -> float: ...
    def missing_for_takeoff(self, altitude_m: float) -> str:
        """What the autopilot's takeoff command still lacks ("" when it can be sent)."""
        ...

    def estimator_view(self) -> EstimatorView:
        """What the vehicle has said of its estimator (the preflight's wait)."""
        ...

    def send_ekf_origin(self, lat_deg: float, lon_deg: float, alt_m: float) -> None:
        """SET_GPS_GLOBAL_ORIGIN (a vehicle without GPS: --ekf-origin)."""
        ...

    def start_streams(self, plan: LinkPlan) -> None:
        """Telemetry as `plan` says (and the clock mapping): the last preflight step."""
        ...

    # ---------------------------------------------------------------- the loop
    def wait_tick(self) -> float:
        """Wait for the next period (reading the vehicle meanwhile); its lateness in s."""
        ...

    @property
    def state_missing_ticks(self) -> int:
        """Wake-ups in a row on the watchdog deadline without a new state (telemetry pace;
        always 0 where the deadline paces the loop)."""
        ...

    def hold_setpoint(self) -> bool:
        """Send the newest setpoint again (telemetry pace, one missing state); False when
        there is none or the port does not hold."""
        ...

    def before_setpoint(self, tick: int) -> None: ...
    def encode_setpoint(self, cmd: SetpointCommand) -> Any:
        """The setpoint as the port sends it; SetpointError/ValueError when it must not go."""
        ...

    def send_setpoint(self, encoded: Any) -> None: ...
    def stop_stream(self) -> None:
        """Called from the watchdog's thread when the loop hung: stop whatever keeps sending
        setpoints without the loop (thread-safe; nothing to do where nothing re-sends)."""
        ...

    def idle_tick(self) -> None:
        """A period without a setpoint (lockstep: advance the vehicle anyway)."""
        ...

    def after_setpoint(self, tick: int) -> None: ...

    # ---------------------------------------------------------------- commands
    def arm(self) -> None: ...
    def takeoff(self, altitude_m: float) -> None: ...
    def request_mode(self, mode: Mode) -> None: ...
    def disarm(self) -> None: ...

    # ---------------------------------------------------------------- the end
    def handover_read(self) -> None:
        """One period of waiting for the autopilot to take over (reads, services commands)."""
        ...

    def handover_keepalive(self, n: int) -> None: ...
    def counts(self) -> LinkCounts: ...
    def result_extra(self) -> dict[str, Any]: ...
