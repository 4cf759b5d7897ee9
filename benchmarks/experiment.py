"""The paper's full protocol on the fast engine, and the per-step rate of the
reference engine on a smaller run, measured in the same run.

    .venv/bin/python benchmarks/experiment.py [--reference-episodes N]

Prints wall time and steps per second of 3 algorithms × 10 sessions × 500
episodes (warm JIT cache: one small run first), then the reference engine's
steps per second on the same loop and their ratio.
"""

from __future__ import annotations

import argparse
import os
import time

from hfdlab.core.experiment import Experiment, run_experiment
from hfdlab.core.params import Params
from hfdlab.sim.lab import Lab


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--reference-episodes", type=int, default=2)
    args = parser.parse_args()
    lab = Lab.load()
    run_experiment(lab, Experiment(episodes=2, sessions=2))  # compile / load the cache

    exp = Experiment()
    t = time.perf_counter()
    results = run_experiment(lab, exp)
    wall = time.perf_counter() - t
    steps = results.field("steps").sum()
    fast = steps / wall
    print(f"full protocol  {len(exp.algorithms)} algorithms × {exp.sessions} sessions × "
          f"{exp.episodes} episodes on {os.cpu_count()} cores")
    print(f"  wall time    {wall:8.2f} s")
    print(f"  actions      {steps:12,.0f}")
    print(f"  rate         {fast / 1e6:8.2f} M actions/s")

    small = Experiment(episodes=args.reference_episodes, sessions=2, engine="reference",
                       params=Params(max_steps=3_000))  # fmt: skip
    t = time.perf_counter()
    ref_results = run_experiment(lab, small, workers=1)
    ref_wall = time.perf_counter() - t
    ref_steps = ref_results.field("steps").sum()
    ref = ref_steps / ref_wall
    print(f"reference      {ref_steps:,.0f} actions in {ref_wall:.1f} s on one thread: "
          f"{ref / 1e3:.1f} k actions/s")
    print(f"ratio          {fast / ref:8.0f} × (fast on all cores / reference on one)")


if __name__ == "__main__":
    main()
