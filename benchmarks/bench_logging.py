"""placeholder"""

from benchmarks.harness import Bench

BENCHES: list[Bench] = []
