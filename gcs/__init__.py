"""flatsmc ground station: flatness-based sliding-mode offboard control over MAVLink.

Layers, from pure to impure: `flightdefs.frames` and `gcs.flatness` (maths), `gcs.laws` (control
laws with explicit state), then the adapters: link, supervisor, logging, CLI.
"""

__version__ = "0.1.0"
