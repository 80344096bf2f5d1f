"""`sitl-plant` options for how hard the vehicle is (docs/emulator.md "Command line")."""

from __future__ import annotations

import pytest

from sitl_plant.cli import build_parser, config_from_args, main
from sitl_plant.endpoint import LENIENT_SETTINGS, EmulatorConfig, EmulatorError


def _config(*argv: str) -> EmulatorConfig:
    return config_from_args(build_parser().parse_args(list(argv)))


def test_defaults_are_as_hard_as_the_autopilots() -> None:
    cfg = _config()
    assert cfg.boot_uptime_s is None and cfg.ekf_warmup_s is None
    assert cfg.gps and cfg.hover_param == "configured"
    assert not cfg.estimator_error and cfg.battery_sag_pct_per_min == 0.0
    assert cfg.uplink.bandwidth_bytes_s is None
    assert cfg.warmup_s() == 5.0 and _config("--autopilot", "ardupilot").warmup_s() == 40.0


def test_every_hardening_option_reaches_the_config() -> None:
    cfg = _config("--uptime", "600", "--ekf-warmup", "12.5", "--no-gps", "--hover-param", "true",
                  "--estimator-error", "--battery-sag", "3", "--baud", "57600")  # fmt: skip
    assert cfg.boot_uptime_s == 600.0 and cfg.ekf_warmup_s == 12.5 and not cfg.gps
    assert cfg.hover_param == "true" and cfg.estimator_error
    assert cfg.battery_sag_pct_per_min == 3.0
    assert cfg.uplink.bandwidth_bytes_s == cfg.downlink.bandwidth_bytes_s == 5760.0


def test_lenient_settings_are_valid_config_fields() -> None:
    cfg = EmulatorConfig(**LENIENT_SETTINGS)
    assert cfg.uptime_s() == 0.0 and cfg.warmup_s() == 0.0 and cfg.hover_param == "true"


@pytest.mark.parametrize(
    ("argv", "expected"),
    [
        (["--uptime", "nan"], "--uptime nan: not finite"),
        (["--uptime", "-1"], "uptime -1.0 s: need 0 <= s <= 1e7"),
        (["--ekf-warmup", "-3"], "ekf warm-up -3.0 s: need 0 <= s <= 86400"),
        (["--battery-sag", "150"], "battery sag 150.0 %/min: need 0 <= pct <= 100"),
        (["--baud", "0"], "--baud 0.0: must be > 0"),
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
