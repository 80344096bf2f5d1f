"""The link budget (gcs/link/budget.py): frame sizes from the dialect with MAVLink 2 framing,
rates lowered to fit a serial radio, a refusal naming the minimum."""

from __future__ import annotations

import pytest

from gcs.link.budget import (
    HEADROOM,
    MIN_RATE_HZ,
    STATE_ODOMETRY,
    STATE_PAIR,
    LinkBudgetError,
    frame_bytes,
    plan_link,
)


def test_frame_sizes_are_the_full_payload_plus_mavlink2_framing() -> None:
    # payload lengths of the MAVLink common definitions (extensions included) + 12
    assert frame_bytes("HEARTBEAT") == 9 + 12
    assert frame_bytes("SET_ATTITUDE_TARGET") == 39 + 12
    assert frame_bytes("ODOMETRY") == 233 + 12
    assert frame_bytes("LOCAL_POSITION_NED") + frame_bytes("ATTITUDE_QUATERNION") == 100


def test_an_unlimited_link_keeps_every_rate() -> None:
    plan = plan_link(100.0, None, truth=True)
    assert plan.state_messages == STATE_ODOMETRY and not plan.lowered
    assert plan.state_rate_hz == plan.setpoint_rate_hz == plan.truth_rate_hz == 100.0


@pytest.mark.parametrize("lockstep", [False, True])
def test_57600_baud_lowers_the_rates_to_fit(lockstep: bool) -> None:
    cap = 57600 / 10
    full = plan_link(100.0, None, lockstep=lockstep)
    assert full.down_bytes_s > cap and full.up_bytes_s < cap * 1.2  # 100 Hz does not fit
    plan = plan_link(100.0, cap, lockstep=lockstep, truth=True)
    assert plan.lowered and plan.state_messages == STATE_PAIR
    assert MIN_RATE_HZ <= plan.setpoint_rate_hz < 100.0
    assert plan.down_bytes_s <= HEADROOM * cap and plan.up_bytes_s <= HEADROOM * cap
    assert plan.truth_rate_hz == 0.0  # the emulator's truth stream goes first
    assert plan.setpoint_every == round(100.0 / plan.setpoint_rate_hz)  # a whole tick divisor
    assert "link budget" in plan.describe()


def test_a_faster_radio_keeps_more_and_mavsdk_keeps_odometry() -> None:
    plan = plan_link(100.0, 115200 / 10)
    assert plan.setpoint_rate_hz > plan_link(100.0, 57600 / 10).setpoint_rate_hz
    mavsdk = plan_link(100.0, 115200 / 10, pair=False)
    assert mavsdk.state_messages == STATE_ODOMETRY  # MAVSDK reads ODOMETRY only


def test_too_slow_a_link_is_refused_naming_what_the_minimum_needs() -> None:
    with pytest.raises(LinkBudgetError) as err:
        plan_link(100.0, 9600 / 10)
    text = str(err.value)
    assert text.startswith("link budget: 960 B/s") and f"{MIN_RATE_HZ:.1f} Hz" in text
    assert "--baud" in text
