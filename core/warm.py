"""Compile the fast engine once, ahead of its first use (``make run``, ``make test``).

``python -m hfdlab.core.warm`` compiles every numba kernel the commands, the app and
the Gymnasium environments call, into the cache of these sources
(:mod:`hfdlab.sim.kernel_cache`), and says so while it does: a cold compile takes tens of
seconds, which a newcomer should not take for a hang. On a warm cache it returns at
once, having checked a marker that the last complete warm-up left.

It also compiles the package's own bytecode (``.pyc``) where it is missing or stale:
pip does so for every installed library, but not for an editable install, and where
the environment disables writing bytecode (``PYTHONDONTWRITEBYTECODE``) every start
would compile hfdlab's modules afresh (about a tenth of a second of `hfdlab train`).
Python checks each ``.pyc`` against its source, so a stale one is never run.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

from hfdlab.sim import kernel_cache

# a cold compile takes about 46 s of one core (`time python -m hfdlab.core.warm`)
USUAL = "under a minute"
MARKER = ".warm"
ROOMS = ("hfdlab.sim", "hfdlab.core", "hfdlab.saves", "hfdlab.tui")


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


def compile_bytecode() -> None:
    """Write the ``.pyc`` of every module of the installed package that lacks a
    current one (quietly: an unwritable folder is left as it is)."""
    import compileall
    from importlib.util import find_spec

    for room in ROOMS:  # found, not imported: the rooms above core stay unread here
        for folder in find_spec(room).submodule_search_locations:
            compileall.compile_dir(folder, quiet=2)


def main() -> int:
    compile_bytecode()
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
