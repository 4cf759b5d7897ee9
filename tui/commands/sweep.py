"""``hfdlab sweep``: a grid or a preset of protocols, on this machine or a Dask
cluster, stored cell by cell so that an interrupted sweep resumes. This module reads
the flags and prints; what is left to run and running it into the store are
:mod:`hfdlab.core.sweep_plan`'s."""

from __future__ import annotations

import argparse
import contextlib

from hfdlab.core.params import ALGORITHMS, ENGINES, Experiment

from . import UsageError, add_map, console, err_console
from .options import coverage_target, scheduler_address

DEFAULT_STORE = "sweep"


def add(commands) -> None:
    from hfdlab.core.sweep import GRID_KEYS, PRESETS

    exp = Experiment()
    sweep = commands.add_parser(
        "sweep", help="many protocols: a grid of parameters or a preset, resumable",
        description="Run the protocol at every point of a grid (or of a preset), crossed "
        "with demonstration sets, on a local pool of processes or a Dask cluster. Each "
        "finished cell is stored at once in --store; --resume completes an interrupted "
        "sweep; --report prints what a store holds. Grid keys: " + ", ".join(GRID_KEYS)
        + ". Presets: " + "; ".join(f"{p.name}: {p.description}" for p in PRESETS.values()),
    )  # fmt: skip
    what = sweep.add_mutually_exclusive_group()
    what.add_argument("--grid", nargs="+", metavar="KEY=V1,V2",
                      help="the grid, e.g. --grid tau=0.25,0.5,0.75 eta=5,10,20")
    what.add_argument("--preset", choices=list(PRESETS), help="a named sweep")
    what.add_argument("--report", metavar="DIR", help="print the results a store holds")
    add_map(sweep)
    sweep.add_argument("--store", metavar="DIR", default=None,
                       help=f"the result store, a folder (default ./{DEFAULT_STORE})")
    sweep.add_argument("--resume", action="store_true",
                       help="complete the sweep in --store (its own definition, if no "
                       "--grid or --preset is given)")
    sweep.add_argument("--scheduler", metavar="tcp://HOST:PORT", type=scheduler_address,
                       help="run on the Dask cluster of this scheduler (default: a local "
                       "pool of processes)")
    sweep.add_argument("--workers", type=int, help="processes of the local pool (default: "
                       "one per core)")
    sweep.add_argument("--algorithms", default=None,
                       help=f"comma-separated, from {', '.join(ALGORITHMS)} (default: all)")
    sweep.add_argument("--episodes", type=int, default=None, help=f"default {exp.episodes}")
    sweep.add_argument("--sessions", type=int, default=None, help=f"default {exp.sessions}")
    sweep.add_argument("--demos", type=int, default=None,
                       help=f"teacher demonstrations per set (default {exp.demos})")
    sweep.add_argument("--demo-sets", type=int, default=None,
                       help="demonstration sets crossed with every point (default 1, or "
                       "the preset's)")
    sweep.add_argument("--target-coverage", type=coverage_target, default=False,
                       metavar="SHARE", help="choose the teacher sets whose coverage lies "
                       "within SHARE ± 2 %% at the protocol's parameters, as hfdlab train "
                       "does, or 'any' for every set in order (default 0.64, or the "
                       "preset's)")
    sweep.add_argument("--seed", type=int, default=None, help=f"default {exp.seed}")
    sweep.add_argument("--engine", choices=ENGINES, default=None)
    sweep.add_argument("--no-plots", action="store_true", help="print the table only")
    sweep.add_argument("--quiet", action="store_true", help="no progress bar")
    sweep.set_defaults(run=run)


def _sweep_from(args: argparse.Namespace):
    """The sweep the flags ask for, checked; None for `--resume` with neither a grid
    nor a preset (the store's own)."""
    from dataclasses import replace

    from hfdlab.core.sweep import PRESETS, Sweep, SweepError, parse_grid
    from hfdlab.sim.maps import load_map

    protocol = ("algorithms", "episodes", "sessions", "demos", "demo_sets", "seed", "engine")
    if args.grid is None and args.preset is None:
        if not args.resume:
            raise UsageError("hfdlab sweep: give --grid KEY=V1,V2 ..., --preset NAME, "
                             "--resume or --report DIR")  # fmt: skip
        given = [f"--{k.replace('_', '-')}" for k in protocol if getattr(args, k) is not None]
        if args.target_coverage is not False:
            given.append("--target-coverage")
        if given or args.map is not None:
            raise UsageError(f"hfdlab sweep: {(given or ['--map'])[0]} needs --grid or "
                             "--preset (--resume alone runs the store's own sweep)")
        return None
    try:
        if args.grid is not None:
            designs, demo_sets, name = (parse_grid(args.grid),), 1, "grid"
            target = Experiment().target_coverage
        else:
            preset = PRESETS[args.preset]
            designs, demo_sets, name = preset.designs, preset.demo_sets, preset.name
            target = preset.target_coverage
    except SweepError as exc:
        raise UsageError(f"hfdlab sweep: --grid: {exc}") from None
    if args.target_coverage is not False:
        target = args.target_coverage
    exp = Experiment(target_coverage=target)
    if args.algorithms is not None:
        exp = replace(exp, algorithms=tuple(a.strip() for a in args.algorithms.split(",")
                                            if a.strip()))  # fmt: skip
    for key in ("episodes", "sessions", "demos", "seed", "engine"):
        if getattr(args, key) is not None:
            exp = replace(exp, **{key: getattr(args, key)})
    if args.demo_sets is not None:
        demo_sets = args.demo_sets
    sweep = Sweep(designs, exp, demo_sets, load_map(args.map), name)
    try:
        sweep.check()
    except SweepError as exc:
        raise UsageError(f"hfdlab sweep: {exc}") from None
    return sweep


