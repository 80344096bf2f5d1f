"""The flight state machine, as pure transitions: `transition(state, event) -> (state, actions)`.

connect -> preflight -> arm -> takeoff -> prestream -> offboard -> track -> hold -> land ->
disarm -> done, and abort from any phase. A mission that starts on the ground (no autopilot
takeoff) goes offboard -> liftoff -> track: the vehicle is brought off the ground by the core's
thrust ramp before the trajectory clock starts; one that also ends on the ground goes track ->
touchdown -> disarm: the core descends onto the ground and ramps the thrust to idle, so the
autopilot's land detector declares landed (`SupervisorState.ground_start`, `ground_end`). The
flight loop turns actions into MAVLink and observations into events; this module only decides,
so every transition is unit-tested without sockets.

Abort policy: stop streaming first, then hand the vehicle to the autopilot's own HOLD/LOITER
(or LAND when we can no longer see it). A pilot's mode change is never fought: we stop streaming
and command nothing.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from enum import StrEnum


class Phase(StrEnum):
    CONNECT = "connect"
    PREFLIGHT = "preflight"
    ARM = "arm"
    TAKEOFF = "takeoff"
    PRESTREAM = "prestream"
    OFFBOARD = "offboard"
    LIFTOFF = "liftoff"
    TRACK = "track"
    TOUCHDOWN = "touchdown"
    HOLD = "hold"
    LAND = "land"
    DISARM = "disarm"
    DONE = "done"
    ABORTED = "aborted"


TERMINAL = frozenset({Phase.DONE, Phase.ABORTED})
AIRBORNE = frozenset(
    {Phase.TAKEOFF, Phase.PRESTREAM, Phase.OFFBOARD, Phase.LIFTOFF, Phase.TRACK,
     Phase.TOUCHDOWN, Phase.HOLD}
)  # fmt: skip


class AbortReason(StrEnum):
    USER_INTERRUPT = "user interrupt"
    TRACKING_ERROR = "tracking error above bound"
    STALE_TELEMETRY = "telemetry stale"  # the state is old while other messages arrive
    COMM_LOST = "comm lost"  # nothing at all arrives from the vehicle
    DELAY_ABOVE_BOUND = "link delay above bound"  # measured state age over --max-delay
    LOOP_HUNG = "control loop hung"  # the watchdog tripped (gcs/flight/watchdog.py)
    GEOFENCE = "geofence breached"
    PILOT_MODE_CHANGE = "mode changed by pilot"
    OFFBOARD_REJECTED = "offboard mode rejected"
    ARM_REFUSED = "arming refused"
    TAKEOFF_FAILED = "takeoff failed"
    LANDING_FAILED = "landing failed"
    PREFLIGHT_FAILED = "preflight failed"
    NOT_READY = "vehicle not ready"  # the preflight wait timed out (exit 3)
    VEHICLE_DISARMED = "vehicle disarmed itself"
    INTERNAL_ERROR = "internal error"


class Action(StrEnum):
    COMMAND_ARM = "command_arm"
    COMMAND_TAKEOFF = "command_takeoff"
    START_STREAMING = "start_streaming"
    COMMAND_OFFBOARD = "command_offboard"
    START_LIFTOFF = "start_liftoff"
    START_TRACK = "start_track"
    START_TOUCHDOWN = "start_touchdown"
    STOP_STREAMING = "stop_streaming"
    COMMAND_HOLD = "command_hold"
    COMMAND_LAND = "command_land"
    COMMAND_DISARM = "command_disarm"


# ----------------------------------------------------------------------------- events
@dataclass(frozen=True)
class Connected:
    autopilot: str


@dataclass(frozen=True)
class PreflightPassed:
    pass


@dataclass(frozen=True)
class Armed:
    pass


@dataclass(frozen=True)
class TakeoffReached:
    pass


@dataclass(frozen=True)
class PrestreamElapsed:
    pass


@dataclass(frozen=True)
class OffboardConfirmed:
    pass


@dataclass(frozen=True)
class LiftedOff:
    """The core's lift-off ramp saw the vehicle leave the ground."""


@dataclass(frozen=True)
class TrajectoryFinished:
    pass


@dataclass(frozen=True)
class HoldSettled:
    pass


@dataclass(frozen=True)
class Landed:
    pass


@dataclass(frozen=True)
class Disarmed:
    """The vehicle reports disarmed; `on_ground` when its landed state (or height) says so."""

    on_ground: bool = True


@dataclass(frozen=True)
class Abort:
    reason: AbortReason
    detail: str = ""


Event = (
    Connected
    | PreflightPassed
    | Armed
    | TakeoffReached
    | PrestreamElapsed
    | OffboardConfirmed
    | LiftedOff
    | TrajectoryFinished
    | HoldSettled
    | Landed
    | Disarmed
    | Abort
)


@dataclass(frozen=True)
class SupervisorState:
    """Where the flight is. `streaming` says whether setpoints must go out this tick;
    `ground_start` / `ground_end`: the mission starts / ends on the ground (lift-off and
    touchdown phases)."""

    phase: Phase = Phase.CONNECT
    armed: bool = False
    streaming: bool = False
    tracking: bool = False
    abort_reason: AbortReason | None = None
    abort_detail: str = ""
    phases: tuple[Phase, ...] = (Phase.CONNECT,)
    ground_start: bool = False
    ground_end: bool = False

    @property
    def terminal(self) -> bool:
        return self.phase in TERMINAL

    @property
    def completed(self) -> bool:
        return self.phase is Phase.DONE

    @property
    def airborne(self) -> bool:
        return self.phase in AIRBORNE


