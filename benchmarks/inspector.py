"""The one-step inspector against the compiled loop it re-enacts, measured in the same run.

    .venv/bin/python benchmarks/inspector.py [--episodes N]

Prints the inspector's actions per second (a full record of each step: what the app's
space and f keys and `hfdlab explain` do) beside the compiled `run_episodes` on the same
streams (the app's N: ten episodes unseen), their ratio, and what it means for the
rest of Q-learning's first episode.
"""

from __future__ import annotations

import argparse
import time

from hfdlab.core.experiment import Experiment
from hfdlab.core.inspector import Inspector
from hfdlab.sim.lab import Lab


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--episodes", type=int, default=3, help="Q-learning episodes timed")
    args = parser.parse_args()
    lab = Lab.load()
    exp = Experiment()
    Inspector.for_session(lab, exp, "q", 1, []).run_episodes(1)  # compile / load the cache

    ins = Inspector.for_session(lab, exp, "q", 1, [])
    t = time.perf_counter()
    steps = 0
    for _ in range(args.episodes):
        steps += ins.finish_episode().steps
    python = steps / (time.perf_counter() - t)

    ins = Inspector.for_session(lab, exp, "q", 1, [])
    t = time.perf_counter()
    compiled_steps = sum(e.steps for e in ins.run_episodes(args.episodes))
    compiled = compiled_steps / (time.perf_counter() - t)
    assert compiled_steps == steps, "the two paths must take the same actions"

    first = Inspector.for_session(lab, exp, "q", 1, []).run_episodes(1)[0].steps
    print(f"Q-learning, session 1, episodes 1-{args.episodes}: {steps:,} actions")
    print(f"  inspector (a record per step) {python:12,.0f} actions/s")
    print(f"  compiled run_episodes         {compiled:12,.0f} actions/s  "
          f"({compiled / python:,.0f}× the inspector)")
    print(f"  episode 1 ({first:,} actions): the rest of it (f) takes "
          f"{first / python:.2f} s in the inspector, {first / compiled * 1e3:.1f} ms compiled")


if __name__ == "__main__":
    main()