def run(args: argparse.Namespace) -> int:
    from hfdlab.core.sweep import SweepError
    from hfdlab.core.sweep_store import Store

    if args.report is not None:
        if args.resume or args.store or args.scheduler:
            raise UsageError("hfdlab sweep: --report DIR only reads a store")
        try:
            store = Store.read(args.report)
        except SweepError as exc:
            raise UsageError(f"hfdlab sweep --report: {exc}") from None
        _print_report(store, args, "hfdlab sweep --report")
        return 0
    if args.workers is not None and (args.scheduler or not 1 <= args.workers <= 1024):
        raise UsageError("hfdlab sweep: --workers N is for the local pool, 1 to 1,024")
    sweep = _sweep_from(args)
    try:
        store = Store.open(args.store or DEFAULT_STORE, sweep, args.resume)
    except SweepError as exc:
        raise UsageError(f"hfdlab sweep: --store {exc}") from None
    executor = _executor(args)
    with executor, store:
        return _run(store, executor, args)


def _executor(args: argparse.Namespace):
    from hfdlab.core.executors import DaskCluster, LocalPool
    from hfdlab.core.sweep import SweepError

    if args.scheduler is None:
        return LocalPool(args.workers)
    try:
        return DaskCluster(args.scheduler)
    except SweepError as exc:
        raise UsageError(f"hfdlab sweep: {exc}") from None


def _run(store, executor, args: argparse.Namespace) -> int:
    import time

    from rich.text import Text

    from hfdlab.core.sweep import SweepError
    from hfdlab.core.sweep_plan import plan_store, run_plan

    from ..prefetch import prefetch
    from ..sweep_view import describe_cells, progress_bar

    sweep = store.sweep
    try:
        store.prepare()  # the lock: one sweep writes a store at a time
        plan = plan_store(store)
    except SweepError as exc:
        raise UsageError(f"hfdlab sweep: --store {exc}") from None
    partly = f" ({plan.partly} of them partly stored)" if plan.partly else ""
    console.print(Text(f"{sweep.name}: {describe_cells(sweep)}; {len(plan.stored)} stored, "
                       f"{len(plan.todo)} to run{partly} on {executor.describe()} → "
                       f"{store.folder}"))  # fmt: skip
    ran = 0
    try:
        if plan.todo:
            with console.status("starting the workers (each loads the compiled engine) ..."):
                executor.warm_up(sweep.map)
            prefetch("hfdlab.core.stats")  # for the summary, while the workers run
        start = time.perf_counter()
        with contextlib.nullcontext() if args.quiet else progress_bar(console) as bar:
            task = None if bar is None else bar.add_task("sweep", total=plan.cells,
                                                         completed=len(plan.stored))
            for _ in run_plan(store, executor, plan):
                ran += 1
                if bar is not None:
                    bar.advance(task)
    except KeyboardInterrupt:
        err_console.print(Text(f"interrupted: {len(plan.stored) + ran} of {plan.cells} "
                               f"cells stored; hfdlab sweep --resume --store {store.folder} "
                               "completes the sweep"))  # fmt: skip
        return 130
    except SweepError as exc:
        raise UsageError(f"hfdlab sweep: {exc}") from None
    elapsed = time.perf_counter() - start
    if plan.todo:
        console.print(Text(f"{ran} cells in {elapsed:.1f} s "
                           f"({ran / elapsed * 60:,.0f} cells/min)"))  # fmt: skip
    _print_report(store, args, "hfdlab sweep")
    return 0


def _print_report(store, args: argparse.Namespace, who: str) -> None:
    from hfdlab.core.sweep import SweepError
    from hfdlab.core.sweep_report import PointRecords, report, sensitivity

    from ..sweep_view import print_report

    reader = PointRecords(store)
    try:  # each cell is read (and checked) as the report needs it
        found, changes = report(store, reader), sensitivity(store, reader)
    except SweepError as exc:
        raise UsageError(f"{who}: {exc}") from None
    print_report(console, found, plots=not args.no_plots, sensitivity=changes)