# Abort reason -> what the autopilot is asked to do once we stop streaming.
LAND_ON_ABORT = frozenset({AbortReason.STALE_TELEMETRY, AbortReason.COMM_LOST})
# Phases next to the ground: an abort there asks for LAND (the autopilot's landing ends on the
# ground and disarms), not a hold a few centimetres up.
LAND_PHASES = frozenset({Phase.LIFTOFF, Phase.TOUCHDOWN})


_NEXT: dict[tuple[Phase, type], tuple[Phase, tuple[Action, ...]]] = {
    (Phase.CONNECT, Connected): (Phase.PREFLIGHT, ()),
    (Phase.PREFLIGHT, PreflightPassed): (Phase.ARM, (Action.COMMAND_ARM,)),
    (Phase.ARM, Armed): (Phase.TAKEOFF, (Action.COMMAND_TAKEOFF,)),
    (Phase.TAKEOFF, TakeoffReached): (Phase.PRESTREAM, (Action.START_STREAMING,)),
    (Phase.PRESTREAM, PrestreamElapsed): (Phase.OFFBOARD, (Action.COMMAND_OFFBOARD,)),
    (Phase.OFFBOARD, OffboardConfirmed): (Phase.TRACK, (Action.START_TRACK,)),
    (Phase.LIFTOFF, LiftedOff): (Phase.TRACK, (Action.START_TRACK,)),
    (Phase.TRACK, TrajectoryFinished): (
        Phase.HOLD,
        (Action.STOP_STREAMING, Action.COMMAND_HOLD),
    ),
    (Phase.TOUCHDOWN, Landed): (Phase.DISARM, (Action.COMMAND_DISARM,)),
    (Phase.HOLD, HoldSettled): (Phase.LAND, (Action.COMMAND_LAND,)),
    (Phase.LAND, Landed): (Phase.DISARM, (Action.COMMAND_DISARM,)),
    (Phase.DISARM, Disarmed): (Phase.DONE, ()),
}


def transition(state: SupervisorState, event: Event) -> tuple[SupervisorState, tuple[Action, ...]]:
    """The next state and the actions to perform. Events that do not apply in the current
    phase leave the state unchanged (no actions); terminal phases ignore everything."""
    if state.terminal:
        return state, ()
    if isinstance(event, Abort):
        return _abort(state, event)
    if isinstance(event, Disarmed) and state.phase is not Phase.DISARM:
        if state.phase in (Phase.HOLD, Phase.LAND, Phase.TOUCHDOWN) and event.on_ground:
            # auto-disarm after touchdown (PX4 COM_DISARM_LAND, ArduPilot) ends the flight;
            # in HOLD when the trajectory itself ended on the ground (the paper mission)
            done = _enter(state, Phase.DONE, ())
            return replace(done, armed=False, streaming=False, tracking=False), ()
        if state.armed:
            return _abort(state, Abort(AbortReason.VEHICLE_DISARMED))
        return state, ()
    key = (state.phase, type(event))
    if key not in _NEXT:
        return state, ()
    phase, actions = _NEXT[key]
    if key == (Phase.OFFBOARD, OffboardConfirmed) and state.ground_start:
        phase, actions = Phase.LIFTOFF, (Action.START_LIFTOFF,)
    elif key == (Phase.TRACK, TrajectoryFinished) and state.ground_end:
        phase, actions = Phase.TOUCHDOWN, (Action.START_TOUCHDOWN,)
    new = _enter(state, phase, actions)
    if Action.COMMAND_TAKEOFF in actions:
        new = replace(new, armed=True)
    if Action.START_STREAMING in actions:
        new = replace(new, streaming=True)
    if Action.START_TRACK in actions:
        new = replace(new, tracking=True)
    if Action.START_TOUCHDOWN in actions:
        new = replace(new, tracking=False)
    if Action.STOP_STREAMING in actions:
        new = replace(new, streaming=False, tracking=False)
    if phase is Phase.DONE:
        new = replace(new, armed=False, streaming=False)
    return new, actions


def _enter(state: SupervisorState, phase: Phase, actions: tuple[Action, ...]) -> SupervisorState:
    del actions
    return replace(state, phase=phase, phases=(*state.phases, phase))


def _abort(state: SupervisorState, event: Abort) -> tuple[SupervisorState, tuple[Action, ...]]:
    actions: list[Action] = []
    if state.streaming:
        actions.append(Action.STOP_STREAMING)
    if event.reason is AbortReason.PILOT_MODE_CHANGE or event.reason is (
        AbortReason.VEHICLE_DISARMED
    ):
        pass  # the pilot (or the autopilot) is in charge: command nothing
    elif state.phase in LAND_PHASES:
        actions.append(Action.COMMAND_LAND)
    elif state.phase in (Phase.TAKEOFF, Phase.PRESTREAM, Phase.OFFBOARD, Phase.TRACK):
        actions.append(
            Action.COMMAND_LAND if event.reason in LAND_ON_ABORT else Action.COMMAND_HOLD
        )
    elif state.phase is Phase.HOLD and event.reason in LAND_ON_ABORT:
        actions.append(Action.COMMAND_LAND)
    elif state.phase is Phase.ARM or (state.phase is Phase.PREFLIGHT and state.armed):
        actions.append(Action.COMMAND_DISARM)
    elif state.phase is Phase.DISARM and state.streaming:
        actions.append(Action.COMMAND_LAND)  # after a touchdown: LAND disarms by itself
    # LAND / DISARM: the autopilot is already bringing the vehicle down; leave it to it.
    new = replace(
        state,
        phase=Phase.ABORTED,
        phases=(*state.phases, Phase.ABORTED),
        streaming=False,
        tracking=False,
        abort_reason=event.reason,
        abort_detail=event.detail,
    )
    return new, tuple(actions)
