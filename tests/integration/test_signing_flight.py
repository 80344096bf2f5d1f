"""`--signing-key` end to end, as a user runs it: a `sitl-plant --lockstep --signing-key K`
process and a `gcs fly --lockstep --signing-key K` process over loopback UDP.

- the paper mission completes while an unsigned pymavlink client keeps sending the vehicle
  disarm / mode change / SETUP_SIGNING commands: none acts (the vehicle's own log shows it
  armed without a break until it landed) and the vehicle says how many frames it refused;
- the key (hex, base64 or raw) appears in no log, no stdout and no stderr of either process;
- a wrong key: gcs fly exits 3 with one line naming the signing key;
- a key file others can read: both commands exit 2 with one line, nothing written.
"""

from __future__ import annotations

import base64
import json
import os
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest

from gcs.flightlog import read_log

BIN = Path(sys.executable).parent
LENIENT_ARGS = ("--uptime", "0", "--ekf-warmup", "0", "--hover-param", "true")
SECRET = bytes(range(100, 132))
MAV_CMD_COMPONENT_ARM_DISARM = 400
MAV_CMD_DO_SET_MODE = 176
FORCE_DISARM = 21196


def _key_file(tmp_path: Path, name: str, secret: bytes, mode: int = 0o600) -> Path:
    path = tmp_path / name
    path.write_text(secret.hex() + "\n")
    os.chmod(path, mode)
    return path


@dataclass
class Plant:
    proc: subprocess.Popen[str]
    port: int
    log: Path

    def stop(self) -> str:
        self.proc.send_signal(signal.SIGTERM)
        try:
            _, err = self.proc.communicate(timeout=30)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            _, err = self.proc.communicate()
        return err


