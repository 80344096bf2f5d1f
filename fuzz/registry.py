"""The fuzz targets by name: how to build each, what it counts, what to instrument and measure."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol


class Target(Protocol):
    """One receiver or loader under fuzz (see fuzz/link_targets.py, fuzz/file_targets.py)."""

    def one_input(self, data: bytes) -> int:
        """Feed one fuzz input; returns how many frames (or files) it made."""
        ...

    def genuine_check(self) -> Any:
        """Legitimate input is still taken (link targets); file targets return None."""
        ...


@dataclass(frozen=True)
class TargetSpec:
    name: str
    unit: str  # "frames" or "files"
    make: Callable[[int], Target]  # seed -> target
    instrument: tuple[str, ...]  # module prefixes atheris instruments for coverage
    measure: tuple[tuple[str, str], ...]  # (module, qualname) whose line coverage is reported
    about: str


def _gcs_link(seed: int) -> Target:
    from fuzz.link_targets import GcsLinkTarget

    return GcsLinkTarget("px4")


def _emulator(autopilot: str) -> Callable[[int], Target]:
    def make(seed: int) -> Target:
        from fuzz.link_targets import EmulatorTarget

        return EmulatorTarget(autopilot, seed=seed)

    return make


def _wire_parse(seed: int) -> Target:
    from fuzz.wire_targets import WireParseTarget

    return WireParseTarget()


def _toml(seed: int) -> Target:
    from fuzz.file_targets import TomlTarget

    return TomlTarget()


def _mcap(seed: int) -> Target:
    from fuzz.file_targets import McapTarget

    return McapTarget()


_PARSER = (
    ("pymavlink.dialects.v20.ardupilotmega", "MAVLink.parse_char"),
    ("pymavlink.dialects.v20.ardupilotmega", "MAVLink._MAVLink__parse_char_legacy"),
    ("pymavlink.dialects.v20.ardupilotmega", "MAVLink.decode"),
)
_EMU_PARSER = tuple(("pymavlink.dialects.v20.common", q) for _, q in _PARSER)
_EMULATOR_MEASURE = (
    *_EMU_PARSER,
    ("sitl_plant.endpoint", "Emulator._receive_chunk"),
    ("sitl_plant.endpoint", "Emulator._receive"),
    ("sitl_plant.personality.base", "Personality"),
    ("sitl_plant.params_store", "ParamStore"),
)

TARGETS: dict[str, TargetSpec] = {
    spec.name: spec
    for spec in (
        TargetSpec(
            "gcs-link",
            "frames",
            _gcs_link,
            ("gcs", "flightdefs", "pymavlink.dialects.v20.ardupilotmega"),
            (
                *_PARSER,
                ("flightdefs.wire_parse", "FrameReader"),
                ("gcs.link.connection", "MavlinkLink.poll"),
                ("gcs.link.connection", "MavlinkLink._account"),
                ("gcs.link.connection", "MavlinkLink._dispatch"),
                ("gcs.link.telemetry", "TelemetryTracker"),
            ),
            "vehicle -> ground station: MavlinkLink.poll + TelemetryTracker (PX4 facts)",
        ),
        TargetSpec(
            "wire-parse",
            "frames",
            _wire_parse,
            ("flightdefs", "pymavlink.dialects.v20.ardupilotmega"),
            (*_PARSER, ("flightdefs.wire_parse", "FrameReader")),
            "the lean frame reader against pymavlink's parser on the same hostile reads",
        ),
        TargetSpec(
            "emulator-px4",
            "frames",
            _emulator("px4"),
            ("sitl_plant", "pymavlink.dialects.v20.common"),
            (*_EMULATOR_MEASURE, ("sitl_plant.personality.px4", "Px4Personality")),
            "ground station -> emulator endpoint, PX4 personality, lockstep",
        ),
        TargetSpec(
            "emulator-ardupilot",
            "frames",
            _emulator("ardupilot"),
            ("sitl_plant", "pymavlink.dialects.v20.common"),
            (
                *_EMULATOR_MEASURE,
                ("sitl_plant.personality.ardupilot", "ArduPilotPersonality"),
            ),
            "ground station -> emulator endpoint, ArduPilot personality, lockstep",
        ),
        TargetSpec(
            "toml",
            "files",
            _toml,
            ("gcs", "sitl_plant", "trajectories", "tomllib"),
            (
                ("gcs.toml_files", "load_toml_text"),
                ("gcs.mission", "load_mission"),
                ("gcs.mission", "_Ctx"),
                ("gcs.mission", "_waypoints"),
                ("gcs.mission", "_bezier"),
                ("gcs.vehicle_model", "load_controller_model"),
                ("gcs.laws.gains", "load_gains"),
                ("gcs.laws.gains", "GainsDoc"),
                ("gcs.laws", "make_law"),
                ("sitl_plant.params", "load_plant_params"),
                ("sitl_plant.params", "_Reader"),
            ),
            "mission, vehicle, gains and plant-parameter TOML loaders",
        ),
        TargetSpec(
            "mcap",
            "files",
            _mcap,
            ("gcs.flightlog", "gcs.commands.replay"),
            (
                ("gcs.flightlog.reader", "read_log"),
                ("gcs.flightlog.reader", "_Scanner"),
                ("gcs.flightlog.summary", "summarize"),
                ("gcs.commands.replay", "run"),
            ),
            "MCAP flight-log reader and `gcs replay` (summary, --json)",
        ),
    )
}
