"""The flight core of `gcs fly` and its vehicle ports (see docs/architecture.md).

- config: FlightConfig (frozen, typed), Geofence, phase timers with their clocks, exit codes;
- supervisor: the pure phase transition; checks: the pure abort and progress checks;
- reference: the mission's trajectory placed and timed on the vehicle clock;
- core: FlightCore, the one loop (observe -> events -> actions, control step, status, result);
- ports: the VehiclePort protocol; pymavlink_port and mavsdk_port: the two adapters;
- result, status: the summary and the live status line.

Only the light, pure parts are re-exported here; import the core and the ports from their
modules (the MAVSDK port imports `mavsdk`).
"""

from gcs.flight.config import (
    EXIT_ABORTED,
    EXIT_BAD_INPUT,
    EXIT_LINK,
    EXIT_OK,
    EXIT_REFUSED,
    FlightConfig,
    Geofence,
    geofence_for,
)
from gcs.flight.result import FlightResult

__all__ = [
    "EXIT_ABORTED",
    "EXIT_BAD_INPUT",
    "EXIT_LINK",
    "EXIT_OK",
    "EXIT_REFUSED",
    "FlightConfig",
    "FlightResult",
    "Geofence",
    "geofence_for",
]
