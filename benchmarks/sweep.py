"""Sweeps: throughput on the local pool, scaling on a local Dask cluster, and the
per-cell overhead of each path, measured in one run.

    .venv/bin/python benchmarks/sweep.py [--points 20] [--tiny 300] [--skip-dask]
    .venv/bin/python benchmarks/sweep.py --against OTHER/.venv/bin/python [--pairs 2]
    .venv/bin/python benchmarks/sweep.py --before REF [--pairs 2]

0. With `--against` or `--before` (only this): the local pool of this checkout beside the
   pool of another checkout (its own venv's python: the commit before a change; or the
   commit REF exported and run with this venv, as benchmarks/startup.py does), in turns,
   on one sweep of `--points` protocols × 3 algorithms at `--sessions` × `--episodes`:
   from the pool's start to its close, *busy*, the CPU time the workers got over
   wall × cores, and the *fixed cost*, the time from the start to the first cell's
   work plus from the last cell's result to the close, by the wall clock and by the
   CPU time of every process the pool started before the first cell, per worker (a
   fork server's included; on a loaded machine, the CPU figures
   and their ratios say more; the load average is printed beside them).

1. Throughput: a grid over α of `--points` values, so that every point is a whole
   protocol (3 algorithms × 10 sessions × 500 episodes: 3 protocol-sized cells, one
   per algorithm), on the local pool of one process per core. Prints cells and
   protocols per minute and two shares of the cores: *busy*, the time the workers
   spent inside cells over wall × workers (what the pool itself wastes), and *CPU*,
   the CPU time the worker processes got over wall × cores (what the machine gave;
   other load on the machine lowers it, not the pool).
2. Scaling: the same sweep on a local Dask cluster of 1 and of 2 single-threaded
   workers: speed-up and efficiency (speed-up / workers).
3. Overhead: `--tiny` cells of one 100-action episode each, on the local pool and on
   the 2-worker Dask cluster: (wall × workers − time inside cells) / cells; beside it,
   the cost of as many Dask tasks that only return their argument (Dask's own).

Workers are started and their compiled code loaded before each measurement. The
machine's load average is printed beside the figures: the machine may be shared.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import psutil

from hfdlab.core.executors import DaskCluster, LocalPool
from hfdlab.core.params import Experiment, Params
from hfdlab.core.sweep import Sweep, parse_grid
from hfdlab.sim.maps import load_map


def alpha_sweep(points: int, exp: Experiment) -> Sweep:
    values = ",".join(f"{0.1 + 0.2 * n / max(points - 1, 1):.4f}" for n in range(points))
    sweep = Sweep((parse_grid([f"alpha={values}"]),), exp, 1, load_map(None))
    sweep.check()
    return sweep


def tiny_sweep(points: int) -> Sweep:
    """Cells of one 100-action episode: what handing a cell out costs, little else."""
    return alpha_sweep(points, Experiment(algorithms=("haql",), episodes=1, sessions=1,
                                          params=Params(max_steps=100)))  # fmt: skip


def measure(executor, sweep: Sweep) -> dict:
    """Run every cell once; wall time, time inside cells, and the workers' CPU time."""
    executor.warm_up(sweep.map)
    pids = executor.pids()
    procs = [psutil.Process(p) for p in pids]
    cpu0 = sum(sum(p.cpu_times()[:2]) for p in procs)
    cells = sweep.cells()
    start = time.perf_counter()
    inside = 0.0
    for result in executor.run(cells, sweep.map):
        inside += result.seconds
    wall = time.perf_counter() - start
    cpu = sum(sum(p.cpu_times()[:2]) for p in procs) - cpu0
    return {"cells": len(cells), "wall": wall, "inside": inside, "cpu": cpu,
            "workers": len(pids)}  # fmt: skip


