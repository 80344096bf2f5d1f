"""Packet loss, the whole matrix (issue 14): 1, 5, 10 and 20 % of the packets of one direction
lost, i.i.d. or in Gilbert-Elliott bursts, while `gcs fly` (smc2) flies the paper mission
against a `sitl-plant` process: the mission completes; RMS per row in docs/reliability.md.

- uplink (setpoints, commands): lockstep, so the row is exact and deterministic (a lost setpoint
  still ticks the vehicle's clock: what a real vehicle sees is a setpoint missing from its
  period);
- downlink (telemetry, ACKs, TIMESYNC): real time. A lockstep gcs loses 2 s of wall time on every
  lost end-of-tick marker (`LOCKSTEP_SILENCE_S` in gcs/link/connection.py), so 20 % downlink
  loss in bursts in lockstep took over five minutes (killed at 300 s): not a fault of the link,
  a limit of lockstep over a lossy downlink (docs/reliability.md).

Bursts have a mean run length of 10 packets (`--burst-loss LOSS,10`): 0.1 s of setpoints at
100 Hz, less of the downlink (it carries several streams), well inside COM_OF_LOSS_T (1 s) and
the gcs's --stale-after (0.5 s). Each row also checks the loss applied was the loss asked for (the
emulator's own count, `sitl-plant: link uplink lost L of S ...` on its stderr).

The CI slice (20 % uplink, i.i.d. and bursts): tests/integration/test_fault_matrix_loss.py.
Real-time rows measure the host too: on the shared machine at load 9-13 the downlink rows were
load-dominated (docs/reliability.md); re-run them alone before concluding anything.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from fault_matrix_helpers import FlightRun, check_loss_row, fly_all, loss_spec

pytestmark = [pytest.mark.slow, pytest.mark.long]  # real time, minutes: python -m pytest -m long

LEVELS = (0.01, 0.05, 0.10, 0.20)


_runs: dict[str, dict[str, FlightRun]] = {}


def matrix(direction: str, tmp_path_factory: pytest.TempPathFactory) -> dict[str, FlightRun]:
    """All eight rows of one direction, flown once and kept for the module."""
    if direction not in _runs:
        specs = [loss_spec(direction, kind, loss) for kind in ("iid", "burst") for loss in LEVELS]
        workdir: Path = tmp_path_factory.mktemp(f"loss_{direction}")
        # lockstep rows two at a time; real-time rows one at a time (they measure the host too)
        runs = fly_all(specs, workdir, parallel=2 if direction == "up" else 1, report=print)
        _runs[direction] = {run.spec.name: run for run in runs}
    return _runs[direction]


@pytest.mark.parametrize("direction", ["up", "down"])
@pytest.mark.parametrize("kind", ["iid", "burst"])
@pytest.mark.parametrize("loss", LEVELS)
def test_the_paper_mission_completes_under_loss(
    direction: str, kind: str, loss: float, tmp_path_factory: pytest.TempPathFactory
) -> None:
    run = matrix(direction, tmp_path_factory)[loss_spec(direction, kind, loss).name]
    check_loss_row(run, direction, kind, loss)
