"""The flight state machine: the nominal sequence, aborts from every phase, ignored events."""

from __future__ import annotations

import pytest

from gcs.flight.supervisor import (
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


# ------------------------------------------------- the checks the flight core feeds it with
def test_pilot_mode_change_is_detected_where_we_are_in_charge() -> None:
    from gcs.autopilot import Mode
    from gcs.flight.checks import pilot_took_over

    assert pilot_took_over(Phase.TRACK, Mode.MANUAL, 5.0)
    assert not pilot_took_over(Phase.TRACK, Mode.OFFBOARD, 5.0)
    assert not pilot_took_over(Phase.PRESTREAM, Mode.HOLD, 0.0)  # PX4 TAKEOFF -> LOITER
    assert pilot_took_over(Phase.PRESTREAM, Mode.MANUAL, 0.0)
    # HOLD / LAND: the mode we asked for may take a heartbeat to show
    assert not pilot_took_over(Phase.HOLD, Mode.MANUAL, 0.2)
    assert pilot_took_over(Phase.HOLD, Mode.MANUAL, 1.0)
    assert not pilot_took_over(Phase.LAND, Mode.HOLD, 1.0)
    assert pilot_took_over(Phase.LAND, Mode.RTL, 1.0)
    assert not pilot_took_over(Phase.ARM, Mode.MANUAL, 9.0)  # on the ground: not ours yet


def test_state_abort_stale_before_geofence_only_while_watched() -> None:
    from gcs.flight.checks import state_abort

    def breached() -> str:
        return "3.0 m from the mission origin"

    stale = state_abort(Phase.TRACK, 0.8, True, breached)
    assert stale == Abort(AbortReason.STALE_TELEMETRY, "last state 0.80 s old")
    fence = state_abort(Phase.HOLD, 0.1, False, breached)
    assert fence == Abort(AbortReason.GEOFENCE, "3.0 m from the mission origin")
    assert state_abort(Phase.TRACK, 0.1, False, lambda: "") is None
    assert state_abort(Phase.TRACK, 0.1, False, None) is None
    assert state_abort(Phase.LAND, 9.0, True, breached) is None  # the autopilot is landing it
    # and the supervisor turns a geofence abort in TRACK into: stop streaming, then HOLD
    s = SupervisorState(phase=Phase.TRACK, armed=True, streaming=True, tracking=True)
    s, actions = transition(s, fence)
    assert s.phase is Phase.ABORTED
    assert actions == (Action.STOP_STREAMING, Action.COMMAND_HOLD)


def test_mavsdk_flight_modes_map_to_the_supervisors() -> None:
    from gcs.autopilot import Mode
    from gcs.flight.mavsdk_port import mode_from_mavsdk

    assert mode_from_mavsdk("OFFBOARD") is Mode.OFFBOARD
    assert mode_from_mavsdk("HOLD") is Mode.HOLD
    assert mode_from_mavsdk("POSCTL") is Mode.MANUAL
    assert mode_from_mavsdk("RETURN_TO_LAUNCH") is Mode.RTL
    assert mode_from_mavsdk("UNKNOWN") is Mode.OTHER