def pool_life(sweep: Sweep, tiny: Sweep) -> dict:
    """One whole life of a local pool over `sweep`: start, warm-up, every cell, close;
    then, in another pool, `tiny`'s cells for the cost of handing out a cell. Uses only
    what every version of LocalPool has (run in another checkout too)."""
    cores = os.cpu_count() or 1
    start = time.perf_counter()
    pool = LocalPool()
    pool.warm_up(sweep.map)
    workers = len(pool.pids())
    # Every process the pool started (a fork server too, whose CPU its workers save).
    procs = psutil.Process().children(recursive=True)
    warm_cpu = _cpu(procs)
    first = last = None
    for result in pool.run(sweep.cells(), sweep.map):
        last = time.perf_counter()
        begun = last - result.seconds  # at the latest: the result travelled after
        first = begun if first is None else min(first, begun)
    cpu = _cpu(procs)  # the workers' whole lives
    pool.close()
    end = time.perf_counter()
    with LocalPool() as pool:
        handing = _overhead(measure(pool, tiny))
    return {"handing": handing, "wall": end - start, "busy": cpu / ((end - start) * cores),
            "fixed": (first - start) + (end - last), "start": first - start, "end": end - last,
            "fixed_cpu": warm_cpu / workers, "load": os.getloadavg()[0]}  # fmt: skip


def _cpu(procs: list[psutil.Process]) -> float:
    total = 0.0
    for p in procs:
        with contextlib.suppress(psutil.NoSuchProcess):
            total += sum(p.cpu_times()[:2])
    return total


WARM = ("from hfdlab.core.sweep import warm_up; from hfdlab.sim.maps import load_map; "
        "warm_up(load_map(None))")


def compare(args: argparse.Namespace) -> None:
    """Part 0: this checkout's pool beside another's, in turns, medians of `pairs`."""
    me = [sys.executable, __file__, "--child", str(args.points), str(args.sessions),
          str(args.episodes)]  # fmt: skip
    runs: dict[str, list[dict]] = {"before": [], "now": []}
    with tempfile.TemporaryDirectory(prefix="hfdlab-sweep-") as tmp:
        env = dict(os.environ)
        python = args.against
        if args.before is not None:  # this venv, the commit's rooms first on the path
            from startup import export

            env["PYTHONPATH"], python = str(export(args.before, Path(tmp))), sys.executable
            subprocess.run([python, "-c", WARM], env=env, check=True)  # its numba cache
        for _ in range(args.pairs):
            for name, exe, e in (("before", python, env), ("now", sys.executable, os.environ)):
                out = subprocess.run([exe, *me[1:]], capture_output=True, text=True,
                                     check=True, env=e)  # fmt: skip
                runs[name].append(json.loads(out.stdout.splitlines()[-1]))

    def med(name: str, key: str) -> float:
        return statistics.median(r[key] for r in runs[name])

    cells = 3 * args.points
    print(f"0. local pool, {cells} cells ({args.points} protocols of {args.sessions} sessions "
          f"× {args.episodes} episodes), median of {args.pairs} runs each, in turns")  # fmt: skip
    print(f"   {'':<28} {'before':>9} {'now':>9} {'now/before':>11}")
    for key, label, unit in (("wall", "wall, start to close", "s"),
                             ("busy", "busy (worker CPU/wall×cores)", "%"),
                             ("fixed", "fixed cost, wall", "s"),
                             ("start", "  start to first cell", "s"),
                             ("end", "  last result to closed", "s"),
                             ("fixed_cpu", "start-up CPU per worker", "s"),
                             ("handing", "per tiny cell (wall×workers", "ms")):  # fmt: skip
        b, n = med("before", key), med("now", key)
        show = {"%": lambda x: f"{x:9.1%}", "s": lambda x: f"{x:8.2f}s",
                "ms": lambda x: f"{x * 1e3:7.2f}ms"}[unit]  # fmt: skip
        print(f"   {label:<28} {show(b)} {show(n)} {n / b if b else float('nan'):11.2f}")
    print(f"   {'  − inside cells) / cells':<28}")
    loads = [r["load"] for rs in runs.values() for r in rs]
    print(f"   load average during the runs: {min(loads):.1f} … {max(loads):.1f}; {load()}")


