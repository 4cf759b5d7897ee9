"""How the default spreading radius was chosen: the coverage of the free area that a
set of 5 scripted teacher demonstrations gives, for each radius, over the first 400
sets of the teacher stream (none skipped).

    .venv/bin/python benchmarks/calibrate_radius.py [--map FILE] [--demos 5] [--sets 400]

The paper's 5 demonstrations covered 64% of the free area. The table shows, per radius,
the mean, median and spread of a set's coverage and the share of sets within 64 ± 2 %
(the sets an experiment takes by default).
"""

from __future__ import annotations

import argparse

import numpy as np

from hfdlab.core.demo_sets import stream_coverages
from hfdlab.core.params import Params
from hfdlab.sim.lab import Lab

PAPER_COVERAGE = 0.64


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--map", default=None)
    parser.add_argument("--demos", type=int, default=5)
    parser.add_argument("--sets", type=int, default=400)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    lab = Lab.load(args.map)
    print(f"{args.demos} teacher demonstrations a set, the first {args.sets} sets of the "
          f"teacher stream of seed {args.seed}, {lab.map.name}")
    print("radius   mean  median    sd    min    max  within 64±2%")
    best = None
    for radius in range(0, 11):
        covs = stream_coverages(lab, Params(radius=radius), args.seed, args.demos, args.sets)
        mean = float(np.mean(covs))
        within = float(np.mean(np.abs(covs - PAPER_COVERAGE) <= 0.02 + 1e-12))
        mark = "  <- default" if radius == Params().radius else ""
        print(f"{radius:6d} {mean:6.1%} {np.median(covs):7.1%} {covs.std(ddof=1):5.1%} "
              f"{covs.min():6.1%} {covs.max():6.1%} {within:13.1%}{mark}")
        if best is None or abs(mean - PAPER_COVERAGE) < abs(best[1] - PAPER_COVERAGE):
            best = (radius, mean)
    print(f"mean nearest to the paper's {PAPER_COVERAGE:.0%}: radius {best[0]} ({best[1]:.1%})")


if __name__ == "__main__":
    main()
