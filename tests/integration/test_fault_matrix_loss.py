"""Packet loss, the CI slice of the matrix (issue 14): 20 % of the uplink (setpoints, commands)
lost, i.i.d. and in Gilbert-Elliott bursts of mean 10 packets, lockstep (exact, deterministic):
the paper mission completes with smc2, RMS within 2 cm (measured 0.19 cm for both; a clean
flight 0.19 cm). The whole matrix, both directions and 1-20 %:
tests/slow/test_fault_matrix_loss_long.py.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from fault_matrix_helpers import check_loss_row, fly_all, loss_spec

pytestmark = pytest.mark.integration


def test_20_percent_uplink_loss_iid_and_in_bursts(tmp_path: Path) -> None:
    specs = [loss_spec("up", kind, 0.2) for kind in ("iid", "burst")]
    for spec, run in zip(specs, fly_all(specs, tmp_path, parallel=2), strict=True):
        check_loss_row(run, "up", "iid" if "iid" in spec.name else "burst", 0.2)
