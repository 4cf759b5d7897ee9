"""How long ``hfdlab reproduce`` takes on this machine, part by part, beside the paper's
protocol on one demonstration set in the same run.

    .venv/bin/python benchmarks/reproduce.py [--demo-sets 20]
"""

from __future__ import annotations

import argparse
import os
import time

from hfdlab.core.experiment import Experiment, run_experiment
from hfdlab.core.reproduce import reproduce
from hfdlab.sim.lab import Lab


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--demo-sets", type=int, default=20)
    args = parser.parse_args()
    lab = Lab.load()
    run_experiment(lab, Experiment(episodes=2, sessions=2))  # compile / load the cache
    t = time.perf_counter()
    run_experiment(lab, Experiment())
    one = time.perf_counter() - t
    cpu = time.process_time()
    report = reproduce(lab, Experiment(demo_sets=args.demo_sets))
    cpu = time.process_time() - cpu
    print(f"one set (3 × 10 × 500)   {one:6.1f} s")
    print(f"hfdlab reproduce          {report.seconds:6.1f} s wall, {cpu:.0f} s of CPU on "
          f"{os.cpu_count()} cores ({report.seconds / one:.0f} × one set)")
    for part, seconds in report.timings.items():
        print(f"  {part:<22}  {seconds:6.1f} s")


if __name__ == "__main__":
    main()
