"""The sweep's local pool starts its workers warm: each is forked from one fork server
that has loaded the compiled engine, so a worker pays neither numba's import nor the
engine's loading (about 1.5 s of CPU each, at every sweep's start). The results stay
those of the engine itself (tests/test_sweep.py) and the workers still die with the
sweep (tests/test_orphans.py)."""

import os

from hfdlab.core.executors import LocalPool

# Evaluated in a worker before it has run anything: what it has of its own.
LOADED = "len(__import__('hfdlab.core.learning', fromlist=['_']).run_episodes.overloads)"
PARENT = "__import__('os').getppid()"


def test_a_fresh_worker_has_the_compiled_engine_loaded_before_its_first_cell():
    with LocalPool(2) as pool:
        futures = [pool._executor(slot).submit(eval, LOADED) for slot in range(2)]
        assert all(f.result(timeout=600) > 0 for f in futures), \
            "a worker of the pool started without the compiled engine"


def test_the_workers_come_from_one_server_not_from_the_sweep():
    with LocalPool(2) as pool:
        parents = {pool._executor(slot).submit(eval, PARENT).result(timeout=600)
                   for slot in range(2)}  # fmt: skip
    assert len(parents) == 1 and os.getpid() not in parents, parents
