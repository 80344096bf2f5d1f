"""The flight state machine: the nominal sequence, aborts from every phase, ignored events."""

from __future__ import annotations

import pytest

from gcs.supervisor import (
    Abort,
    AbortReason,
    Action,
    Armed,
    Connected,
    Disarmed,
    Event,
    HoldSettled,
    Landed,
    OffboardConfirmed,
    Phase,
    PreflightPassed,
    PrestreamElapsed,
    SupervisorState,
    TakeoffReached,
    TrajectoryFinished,
    transition,
)

NOMINAL: list[tuple[Event, Phase, tuple[Action, ...]]] = [
    (Connected("px4"), Phase.PREFLIGHT, ()),
    (PreflightPassed(), Phase.ARM, (Action.COMMAND_ARM,)),
    (Armed(), Phase.TAKEOFF, (Action.COMMAND_TAKEOFF,)),
    (TakeoffReached(), Phase.PRESTREAM, (Action.START_STREAMING,)),
    (PrestreamElapsed(), Phase.OFFBOARD, (Action.COMMAND_OFFBOARD,)),
    (OffboardConfirmed(), Phase.TRACK, (Action.START_TRACK,)),
    (TrajectoryFinished(), Phase.HOLD, (Action.STOP_STREAMING, Action.COMMAND_HOLD)),
    (HoldSettled(), Phase.LAND, (Action.COMMAND_LAND,)),
    (Landed(), Phase.DISARM, (Action.COMMAND_DISARM,)),
    (Disarmed(), Phase.DONE, ()),
]


def run_to(phase: Phase) -> SupervisorState:
    state = SupervisorState()
    for event, target, _ in NOMINAL:
        if state.phase is phase:
            return state
        state, _ = transition(state, event)
        assert state.phase is target
    assert state.phase is phase
    return state


def test_nominal_sequence_emits_the_commands_in_order() -> None:
    state = SupervisorState()
    for event, phase, actions in NOMINAL:
        state, got = transition(state, event)
        assert state.phase is phase
        assert got == actions
    assert state.completed and state.terminal and not state.armed
    assert state.phases == (Phase.CONNECT, *[p for _, p, _ in NOMINAL])


def test_streaming_only_between_prestream_and_hold() -> None:
    state = SupervisorState()
    streaming = []
    for event, _, _ in NOMINAL:
        state, _ = transition(state, event)
        streaming.append((state.phase, state.streaming))
    on = {p for p, s in streaming if s}
    assert on == {Phase.PRESTREAM, Phase.OFFBOARD, Phase.TRACK}


@pytest.mark.parametrize("phase", [Phase.TAKEOFF, Phase.PRESTREAM, Phase.OFFBOARD, Phase.TRACK])
def test_abort_in_the_air_stops_streaming_and_holds(phase: Phase) -> None:
    state, actions = transition(run_to(phase), Abort(AbortReason.TRACKING_ERROR, "0.9 m"))
    assert state.phase is Phase.ABORTED and not state.completed
    assert Action.COMMAND_HOLD in actions
    assert not state.streaming
    if phase in (Phase.PRESTREAM, Phase.OFFBOARD, Phase.TRACK):
        assert actions[0] is Action.STOP_STREAMING  # stop first, then hand over
    assert state.abort_reason is AbortReason.TRACKING_ERROR and state.abort_detail == "0.9 m"


def test_stale_telemetry_lands_instead_of_holding() -> None:
    _, actions = transition(run_to(Phase.TRACK), Abort(AbortReason.STALE_TELEMETRY))
    assert actions == (Action.STOP_STREAMING, Action.COMMAND_LAND)
    _, actions = transition(run_to(Phase.HOLD), Abort(AbortReason.STALE_TELEMETRY))
    assert actions == (Action.COMMAND_LAND,)


@pytest.mark.parametrize("phase", [Phase.PRESTREAM, Phase.TRACK, Phase.HOLD, Phase.LAND])
def test_pilot_mode_change_is_never_fought(phase: Phase) -> None:
    state, actions = transition(run_to(phase), Abort(AbortReason.PILOT_MODE_CHANGE, "POSCTL"))
    assert state.phase is Phase.ABORTED
    assert set(actions) <= {Action.STOP_STREAMING}


def test_abort_on_the_ground_disarms_only_if_armed() -> None:
    _, actions = transition(run_to(Phase.PREFLIGHT), Abort(AbortReason.PREFLIGHT_FAILED))
    assert actions == ()
    _, actions = transition(run_to(Phase.ARM), Abort(AbortReason.ARM_REFUSED))
    assert actions == (Action.COMMAND_DISARM,)


def test_abort_while_landing_leaves_the_landing_alone() -> None:
    _, actions = transition(run_to(Phase.LAND), Abort(AbortReason.USER_INTERRUPT))
    assert actions == ()


def test_events_out_of_order_are_ignored() -> None:
    state = run_to(Phase.TAKEOFF)
    for event in (PrestreamElapsed(), TrajectoryFinished(), Landed(), Connected("px4")):
        new, actions = transition(state, event)
        assert new == state and actions == ()


def test_terminal_phases_ignore_everything() -> None:
    done = run_to(Phase.DONE)
    aborted, _ = transition(run_to(Phase.TRACK), Abort(AbortReason.GEOFENCE))
    for state in (done, aborted):
        for event in (Abort(AbortReason.USER_INTERRUPT), Armed(), Disarmed()):
            assert transition(state, event) == (state, ())


def test_unexpected_disarm_in_the_air_aborts_without_commands() -> None:
    state, actions = transition(run_to(Phase.HOLD), Disarmed(on_ground=False))
    assert state.phase is Phase.ABORTED and actions == ()
    state, actions = transition(run_to(Phase.TRACK), Disarmed())
    assert state.phase is Phase.ABORTED
    assert state.abort_reason is AbortReason.VEHICLE_DISARMED
    assert actions == (Action.STOP_STREAMING,)


@pytest.mark.parametrize("phase", [Phase.HOLD, Phase.LAND])
def test_auto_disarm_after_touchdown_completes_the_flight(phase: Phase) -> None:
    state, actions = transition(run_to(phase), Disarmed(on_ground=True))
    assert state.completed and actions == ()
