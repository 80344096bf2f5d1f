"""Shared test helpers: a free loopback UDP port, the lockstep `Flight` harness and its
`flights` fixture (the Flights a test makes, stopped after it).

Test modules must not import each other; what several of them need lives here. `Flight` is a
class, not a fixture (tests build it with per-test emulator options), so modules that use it
write `from conftest import Flight` (tests/ is on sys.path because it is not a package).
"""

from __future__ import annotations

import json
import socket
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from gcs.cli import main
from sitl_plant.endpoint import LENIENT_SETTINGS, Emulator, EmulatorConfig


@pytest.fixture
def free_udp_port() -> int:
    """A UDP port on 127.0.0.1 that was free a moment ago (bound, read, released)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


class Flight:
    """A lockstep emulator on a free port and a `gcs fly` run against it.

    By default (`hardened=True`) it flies the emulator's defaults, as hard as the real
    autopilots (issue 10): vehicle clock at a random uptime (drawn from the seed), estimator
    warm-up, hover parameter configured (not the truth). `hardened=False` pins
    `sitl_plant.endpoint.LENIENT_SETTINGS` (vehicle clock at 0, estimator ready at start, hover
    parameter = the truth's) unless the test sets them: only where a test needs it, saying why.
    """

    def __init__(
        self, autopilot: str = "px4", rate: float = 100.0, *, hardened: bool = True,
        **config: Any,
    ) -> None:  # fmt: skip
        self.rate = rate
        settings: dict[str, Any] = {} if hardened else dict(LENIENT_SETTINGS)
        settings.update(config)
        self.emulator = Emulator(
            EmulatorConfig(
                listen="udpin:127.0.0.1:0",
                autopilot=autopilot,
                lockstep=True,
                lockstep_rate_hz=rate,
                **settings,
            )
        )
        url = self.emulator.start()
        self.url = "udpout:127.0.0.1:" + url.rpartition(":")[2]

    def fly(
        self, tmp_path: Path, capsys: pytest.CaptureFixture[str], *extra: str
    ) -> tuple[int, Any]:
        self.log = tmp_path / "flight.mcap"
        argv = ["fly", "--connect", self.url, "--lockstep", "--json", "--rate", str(self.rate),
                "--log", str(self.log), "--connect-timeout", "5", *extra]  # fmt: skip
        code = main(argv)
        captured = capsys.readouterr()
        out = captured.out.strip()
        self.err = captured.err
        return code, (json.loads(out.splitlines()[-1]) if out else None)

    @property
    def mode(self) -> str:
        return str(self.emulator.personality.mode)

    def stop(self) -> None:
        self.emulator.stop()


@pytest.fixture
def flights() -> Iterator[list[Flight]]:
    """The `Flight`s a test makes (append them); each is stopped after the test."""
    made: list[Flight] = []
    yield made
    for f in made:
        f.stop()
