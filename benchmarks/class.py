"""Throughput of a class's training queue (`hfdlab serve --class`), beside the same sets
trained in-process one after another, in the same run.

Run: .venv/bin/python benchmarks/class.py [--sets 4] [--protocol 3x30] [--workers N]

1. In-process: each of --sets teacher sets (3 demonstrations each) is trained with
   run_experiment (the class's protocol, one thread), one after another.
2. The queue: a class store gets the same sets handed in by as many students, and
   --workers worker processes (saves/class_training.py, as the server starts them,
   this process standing in for the server) train them. "cold": from the workers'
   start (imports and numba's cache included) until the last set's results are
   stored; "warm": the same sets handed in again to the pool that is up.
Prints sets per minute of both and their ratio. The tab benchmark of issue 23 (30 tabs
at once) waits for the warm tab pool, which is not built.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def _until_done(store, total: int, started: float) -> float:
    while store.counts()["done"] + store.counts()["failed"] < total:
        time.sleep(0.05)
    return time.perf_counter() - started


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--sets", type=int, default=4)
    parser.add_argument("--protocol", default="3x30")
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    args = parser.parse_args()

    from hfdlab.core.demo_sets import teacher_set
    from hfdlab.core.experiment import run_experiment
    from hfdlab.core.params import Experiment
    from hfdlab.saves.class_store import ClassStore
    from hfdlab.saves.class_training import parse_protocol
    from hfdlab.sim.lab import Lab
    from hfdlab.sim.maps import load_map

    sessions, episodes = parse_protocol(args.protocol)
    lab = Lab.from_map(load_map())
    sets = [teacher_set(lab, 0, 3, n) for n in range(args.sets)]
    exp = Experiment(episodes=episodes, sessions=sessions, seed=0)
    run_experiment(lab, exp, demonstrations=sets[0], workers=1)  # numba's cache, warm

    started = time.perf_counter()
    for demos in sets:
        run_experiment(lab, exp, demonstrations=demos, workers=1)
    in_process = time.perf_counter() - started

    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        with ClassStore(folder) as store:
            store.put(class_id="bench", map=load_map().to_toml(), seed="0",
                      sessions=str(sessions), episodes=str(episodes))  # fmt: skip
            students = [store.join(f"student {n}")[0] for n in range(args.sets)]
            started = time.perf_counter()
            workers = [subprocess.Popen([sys.executable, "-m", "hfdlab.saves.class_training",
                                         f"--class-dir={folder}",
                                         f"--server-pid={os.getpid()}"])
                       for _ in range(args.workers)]  # fmt: skip
            try:
                # Cold: the workers start (imports, numba's cache) with the sets queued.
                for student, demos in zip(students, sets, strict=True):
                    store.submit(student.id, demos)
                cold = _until_done(store, args.sets, started)
                # Warm: the same sets handed in again to the pool that is up, as in a
                # class whose server started before the students handed in.
                started = time.perf_counter()
                for student, demos in zip(students, sets, strict=True):
                    store.submit(student.id, demos)
                warm = _until_done(store, 2 * args.sets, started)
                failed = store.counts()["failed"]
            finally:
                for w in workers:
                    w.terminate()
                for w in workers:
                    w.wait(10)
    print(f"{args.sets} sets of 3 teacher demonstrations, {sessions} sessions × {episodes} "
          f"episodes, Q-learning + HAQL + HfDAQL each")
    print(f"in-process, one after another: {in_process:7.1f} s  "
          f"{60 * args.sets / in_process:6.1f} sets/min")
    for what, seconds in (("cold", cold), ("warm", warm)):
        print(f"class queue, {args.workers} worker(s), {what}: {seconds:7.1f} s  "
              f"{60 * args.sets / seconds:6.1f} sets/min  "
              f"({in_process / seconds:.2f}× in-process)")
    if failed:
        print(f"{failed} sets FAILED")
    print(f"load average {os.getloadavg()[0]:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