def _start_plant(tmp_path: Path, key: Path, lockstep: bool = True) -> Plant:
    log = tmp_path / "vehicle.mcap"
    clock = ["--lockstep"] if lockstep else []
    proc = subprocess.Popen(
        [str(BIN / "sitl-plant"), "--listen", "udpin:127.0.0.1:0", *clock, "--log",
         str(log), "--signing-key", str(key), *LENIENT_ARGS],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    assert proc.stdout is not None
    ready = proc.stdout.readline()
    if "listening on" not in ready:
        proc.kill()
        raise AssertionError(f"sitl-plant did not start: {ready!r} {proc.communicate()}")
    port = int(ready.split("listening on ")[1].split()[0].rpartition(":")[2])
    return Plant(proc, port, log)


def _gcs_fly(port: int, key: Path, log: Path) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [str(BIN / "gcs"), "fly", "--connect", f"udpout:127.0.0.1:{port}", "--lockstep",
         "--json", "--log", str(log), "--signing-key", str(key)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip


class UnsignedInjector(threading.Thread):
    """A pymavlink client on its own socket sending the vehicle, unsigned: a forced disarm,
    DO_SET_MODE and SET_MODE (PX4 HOLD), and a SETUP_SIGNING with its own key."""

    def __init__(self, port: int) -> None:
        super().__init__(daemon=True)
        os.environ["MAVLINK20"] = "1"
        from pymavlink import mavutil

        mavutil.set_dialect("ardupilotmega")
        self.conn: Any = mavutil.mavlink_connection(
            f"udpout:127.0.0.1:{port}", source_system=255, source_component=190
        )
        self.stop_event = threading.Event()
        self.sent = 0

    def run(self) -> None:
        mav = self.conn.mav
        hold = float(4 << 16 | 3 << 24)
        while not self.stop_event.wait(0.02):  # wall clock
            mav.command_long_send(1, 1, MAV_CMD_COMPONENT_ARM_DISARM, 0, 0, FORCE_DISARM,
                                  0, 0, 0, 0, 0)  # fmt: skip
            mav.command_long_send(1, 1, MAV_CMD_DO_SET_MODE, 0, 1, 4, 3, 0, 0, 0, 0)
            mav.set_mode_send(1, 1, int(hold))
            mav.setup_signing_send(1, 1, list(bytes(32 * [7])), 1)
            self.sent += 4

    def stop(self) -> None:
        self.stop_event.set()
        self.join(5)
        self.conn.close()


def _armed_runs(truth: list[dict[str, Any]]) -> list[tuple[int, int]]:
    """(first, last) sample index of each run of armed samples."""
    runs: list[tuple[int, int]] = []
    for i, sample in enumerate(truth):
        if sample["armed"]:
            if runs and runs[-1][1] == i - 1:
                runs[-1] = (runs[-1][0], i)
            else:
                runs.append((i, i))
    return runs


def test_a_signed_flight_completes_and_an_unsigned_injector_changes_nothing(
    tmp_path: Path,
) -> None:
    key = _key_file(tmp_path, "key", SECRET)
    plant = _start_plant(tmp_path, key)
    gcs_log = tmp_path / "gcs.mcap"
    injector = UnsignedInjector(plant.port)
    try:
        gcs = _gcs_fly(plant.port, key, gcs_log)
        time.sleep(0.5)  # the GCS first: the vehicle's peer is the first signed sender
        injector.start()
        out, err = gcs.communicate(timeout=300)
    finally:
        injector.stop()
        plant_err = plant.stop()
    summary = json.loads(out.strip().splitlines()[-1])
    assert gcs.returncode == 0 and summary["completed"], (summary, err[-2000:])
    assert injector.sent > 100

    truth = [d for _, d in read_log(plant.log, topics={"/truth/state"}).iter_json("/truth/state")]
    runs = _armed_runs(truth)
    assert len(runs) == 1, runs  # armed once, never disarmed by the injector
    first, last = runs[0]
    assert truth[last + 1]["landed"] if last + 1 < len(truth) else truth[last]["landed"]
    modes = [d["mode"] for d in truth[first : last + 1]]
    blocks = [m for i, m in enumerate(modes) if i == 0 or modes[i - 1] != m]
    # one offboard block; otherwise only the GCS's own modes: HOLD before arming (gcs/flight/
    # preflight.py), and after OFFBOARD its touchdown disarms (or a hand-over to HOLD, LAND)
    assert blocks.count("Offboard") == 1 and set(blocks) <= {"Hold", "Offboard", "Land"}, blocks
    refused = plant_err.split("signing refused ")[1].split()[0]
    assert int(refused) >= injector.sent // 2, plant_err  # the vehicle saw them and said so

    hidden = {
        "hex": SECRET.hex().encode(),
        "HEX": SECRET.hex().upper().encode(),
        "base64": base64.b64encode(SECRET).rstrip(b"="),
        "raw": SECRET,
    }
    for name, data in {
        "vehicle log": plant.log.read_bytes(),
        "gcs log": gcs_log.read_bytes(),
        "gcs stdout": out.encode(),
        "gcs stderr": err.encode(),
        "plant stderr": plant_err.encode(),
    }.items():
        for form, needle in hidden.items():
            assert needle not in data, f"the key ({form}) is in the {name}"


def test_a_wrong_key_fails_fast_with_one_line(tmp_path: Path) -> None:
    plant = _start_plant(tmp_path, _key_file(tmp_path, "key", SECRET))
    try:
        wrong = _key_file(tmp_path, "wrong", bytes(32 * [9]))
        gcs = _gcs_fly(plant.port, wrong, tmp_path / "gcs.mcap")
        out, err = gcs.communicate(timeout=120)
    finally:
        plant.stop()
    assert gcs.returncode == 3
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err
    assert lines[0].startswith("gcs fly: error: no signed heartbeat from the vehicle: check the")
    assert json.loads(out)["exit_code"] == 3


def test_a_gcs_without_a_key_is_told_the_vehicle_signs(tmp_path: Path) -> None:
    """PX4 takes the unsigned GCS heartbeat (its allow-list) and ignores every command."""
    plant = _start_plant(tmp_path, _key_file(tmp_path, "key", SECRET), lockstep=False)
    try:
        done = subprocess.run(
            [str(BIN / "gcs"), "fly", "--connect", f"udpout:127.0.0.1:{plant.port}", "--json",
             "--log", str(tmp_path / "gcs.mcap")],
            capture_output=True, text=True, timeout=120,
        )  # fmt: skip
    finally:
        plant.stop()
    assert done.returncode in (2, 3)  # a refused preflight (2) or a command unanswered (3)
    (line,) = done.stderr.strip().splitlines()
    assert line.endswith("(the vehicle signs its messages: fly with --signing-key)"), line


@pytest.mark.parametrize("command", ["sitl-plant", "gcs fly"])
def test_a_key_file_others_can_read_is_refused(tmp_path: Path, command: str) -> None:
    key = _key_file(tmp_path, "key", SECRET, mode=0o644)
    log = tmp_path / "out.mcap"
    argv = [str(BIN / command.split()[0]), *command.split()[1:], "--signing-key", str(key),
            "--log", str(log)]  # fmt: skip
    if command == "gcs fly":
        argv += ["--lockstep"]
    done = subprocess.run(argv, capture_output=True, text=True, timeout=60)
    assert done.returncode == 2
    assert done.stderr.strip().splitlines() == [
        f"{command}: error: --signing-key {key}: signing key has permissions 0644; "
        f"others must not read it (chmod 600 {key})"
    ]
    assert SECRET.hex() not in done.stderr + done.stdout
    assert not log.exists()  # refused before anything was written


@pytest.mark.parametrize(
    ("argv", "says"),
    [
        (["sitl-plant", "--signing-key", "{missing}"], "cannot open signing key"),
        (["gcs", "fly", "--signing-key", "{missing}"], "cannot open signing key"),
        (["gcs", "fly", "--backend", "mavsdk", "--signing-key", "{key}"],
         "--signing-key needs the pymavlink backend"),
    ],
)  # fmt: skip
def test_unusable_signing_options_are_one_line_exit_2(
    tmp_path: Path, argv: list[str], says: str
) -> None:
    key = _key_file(tmp_path, "key", SECRET)
    args = [a.format(missing=tmp_path / "missing", key=key) for a in argv]
    done = subprocess.run([str(BIN / args[0]), *args[1:], "--log", str(tmp_path / "x.mcap")],
                          capture_output=True, text=True, timeout=60)  # fmt: skip
    assert done.returncode == 2
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and says in lines[0], done.stderr
    assert not (tmp_path / "x.mcap").exists()
