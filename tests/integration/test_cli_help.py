"""Smoke test of the installed console scripts, run as a user runs them (real subprocesses).

Every command has `--help` with an example (DESIGN §5) and exits 0; bad input gets one line
on stderr naming the problem and a non-zero exit, never a traceback (DESIGN §2).
"""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.integration

TIMEOUT_S = 60


def script(name: str) -> str:
    """The console script installed beside this interpreter (the venv the tests run in)."""
    here = Path(sys.executable).parent / name
    found = str(here) if here.exists() else shutil.which(name)
    assert found, f"console script {name!r} is not installed: pip install -e '.[dev]'"
    return found


def run(argv: list[str], cwd: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [script(argv[0]), *argv[1:]],
        capture_output=True, text=True, timeout=TIMEOUT_S, cwd=cwd, stdin=subprocess.DEVNULL,
    )  # fmt: skip


@pytest.mark.parametrize(
    "argv",
    [
        ["gcs", "--help"],
        ["gcs", "fly", "--help"],
        ["gcs", "plan", "--help"],
        ["gcs", "replay", "--help"],
        ["gcs", "paper", "--help"],
        ["gcs", "sweep", "--help"],
        ["gcs", "bench", "--help"],
        ["sitl-plant", "--help"],
    ],
    ids=" ".join,
)
def test_help_exits_0_and_shows_an_example(argv: list[str], tmp_path: Path) -> None:
    p = run(argv, tmp_path)
    assert p.returncode == 0, p.stderr
    assert p.stderr == ""
    text = p.stdout
    prog = argv[0] if len(argv) == 2 else f"{argv[0]} {argv[1]}"
    assert text.startswith(f"usage: {prog}"), text[:80]
    at = text.lower().find("example")
    assert at >= 0, text
    assert f"{argv[0]} " in text[at:]  # and the example is a command line of this program
    assert list(tmp_path.iterdir()) == []  # --help writes nothing


def test_gcs_help_lists_every_subcommand(tmp_path: Path) -> None:
    text = run(["gcs", "--help"], tmp_path).stdout
    for name in ("fly", "plan", "replay", "paper", "sweep", "bench"):
        assert f"    {name} " in text, name


def assert_one_line_error(p: subprocess.CompletedProcess[str], prog: str, *names: str) -> None:
    assert p.returncode not in (0, None), p
    err = p.stderr.strip()
    assert "Traceback" not in p.stderr, p.stderr
    assert len(err.splitlines()) == 1, err
    assert err.startswith(f"{prog}: error: "), err
    for name in names:
        assert name in err, (name, err)


@pytest.mark.parametrize("command", ["fly", "plan", "sweep"])
def test_missing_mission_file_is_one_line_and_exit_2(command: str, tmp_path: Path) -> None:
    p = run(["gcs", command, "no/such/mission.toml"], tmp_path)
    assert_one_line_error(p, f"gcs {command}", "no/such/mission.toml")
    assert p.returncode == 2
    assert list(tmp_path.iterdir()) == []  # no log, no runs/ directory for a refused flight


@pytest.mark.parametrize("command", ["fly", "plan"])
def test_malformed_mission_file_is_one_line_and_exit_2(command: str, tmp_path: Path) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text("[mission\nname = 'x'\n", encoding="utf-8")
    p = run(["gcs", command, str(bad)], tmp_path)
    assert_one_line_error(p, f"gcs {command}", "bad.toml")
    assert p.returncode == 2


def test_replay_of_a_missing_or_foreign_file_is_one_line(tmp_path: Path) -> None:
    assert_one_line_error(run(["gcs", "replay", "gone.mcap"], tmp_path), "gcs replay", "gone.mcap")
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"not an mcap file\n" * 10)
    p = run(["gcs", "replay", str(junk)], tmp_path)
    assert_one_line_error(p, "gcs replay", "junk.mcap", "not an MCAP file")


