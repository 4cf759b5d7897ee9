"""The demonstration sets' costs, each against its plain-Python twin in the same run:
the compiled teacher against teacher_demonstration_reference, the compiled spreading
against spread_reference, and the search for the default sets at 64 ± 2 %.

    .venv/bin/python benchmarks/demo_sets.py [--demos 200]
"""

from __future__ import annotations

import argparse
import time

from hfdlab.core import heuristics
from hfdlab.core.demo_sets import teacher_set, teacher_sets
from hfdlab.core.demonstrations import (
    goal_distances,
    teacher_demonstration,
    teacher_demonstration_reference,
)
from hfdlab.core.params import Experiment
from hfdlab.sim.lab import Lab
from hfdlab.sim.rng import derive_seed


def rate(func, n: int) -> float:
    t = time.perf_counter()
    for m in range(n):
        func(m)
    return (time.perf_counter() - t) / n


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--demos", type=int, default=200)
    args = parser.parse_args()
    lab = Lab.load()
    dist = goal_distances(lab)
    teacher_demonstration(lab, 1, dist)  # compile / load the cache
    pairs = [[p for d in teacher_set(lab, 0, 5, m, dist) for p in d.pairs()] for m in range(20)]
    heuristics.spread(lab, pairs[0])

    fast = rate(lambda m: teacher_demonstration(lab, derive_seed(5, m), dist), args.demos)
    slow = rate(lambda m: teacher_demonstration_reference(lab, derive_seed(5, m), dist),
                max(args.demos // 10, 5))  # fmt: skip
    print(f"teacher     compiled {fast * 1e3:7.3f} ms a demonstration, plain Python "
          f"{slow * 1e3:7.2f} ms: {slow / fast:6.0f} ×")
    fast = rate(lambda m: heuristics.spread(lab, pairs[m % 20]), 100)
    slow = rate(lambda m: heuristics.spread_reference(lab, pairs[m % 20]), 10)
    print(f"spreading   compiled {fast * 1e3:7.3f} ms a set of 5,      numpy "
          f"{slow * 1e3:7.2f} ms: {slow / fast:6.0f} ×")
    for count in (1, 20):
        t = time.perf_counter()
        sets = teacher_sets(lab, Experiment(demo_sets=count))
        print(f"default sets: the first {count:2d} at 64 ± 2 % (searched {sets[-1].index + 1:3d}) "
              f"in {time.perf_counter() - t:.2f} s")


if __name__ == "__main__":
    main()
