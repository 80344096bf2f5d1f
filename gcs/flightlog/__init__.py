"""MCAP flight logs: a crash-safe non-blocking writer, a damage-tolerant reader, and replay.

See docs/logging.md for the channels, schemas, frames and the crash-safety design.
"""

from gcs.flightlog.reader import LogMessage, LogReadResult, read_log
from gcs.flightlog.records import ControllerStepRecord
from gcs.flightlog.writer import FlightLogWriter, toml_metadata

__all__ = [
    "ControllerStepRecord",
    "FlightLogWriter",
    "LogMessage",
    "LogReadResult",
    "read_log",
    "toml_metadata",
]