def test_sitl_plant_with_a_missing_vehicle_file_is_one_line(tmp_path: Path) -> None:
    p = run(["sitl-plant", "--vehicle", "no/such/vehicle.toml"], tmp_path)
    assert_one_line_error(p, "sitl-plant", "no/such/vehicle.toml")


def test_unreachable_vehicle_is_one_line_and_exit_3(free_udp_port: int, tmp_path: Path) -> None:
    log = tmp_path / "x.mcap"
    p = run(["gcs", "fly", "--connect", f"udpout:127.0.0.1:{free_udp_port}",
             "--connect-timeout", "1", "--log", str(log)], tmp_path)  # fmt: skip
    assert_one_line_error(p, "gcs fly", "no vehicle heartbeat within 1 s")
    assert p.returncode == 3
    assert log.stat().st_size > 0  # the log of the failed attempt is kept


def closed_tcp_port() -> int:
    """A loopback TCP port nobody listens on (bound, then closed)."""
    import socket

    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def test_refused_tcp_is_exit_3_with_one_json_object_and_nothing_else(tmp_path: Path) -> None:
    import json

    log = tmp_path / "x.mcap"
    port = closed_tcp_port()
    p = run(["gcs", "fly", "--connect", f"tcp:127.0.0.1:{port}", "--json",
             "--connect-timeout", "2", "--log", str(log)], tmp_path)  # fmt: skip
    assert_one_line_error(p, "gcs fly", f"tcp:127.0.0.1:{port}", "refused")
    assert p.returncode == 3
    assert "sleeping" not in p.stdout + p.stderr  # no pymavlink retry loop
    lines = p.stdout.strip().splitlines()
    assert len(lines) == 1, p.stdout  # stdout is exactly the JSON object
    out = json.loads(lines[0])
    assert out["completed"] is False and out["exit_code"] == 3
    assert "refused" in out["error"] and out["log"] == str(log)


@pytest.mark.parametrize(
    ("argv", "names"),
    [
        (["--connect", "bogus:xyz"], ["bogus:xyz", "unknown kind of endpoint"]),
        (["--connect", "tcp:127.0.0.1:xyz"], ["port 'xyz'"]),
        (["--connect", "udpin:0.0.0.0"], ["udpin:HOST:PORT"]),
        (["--connect-timeout", "-1"], ["--connect-timeout -1", "positive"]),
        (["--connect-timeout", "0", "--connect", "udpin:0.0.0.0:14540"], ["--connect-timeout"]),
        (["--hover-thrust", "1.5"], ["--hover-thrust 1.5"]),
    ],
    ids=lambda v: " ".join(v) if isinstance(v, list) else "",
)
def test_bad_connect_options_are_exit_2_and_json_under_json(
    argv: list[str], names: list[str], tmp_path: Path
) -> None:
    import json

    p = run(["gcs", "fly", *argv], tmp_path)
    assert_one_line_error(p, "gcs fly", *names)
    assert p.returncode == 2 and p.stdout == ""
    assert list(tmp_path.iterdir()) == []  # refused before any log or runs/ directory
    pj = run(["gcs", "fly", *argv, "--json"], tmp_path)
    assert pj.returncode == 2
    out = json.loads(pj.stdout)
    assert out == {"completed": False, "exit_code": 2, "error": out["error"], "log": None}
    assert names[0] in out["error"]


def test_unreachable_vehicle_under_json_is_one_json_object(
    free_udp_port: int, tmp_path: Path
) -> None:
    import json

    log = tmp_path / "x.mcap"
    p = run(["gcs", "fly", "--connect", f"udpout:127.0.0.1:{free_udp_port}", "--json",
             "--connect-timeout", "0.5", "--log", str(log)], tmp_path)  # fmt: skip
    assert p.returncode == 3
    out = json.loads(p.stdout)
    assert out["completed"] is False and out["exit_code"] == 3 and out["log"] == str(log)
    assert "no vehicle heartbeat within 0.5 s" in out["error"]
