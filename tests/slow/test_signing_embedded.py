"""`gcs fly --lockstep --signing-key FILE` with the built-in emulator (no --connect): the
embedded vehicle gets the same key, the paper mission completes, and every frame the ground
station received (its own log's /mavlink/raw "in" frames, as they came off the wire) is signed
with the key. About 30 s of wall time on a loaded 2-core machine."""

from __future__ import annotations

import base64
import hashlib
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from flightdefs.mavlink_signing import SigningKey, Verifier
from gcs.flightlog import read_log

pytestmark = pytest.mark.slow
BIN = Path(sys.executable).parent


def test_embedded_signed_flight_completes_and_everything_received_is_signed(
    tmp_path: Path,
) -> None:
    phrase = "paper mission signing test"
    key_file = tmp_path / "key"
    key_file.write_text(phrase + "\n")
    os.chmod(key_file, 0o600)
    log = tmp_path / "gcs.mcap"
    done = subprocess.run(
        [str(BIN / "gcs"), "fly", "--lockstep", "--json", "--log", str(log),
         "--signing-key", str(key_file)],
        capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    summary = json.loads(done.stdout.strip().splitlines()[-1])
    assert done.returncode == 0 and summary["completed"], (summary, done.stderr[-2000:])
    assert phrase not in done.stdout + done.stderr and phrase.encode() not in log.read_bytes()

    verifier = Verifier(SigningKey(hashlib.sha256(phrase.encode()).digest()))
    raw = read_log(log, topics={"/mavlink/raw"}).iter_json("/mavlink/raw")
    frames = [base64.b64decode(d["frame_b64"]) for _, d in raw if d["direction"] == "in"]
    assert len(frames) > 1000
    reasons = {verifier.check(f, 0.0).reason for f in frames}
    assert reasons == {"signed"}, reasons