def load() -> str:
    return "load average " + " ".join(f"{x:.1f}" for x in os.getloadavg())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--points", type=int, default=20)
    parser.add_argument("--tiny", type=int, default=300)
    parser.add_argument("--skip-dask", action="store_true")
    parser.add_argument("--against", metavar="PYTHON", help="part 0 only: beside this python's "
                        "checkout (its venv's bin/python)")  # fmt: skip
    parser.add_argument("--before", metavar="REF", help="part 0 only: beside this commit "
                        "(exported, run with this venv), instead of --against")
    parser.add_argument("--pairs", type=int, default=2)
    parser.add_argument("--sessions", type=int, default=10)
    parser.add_argument("--episodes", type=int, default=500)
    parser.add_argument("--child", nargs=3, type=int, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        points, sessions, episodes = args.child
        exp = Experiment(sessions=sessions, episodes=episodes)
        print(json.dumps(pool_life(alpha_sweep(points, exp), tiny_sweep(args.tiny))))
        return
    if args.against or args.before:
        print(f"{os.cpu_count()} cores; {load()}")
        compare(args)
        return
    cores = os.cpu_count() or 1
    protocol = alpha_sweep(args.points, Experiment())
    tiny = tiny_sweep(args.tiny)
    print(f"{cores} cores; {load()}")

    with LocalPool() as pool:
        local = measure(pool, protocol)
        local_tiny = measure(pool, tiny)
    w = local["workers"]
    print(f"\n1. local pool of {w} processes, {local['cells']} protocol-sized cells "
          f"({args.points} protocols)")
    print(f"   wall            {local['wall']:8.1f} s")
    print(f"   throughput      {local['cells'] / local['wall'] * 60:8.1f} cells/min = "
          f"{args.points / local['wall'] * 60:.1f} protocols/min")
    print(f"   busy            {local['inside'] / (local['wall'] * w):8.1%} of {w} workers "
          "(time inside cells)")
    print(f"   CPU             {local['cpu'] / (local['wall'] * cores):8.1%} of {cores} cores "
          f"(worker CPU time; {load()})")
    if args.skip_dask:
        print(f"\n3. overhead per cell, local pool: "
              f"{_overhead(local_tiny) * 1e3:.2f} ms ({local_tiny['cells']} tiny cells)")
        return

    from distributed import LocalCluster

    dask = {}
    for n in (1, 2):
        cluster = LocalCluster(n_workers=n, threads_per_worker=1, host="127.0.0.1",
                               dashboard_address=None, processes=True)  # fmt: skip
        with cluster, DaskCluster(cluster.scheduler_address, timeout=60) as executor:
            dask[n] = measure(executor, protocol)
            if n == 2:
                dask["tiny"] = measure(executor, tiny)
                dask["null"] = null_tasks(executor.client, args.tiny)
    speedup = dask[1]["wall"] / dask[2]["wall"]
    print(f"\n2. local Dask cluster, the same {len(protocol.cells())} cells")
    print(f"   1 worker        {dask[1]['wall']:8.1f} s")
    print(f"   2 workers       {dask[2]['wall']:8.1f} s   speed-up {speedup:.2f}, "
          f"efficiency {speedup / 2:.2f}")
    print(f"   busy (2)        {dask[2]['inside'] / (dask[2]['wall'] * 2):8.1%};  Dask / local "
          f"pool wall: {dask[2]['wall'] / local['wall']:.2f}")
    print(f"\n3. overhead per cell ({args.tiny} cells of one 100-action episode)")
    print(f"   local pool      {_overhead(local_tiny) * 1e3:8.2f} ms")
    print(f"   Dask, 2 workers {_overhead(dask['tiny']) * 1e3:8.2f} ms "
          f"({_overhead(dask['tiny']) / max(_overhead(local_tiny), 1e-9):.1f} × the local pool)")
    print(f"   Dask's own      {dask['null'] * 1e3:8.2f} ms (worker-time per task that only "
          "returns its argument)")
    print(f"\n{load()}")


def _identity(x):
    return x


def null_tasks(client, n: int) -> float:
    """Worker-time per Dask task that does nothing, on 2 workers."""
    from distributed import as_completed

    start = time.perf_counter()
    futures = [client.submit(_identity, i, pure=False) for i in range(n)]
    for _ in as_completed(futures, with_results=True):
        pass
    return (time.perf_counter() - start) * 2 / n


def _overhead(m: dict) -> float:
    return (m["wall"] * m["workers"] - m["inside"]) / m["cells"]


if __name__ == "__main__":
    main()
