"""Run the performance suite (the same as `python -m benchmarks`).

Physical limits first (OS timer, loopback UDP round trip, one pymavlink parse), then the
controller, trajectories, physics, MAVLink, logging, the closed loop against `sitl-plant`, and
the peers where they are installed. Figures are reported, never asserted.

example: gcs bench --quick --json bench.json
"""

from __future__ import annotations

import argparse


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from benchmarks.harness import add_arguments as suite_arguments

    suite_arguments(parser)


def run(args: argparse.Namespace) -> int:
    from benchmarks import all_benches
    from benchmarks.harness import run as run_suite

    return run_suite(args, all_benches())
