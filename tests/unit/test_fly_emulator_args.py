"""`gcs fly`'s options for the embedded emulator (gcs/commands/fly.py): --param NAME=VALUE is
passed through, a malformed one is refused in one line naming it (exit 2) before anything
starts; --hover-nominal and --hover-true exclude each other."""

from __future__ import annotations

import argparse

import pytest

from gcs.cli import main
from gcs.commands.fly import emulator_params


def test_params_are_parsed_in_order() -> None:
    args = argparse.Namespace(param=["MPC_THR_HOVER=0.42", " SIM_EKF_OK =1"])
    assert emulator_params(args) == (("MPC_THR_HOVER", 0.42), ("SIM_EKF_OK", 1.0))


@pytest.mark.parametrize("bad", ["MPC_THR_HOVER", "=0.5", "MPC_THR_HOVER=half", "X=nan"])
def test_a_malformed_param_is_one_line_exit_2(
    bad: str, tmp_path: object, capsys: pytest.CaptureFixture[str]
) -> None:
    code = main(["fly", "--lockstep", "--param", bad, "--log", f"{tmp_path}/f.mcap"])
    err = capsys.readouterr().err
    assert code == 2 and f"--param {bad!r}" in err and len(err.strip().splitlines()) == 1


def test_hover_nominal_and_true_exclude_each_other(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["fly", "--hover-nominal", "--hover-true"])
    assert exc.value.code == 2
    assert "not allowed with" in capsys.readouterr().err
