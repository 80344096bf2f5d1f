"""Control laws: the paper's sliding-mode laws (smc4, smc2) and the baselines (ff, pid, se3).

`make_law(name, model, gains_file)` builds one from the bundled gains (gains/default.toml),
optionally overlaid with a user gains file.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from gcs.errors import UserError
from gcs.laws.base import ControlLaw
from gcs.laws.ff import FeedForward
from gcs.laws.gains import load_gains
from gcs.laws.pid import Pid
from gcs.laws.se3 import Se3
from gcs.laws.smc2 import Smc2
from gcs.laws.smc4 import Smc4
from gcs.vehicle_model import ControllerModel

LAW_NAMES: tuple[str, ...] = ("smc2", "smc4", "ff", "pid", "se3")


def make_law(
    name: str,
    model: ControllerModel,
    gains_file: Path | None = None,
    *,
    overrides: dict[str, Any] | None = None,
) -> ControlLaw:
    """The named law with nominal `model` and gains (None = the bundled defaults).

    `overrides` sets single gains by dotted key on top (e.g. {"smc4.switching": "sgn"}).
    """
    if name not in LAW_NAMES:
        raise UserError(f"unknown control law {name!r}: expected one of {', '.join(LAW_NAMES)}")
    doc = load_gains(gains_file, overrides)
    try:
        if name == "smc4":
            return Smc4.from_doc(model, doc)
        if name == "smc2":
            return Smc2.from_doc(model, doc)
        if name == "ff":
            return FeedForward.from_doc(model, doc)
        if name == "pid":
            return Pid.from_doc(model, doc)
        return Se3.from_doc(model, doc)
    except KeyError as exc:
        raise UserError(f"{gains_file or doc.where('')}: missing gains key {exc}") from None


__all__ = ["LAW_NAMES", "ControlLaw", "make_law"]
