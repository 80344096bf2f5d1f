"""`sitl-plant` options for how hard the vehicle is (docs/emulator.md "Command line")."""

from __future__ import annotations

import pytest

from sitl_plant.cli import build_parser, config_from_args, main
from sitl_plant.endpoint import LENIENT_SETTINGS, EmulatorConfig, EmulatorError
from sitl_plant.link_impairment import BurstLoss


def _config(*argv: str) -> EmulatorConfig:
    return config_from_args(build_parser().parse_args(list(argv)))


def test_defaults_are_as_hard_as_the_autopilots() -> None:
    cfg = _config()
    assert cfg.boot_uptime_s is None and cfg.ekf_warmup_s is None
    assert cfg.gps and cfg.hover_param == "configured"
    assert not cfg.estimator_error and cfg.battery_sag_pct_per_min == 0.0
    assert cfg.uplink.bandwidth_bytes_s is None
    assert cfg.warmup_s() == 5.0 and _config("--autopilot", "ardupilot").warmup_s() == 40.0
    # ArduCopter config.h ARMING_DELAY_SEC: motors held off 2 s after arming; PX4 has none.
    assert _config("--autopilot", "ardupilot").motor_arming_delay_s() == 2.0
    assert cfg.arming_delay_s is None and cfg.motor_arming_delay_s() == 0.0


def test_every_hardening_option_reaches_the_config() -> None:
    cfg = _config("--uptime", "600", "--ekf-warmup", "12.5", "--no-gps", "--hover-param", "true",
                  "--estimator-error", "--battery-sag", "3", "--baud", "57600",
                  "--autopilot", "ardupilot", "--arming-delay", "0.5")  # fmt: skip
    assert cfg.motor_arming_delay_s() == 0.5
    assert cfg.boot_uptime_s == 600.0 and cfg.ekf_warmup_s == 12.5 and not cfg.gps
    assert cfg.hover_param == "true" and cfg.estimator_error
    assert cfg.battery_sag_pct_per_min == 3.0
    assert cfg.uplink.bandwidth_bytes_s == cfg.downlink.bandwidth_bytes_s == 5760.0


def test_loss_options_per_direction() -> None:
    """--loss and --burst-loss set both directions; the -up/-down forms override one."""
    cfg = _config("--loss", "0.05", "--loss-down", "0.2", "--burst-loss", "0.1,8",
                  "--burst-loss-up", "0.02,3", "--delay-ms", "20")  # fmt: skip
    assert (cfg.uplink.loss, cfg.downlink.loss) == (0.05, 0.2)
    assert cfg.uplink.burst == BurstLoss.from_mean(0.02, 3)
    assert cfg.downlink.burst == BurstLoss.from_mean(0.1, 8)
    assert cfg.uplink.delay_ns == cfg.downlink.delay_ns == 20_000_000
    assert _config().uplink.burst is None


def test_lenient_settings_are_valid_config_fields() -> None:
    cfg = EmulatorConfig(**LENIENT_SETTINGS)
    assert cfg.uptime_s() == 0.0 and cfg.warmup_s() == 0.0 and cfg.hover_param == "true"
    assert cfg.motor_arming_delay_s() == 0.0


@pytest.mark.parametrize(
    ("argv", "expected"),
    [
        (["--uptime", "nan"], "--uptime nan: not finite"),
        (["--uptime", "-1"], "uptime -1.0 s: need 0 <= s <= 1e7"),
        (["--ekf-warmup", "-3"], "ekf warm-up -3.0 s: need 0 <= s <= 86400"),
        (["--battery-sag", "150"], "battery sag 150.0 %/min: need 0 <= pct <= 100"),
        (["--baud", "0"], "--baud 0.0: must be > 0"),
        (["--arming-delay", "inf"], "--arming-delay inf: not finite"),
        (["--arming-delay", "1"], "arming delay 1.0 s: ArduCopter only (PX4 has none)"),
        (
            ["--autopilot", "ardupilot", "--arming-delay", "-1"],
            "arming delay -1.0 s: need 0 <= s <= 60",
        ),
        (["--burst-loss", "0.1"], "--burst-loss '0.1': expected LOSS,LEN (e.g. 0.05,10)"),
        (
            ["--burst-loss-up", "0.1,0.5"],
            "--burst-loss-up '0.1,0.5': burst length 0.5 packets: need >= 1",
        ),
        (["--loss-down", "1.5"], "link impairment: loss probability 1.5 outside [0, 1]"),
    ],
)
def test_bad_values_get_one_line_and_exit_2(
    argv: list[str], expected: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err == f"sitl-plant: error: {expected}"
    with pytest.raises(EmulatorError):
        _config(*argv)
