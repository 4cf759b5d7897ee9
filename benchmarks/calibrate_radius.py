"""How the default spreading radius was chosen: the coverage of the free area that
5 scripted teacher demonstrations give, for each radius, over 20 teacher seeds.

    .venv/bin/python benchmarks/calibrate_radius.py [--map FILE] [--demos 5]

The paper's 5 demonstrations covered 64% of the free area; the default radius is
the one whose mean coverage comes nearest to that.
"""

from __future__ import annotations

import argparse

import numpy as np

from hfdlab.core import heuristics
from hfdlab.core.demonstrations import teacher_demonstrations
from hfdlab.core.params import Params
from hfdlab.sim.lab import Lab

PAPER_COVERAGE = 0.64


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--map", default=None)
    parser.add_argument("--demos", type=int, default=5)
    parser.add_argument("--seeds", type=int, default=20)
    args = parser.parse_args()
    lab = Lab.load(args.map)
    demo_sets = [teacher_demonstrations(lab, args.demos, seed) for seed in range(args.seeds)]
    print(f"{args.demos} teacher demonstrations, {args.seeds} seeds, {lab.map.name}")
    print("radius  mean coverage  min    max")
    best = None
    for radius in range(0, 11):
        covs = [heuristics.coverage(lab, heuristics.spread(
            lab, [p for d in demos for p in d.pairs()], radius=radius)) for demos in demo_sets]
        mean = float(np.mean(covs))
        mark = "  <- default" if radius == Params().radius else ""
        print(f"{radius:6d}  {mean:13.1%}  {min(covs):5.1%}  {max(covs):5.1%}{mark}")
        if best is None or abs(mean - PAPER_COVERAGE) < abs(best[1] - PAPER_COVERAGE):
            best = (radius, mean)
    print(f"nearest to the paper's {PAPER_COVERAGE:.0%}: radius {best[0]} ({best[1]:.1%})")


if __name__ == "__main__":
    main()
