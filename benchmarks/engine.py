"""The fast engine against the pure-Python reference, measured in the same run.

Prints actions per second of each under a uniformly random policy (with the
full back-off semantics, restarting at the goal), their ratio, and the numba
compile time from a cold cache and from a warm one.

    .venv/bin/python benchmarks/engine.py [--actions N] [--reference-actions N]
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time

from hfdlab.sim import engine
from hfdlab.sim.lab import Lab
from hfdlab.sim.reference import ReferenceEngine
from hfdlab.sim.rng import SplitMix64, seed_state

_COMPILE_PROBE = """
import time
t = time.perf_counter()
from hfdlab.sim import engine
from hfdlab.sim.lab import Lab
from hfdlab.sim.rng import seed_state
lab = Lab.load()
engine.random_walk(lab.world, 10, seed_state(0))
print(time.perf_counter() - t)
"""


def fast_rate(lab: Lab, n: int, repeats: int = 3) -> tuple[float, tuple]:
    engine.random_walk(lab.world, 1000, seed_state(0))  # compiled before timing
    best = 0.0
    for r in range(repeats):
        t = time.perf_counter()
        result = engine.random_walk(lab.world, n, seed_state(r))
        best = max(best, n / (time.perf_counter() - t))
    return best, result


def reference_rate(lab: Lab, n: int) -> float:
    ref = ReferenceEngine(lab)
    rng = SplitMix64(0)
    x, y, k = ref.random_start(rng)
    t = time.perf_counter()
    for _ in range(n):
        x, y, k, _, _, _, terminal = ref.step(x, y, k, rng.below(engine.N_ACTIONS))
        if terminal:
            x, y, k = ref.random_start(rng)
    return n / (time.perf_counter() - t)


def compile_seconds() -> tuple[float, float]:
    """Import + lab + first call, in a fresh interpreter with an empty, then warm, cache."""
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        runs = [
            float(subprocess.run([sys.executable, "-c", _COMPILE_PROBE], env=env, check=True,
                                 capture_output=True, text=True).stdout)
            for _ in range(2)
        ]  # fmt: skip
    return runs[0], runs[1]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--actions", type=int, default=20_000_000)
    parser.add_argument("--reference-actions", type=int, default=20_000)
    args = parser.parse_args()
    lab = Lab.load()
    fast, (goals, backoffs, seconds) = fast_rate(lab, args.actions)
    ref = reference_rate(lab, args.reference_actions)
    cold, warm = compile_seconds()
    print(f"fast engine       {fast / 1e6:8.2f} M actions/s  (one core, random policy, "
          f"{args.actions:,} actions: {backoffs / args.actions:.1%} back-offs, {goals} goals)")
    print(f"reference engine  {ref / 1e3:8.2f} k actions/s  ({args.reference_actions:,} actions)")
    print(f"ratio             {fast / ref:8.0f} ×")
    print(f"start-up, cold numba cache  {cold:6.2f} s  (import, lab, compile, first call)")
    print(f"start-up, warm numba cache  {warm:6.2f} s")


if __name__ == "__main__":
    main()
