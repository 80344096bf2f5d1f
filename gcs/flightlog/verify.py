"""`gcs replay --verify`: re-run the controller on the logged inputs, demand identical outputs.

The law is rebuilt from the log's own metadata (the vehicle TOML text, the gains TOML text and
the law name), started from `law.initial_state()` and fed every logged (state, reference) in
order. Each recomputed setpoint (before and after validation) must serialise to exactly the
logged JSON (floats at repr precision, so this is a bit-for-bit comparison, including the sign of
zero). The first divergence is reported with the step, the field and both values.
"""

from __future__ import annotations

import json
import tempfile
import tomllib
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from gcs.errors import UserError
from gcs.flightlog import schemas as sch
from gcs.flightlog.reader import LogReadResult
from gcs.flightlog.records import RecordFormatError, setpoint_to_json, step_from_json
from gcs.laws.base import ControlLaw
from gcs.vehicle_model import ControllerModel, load_controller_model

LawFactory = Callable[[str, ControllerModel, Path | None], ControlLaw]

_dumps = json.JSONEncoder(separators=(",", ":"), sort_keys=True, allow_nan=False).encode


@dataclass(frozen=True)
class VerifyResult:
    ok: bool
    steps_checked: int
    steps_total: int
    law: str
    message: str
    divergence: dict[str, Any] | None = None

    def to_json(self) -> dict[str, Any]:
        return asdict(self)  # every field, in order


def _toml_text(log: LogReadResult, name: str, table: str | None) -> str | None:
    """The TOML text stored in metadata `name` (key "toml", else any value that parses)."""
    data = log.metadata.get(name)
    if not data:
        return None
    candidates = [data["toml"]] if "toml" in data else list(data.values())
    for text in candidates:
        try:
            doc = tomllib.loads(text)
        except tomllib.TOMLDecodeError:
            continue
        if table is None or table in doc:
            return text
    return None


def _first_diff(a: Any, b: Any, path: str = "") -> tuple[str, Any, Any] | None:
    if isinstance(a, dict) and isinstance(b, dict):
        for k in sorted(set(a) | set(b)):
            d = _first_diff(a.get(k), b.get(k), f"{path}.{k}" if path else k)
            if d:
                return d
        return None
    if isinstance(a, list) and isinstance(b, list) and len(a) == len(b):
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            d = _first_diff(x, y, f"{path}[{i}]")
            if d:
                return d
        return None
    return None if _dumps(a) == _dumps(b) else (path, a, b)


def default_law_factory(name: str, model: ControllerModel, gains: Path | None) -> ControlLaw:
    from gcs.laws import make_law

    return make_law(name, model, gains)


def verify_log(log: LogReadResult, law_factory: LawFactory | None = None) -> VerifyResult:
    """Re-run the law over the logged steps; raises UserError if the log cannot be verified."""
    factory = law_factory or default_law_factory
    steps = [(t, m) for t, m in log.iter_json(sch.TOPIC_STEP)]
    if not steps:
        raise UserError(f"{log.source}: no controller steps to verify")
    vehicle_text = _toml_text(log, "vehicle", "vehicle")
    if vehicle_text is None:
        raise UserError(f"{log.source}: metadata 'vehicle' with a [vehicle] TOML table is missing")
    gains_text = _toml_text(log, "gains", None)
    total = len(steps)
    with tempfile.TemporaryDirectory(prefix="flatsmc-verify-") as tmp:
        vehicle_path = Path(tmp) / "vehicle.toml"
        vehicle_path.write_text(vehicle_text, encoding="utf-8")
        model = load_controller_model(vehicle_path)
        gains_path: Path | None = None
        if gains_text is not None:
            gains_path = Path(tmp) / "gains.toml"
            gains_path.write_text(gains_text, encoding="utf-8")
        law: ControlLaw | None = None
        law_name = ""
        law_state: Any = None
        for i, (t_ns, d) in enumerate(steps):
            try:
                rec = step_from_json(d)
            except RecordFormatError as exc:
                raise UserError(f"{log.source}: controller step {i}: {exc}") from None
            if law is None or rec.law != law_name:
                law_name = rec.law
                law = factory(law_name, model, gains_path)
                law_state = law.initial_state()
            out = law.step(law_state, rec.state, rec.reference)
            law_state = out.law_state
            for key, sp in (("setpoint", out.setpoint), ("raw_setpoint", out.raw_setpoint)):
                got = setpoint_to_json(sp)
                want = d.get(key)
                if _dumps(got) != _dumps(want):
                    where = _first_diff(want, got) or (key, want, got)
                    field_path = f"{key}.{where[0]}" if where[0] else key
                    div = {
                        "step": i,
                        "log_time_ns": t_ns,
                        "t_vehicle_s": rec.t_vehicle_s,
                        "field": field_path,
                        "logged": where[1],
                        "recomputed": where[2],
                    }
                    return VerifyResult(
                        False,
                        i,
                        total,
                        law_name,
                        f"diverges at step {i} (t_vehicle {rec.t_vehicle_s:.4f} s): "
                        f"{field_path} logged {where[1]!r}, recomputed {where[2]!r}",
                        div,
                    )
    note = "" if gains_text is not None else " (no gains metadata: bundled default gains used)"
    return VerifyResult(
        True, total, total, law_name, f"all {total} steps reproduced bit for bit{note}"
    )
