"""Per-autopilot facts: mode encodings and thrust normalisation."""

from __future__ import annotations

import math

import pytest

from gcs.autopilot import (
    ArduPilotFacts,
    AutopilotKind,
    Mode,
    Px4Facts,
    ThrustMap,
    guid_options_thrust_ok,
    guid_options_with_thrust,
    kind_from_heartbeat_autopilot,
)
from gcs.errors import UserError
from gcs.vehicle_model import thrust_norm_from_force


def test_px4_mode_encoding_roundtrips_through_the_heartbeat() -> None:
    px4 = Px4Facts()
    for mode in (Mode.OFFBOARD, Mode.HOLD, Mode.LAND, Mode.TAKEOFF):
        req = px4.mode_request(mode)
        custom_mode = req.custom_main << 16 | req.custom_sub << 24
        assert px4.decode_mode(custom_mode)[0] is mode
    assert px4.mode_request(Mode.OFFBOARD).params() == [129.0, 6.0, 0.0]
    assert px4.decode_mode(4 << 16 | 3 << 24) == (Mode.HOLD, "AUTO.LOITER")
    assert px4.decode_mode(3 << 16)[0] is Mode.MANUAL  # POSCTL: a pilot mode


def test_ardupilot_modes() -> None:
    ap = ArduPilotFacts()
    assert ap.mode_request(Mode.OFFBOARD).custom_main == 4
    assert ap.mode_request(Mode.HOLD).custom_main == 5
    assert ap.mode_request(Mode.LAND).custom_main == 9
    assert ArduPilotFacts(nogps=True).mode_request(Mode.OFFBOARD).custom_main == 20
    assert ap.decode_mode(20) == (Mode.OFFBOARD, "GUIDED_NOGPS")
    assert ap.decode_mode(2)[0] is Mode.MANUAL  # ALT_HOLD


def test_heartbeat_autopilot_ids() -> None:
    assert kind_from_heartbeat_autopilot(12) is AutopilotKind.PX4
    assert kind_from_heartbeat_autopilot(3) is AutopilotKind.ARDUPILOT
    assert kind_from_heartbeat_autopilot(0) is None


def test_linear_thrust_map_scales_around_hover() -> None:
    tm = ThrustMap(hover_thrust_norm=0.39, hover_thrust_n=4.905)
    assert tm.norm_from_force(4.905) == pytest.approx(0.39)
    assert tm.norm_from_force(2 * 4.905) == pytest.approx(0.78)
    assert tm.norm_from_force(-1.0) == 0.0


@pytest.mark.parametrize("k", [0.0, 0.3, 0.7, 1.0])
def test_thr_mdl_fac_inversion_matches_the_curve(k: float) -> None:
    hover = 0.45
    tm = ThrustMap(hover_thrust_norm=hover, hover_thrust_n=5.0, curve_factor=k)
    assert tm.norm_from_force(5.0) == pytest.approx(hover)
    for t in (0.1, 0.3, 0.6, 0.9):
        assert tm.norm_from_force(tm.force_from_norm(t)) == pytest.approx(t)
    # with F_max known it agrees with the vehicle model's inversion
    f_max = 5.0 / ((1 - k) * hover + k * hover**2)
    for force in (1.0, 4.0, 7.5):
        assert tm.norm_from_force(force) == pytest.approx(thrust_norm_from_force(force, f_max, k))


def test_thr_mdl_fac_changes_the_command_above_hover() -> None:
    linear = ThrustMap(0.5, 5.0, 0.0).norm_from_force(7.0)
    curved = ThrustMap(0.5, 5.0, 0.5).norm_from_force(7.0)
    assert curved < linear  # a quadratic curve gives more thrust per command above hover


def test_px4_uses_thr_mdl_fac_only_when_asked() -> None:
    params = {"MPC_THR_HOVER": 0.5, "THR_MDL_FAC": 0.4}
    assert Px4Facts().thrust_map(params, 5.0).curve_factor == 0.0
    assert Px4Facts(invert_thr_mdl_fac=True).thrust_map(params, 5.0).curve_factor == 0.4


def test_bad_hover_thrust_is_a_user_error() -> None:
    with pytest.raises(UserError, match="hover thrust"):
        ThrustMap(0.0, 5.0)
    with pytest.raises(UserError):
        ThrustMap(math.nan, 5.0)


def test_guid_options_bit_3() -> None:
    assert not guid_options_thrust_ok(0)
    assert guid_options_thrust_ok(8) and guid_options_thrust_ok(9)
    assert guid_options_with_thrust(1) == 9
    assert ArduPilotFacts().thrust_is_climb_rate({"GUID_OPTIONS": 0.0})
    assert not ArduPilotFacts().thrust_is_climb_rate({"GUID_OPTIONS": 8.0})


def test_takeoff_altitude_conventions() -> None:
    assert Px4Facts().takeoff_params(2.0, 488.0)[6] == pytest.approx(490.0)  # AMSL
    assert math.isnan(Px4Facts().takeoff_params(2.0, None)[6])  # NaN: MIS_TAKEOFF_ALT
    assert ArduPilotFacts().takeoff_params(2.0, 488.0)[6] == 2.0  # relative


def test_px4_thrust_is_linear_around_mpc_thr_hover() -> None:
    # PX4's mixer inverts THR_MDL_FAC itself: t = F / (m g) * MPC_THR_HOVER, whatever the factor
    tm = Px4Facts().thrust_map({"MPC_THR_HOVER": 0.42, "THR_MDL_FAC": 0.3}, 5.0)
    assert tm.norm_from_force(5.0) == pytest.approx(0.42)
    assert tm.norm_from_force(7.5) == pytest.approx(0.42 * 1.5)


@pytest.mark.parametrize("facts", [Px4Facts(), ArduPilotFacts()], ids=["px4", "ardupilot"])
def test_unreadable_hover_thrust_is_refused_unless_given(facts: Px4Facts) -> None:
    with pytest.raises(UserError, match=f"{facts.hover_param}.*--hover-thrust"):
        facts.thrust_map({}, 5.0)
    assert facts.thrust_map({}, 5.0, hover_override=0.44).hover_thrust_norm == 0.44
    # a readable parameter wins over the option (the option is the fallback only)
    read = facts.thrust_map({facts.hover_param: 0.37}, 5.0, hover_override=0.44)
    assert read.hover_thrust_norm == 0.37
