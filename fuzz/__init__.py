"""Structure-aware fuzzing of every parser: MAVLink receive paths and untrusted files.

A dev tool shipped like `benchmarks` (a top-level package, `python -m fuzz`), not part of the
ground station: `gcs` and `sitl_plant` never import it. The same generators serve the bounded,
seeded runs in the test suite and the long runs of the harness; see docs/reliability.md.
"""
