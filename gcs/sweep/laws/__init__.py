"""Batched forms of the control laws, for the campaign engine (`gcs.sweep.engine`).

They live here, not in `gcs/laws`, because they are the campaign's implementation detail: the
scalar laws in `gcs/laws` are the reference (what flies over MAVLink, what `gcs replay
--verify` re-runs), and each batched law is tested against its scalar law on the same flights
(tests/unit/test_sweep_batched.py). Registering a law here is all the engine needs.
"""

from __future__ import annotations

from collections.abc import Callable

from gcs.laws.base import ControlLaw
from gcs.sweep.laws.attitude import BatchFf, BatchPid, BatchSe3, BatchSmc2
from gcs.sweep.laws.base import BatchLaw, BatchOut, BatchRef, BatchState
from gcs.sweep.laws.smc4 import BatchSmc4

BATCHED_LAWS: dict[str, Callable[[list[ControlLaw]], BatchLaw]] = {
    "smc2": BatchSmc2,
    "smc4": BatchSmc4,
    "se3": BatchSe3,
    "pid": BatchPid,
    "ff": BatchFf,
}

__all__ = ["BATCHED_LAWS", "BatchLaw", "BatchOut", "BatchRef", "BatchState"]
