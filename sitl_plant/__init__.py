"""flatsmc vehicle emulator: quadrotor physics, autopilot inner loops and a MAVLink personality.

`sitl_plant` imports nothing from `gcs`. The physics and inner loops are pure (explicit state,
no clock, no I/O); the MAVLink endpoint is a thin adapter around them.
"""
