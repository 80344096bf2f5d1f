"""`python -m benchmarks [--quick] [--json FILE] [--only PATTERN]`: run the performance suite."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from benchmarks import all_benches
from benchmarks.harness import add_arguments, run


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m benchmarks",
        description="flatsmc performance suite: every figure of the product, with its limits.",
        epilog="example: python -m benchmarks --quick --json bench.json",
    )
    add_arguments(parser)
    return run(parser.parse_args(argv), all_benches())


if __name__ == "__main__":
    sys.exit(main())
