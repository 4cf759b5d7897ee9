"""Compile the fast engine once, ahead of its first use (``make run``, ``make test``).

``python -m hfdlab.core.warm`` compiles every numba kernel the commands, the app and
the Gymnasium environments call, into the cache of these sources
(:mod:`hfdlab.sim.kernel_cache`), and says so while it does: a cold compile takes tens of
seconds, which a newcomer should not take for a hang. On a warm cache it returns at
once, having checked a marker that the last complete warm-up left.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

from hfdlab.sim import kernel_cache

# a cold compile takes about 46 s of one core (`time python -m hfdlab.core.warm`)
USUAL = "under a minute"
MARKER = ".warm"


def marker() -> Path:
    return kernel_cache.cache_dir() / MARKER


def is_warm() -> bool:
    """Whether a complete warm-up of these sources is on disk."""
    return marker().exists()


def compile_everything() -> None:
    """Call each compiled kernel once (numba compiles it, or loads it from the cache)."""
    import numpy as np

    from hfdlab.sim.gym.vector import FEILabSonarVectorEnv, FEILabVectorEnv
    from hfdlab.sim.lab import Lab

    from .experiment import Experiment, run_experiment
    from .params import Params

    lab = Lab.load()
    run_experiment(lab, Experiment(episodes=1, sessions=1, demos=1,
                                   params=Params(max_steps=100), target_coverage=None),
                   workers=1)
    for vector in (FEILabVectorEnv, FEILabSonarVectorEnv):
        env = vector(num_envs=2, map=lab)
        env.reset(seed=0)
        env.step(np.zeros(2, dtype=np.int64))
        env.close()


def main() -> int:
    if is_warm():
        return 0
    print(f"compiling the fast engine, once: usually {USUAL} …", file=sys.stderr,
          flush=True)
    started = time.perf_counter()
    compile_everything()
    marker().parent.mkdir(parents=True, exist_ok=True)
    marker().touch()
    kernel_cache.prune()
    print(f"compiled the fast engine in {time.perf_counter() - started:.0f} s", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
