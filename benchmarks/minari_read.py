"""How long hfdlab takes to read a Minari dataset of FEILab-v0 (its own reader: the
folder's checks, the HDF5 survey, the arrays through a Python file object), beside
Minari's own reading of the same trusted dataset (``load_dataset`` and
``iterate_episodes``) in the same run.

    .venv/bin/python benchmarks/minari_read.py [--demos 1000] [--repeat 3]

The dataset is one hfdlab exports itself (teacher demonstrations), in a temporary root.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
import warnings

from hfdlab.core.demonstrations import teacher_demonstration
from hfdlab.saves.minari import export_dataset, load_dataset_demonstrations
from hfdlab.sim.lab import Lab


def best_of(repeat: int, fn) -> float:
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return min(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--demos", type=int, default=1000)
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    lab = Lab.load()
    demos = [teacher_demonstration(lab, seed) for seed in range(args.demos)]
    steps = sum(len(d) for d in demos)
    with tempfile.TemporaryDirectory() as root:
        os.environ["MINARI_DATASETS_PATH"] = root
        export_dataset(lab, demos, "bench/read-v0")
        import minari

        def by_minari():
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                dataset = minari.load_dataset("bench/read-v0")
                return [(e.observations, e.actions, e.infos["pose"])
                        for e in dataset.iterate_episodes()]  # fmt: skip

        ours = best_of(args.repeat, lambda: load_dataset_demonstrations("bench/read-v0", lab))
        theirs = best_of(args.repeat, by_minari)
    print(f"{args.demos} episodes, {steps:,} steps; best of {args.repeat}")
    print(f"hfdlab (checks and all)  {ours * 1e3:8.1f} ms")
    print(f"Minari (arrays only)     {theirs * 1e3:8.1f} ms")
    print(f"ratio hfdlab / Minari    {ours / theirs:8.2f}")


if __name__ == "__main__":
    main()
