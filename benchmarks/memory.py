"""Does the app's memory plateau (issue 10: "memory grows about 0.8 MB per training run
and 2.5 MB per ctrl+o/Esc cycle with no plateau")? In process (App.run_test, 120 × 40):

- RUNS training runs on the training screen (F5, 3 algorithms × 2 sessions × 20
  episodes, each to its end), back to the lab and in again between runs;
- CYCLES ctrl+o / Esc cycles: a saved session (2 sessions × 3 episodes) opened in
  replay mode, its results shown (v), and closed again (Esc to its tracks, Esc to
  the lab).

After each run or cycle, a full garbage collection, then the resident set size and
the count of screens, widgets and their styles caches alive and of objects of
hfdlab's classes (tests/test_memory.py's `alive`). With --trim, also the resident
set after glibc's malloc_trim: memory that Python has freed but the allocator still
holds (fragmentation, not a leak); the trim changes what follows, so the plain RSS
is then not comparable with a run without it.
It prints the growth per run (cycle) over the first half and over the second half:
a plateau is a second half near zero, a leak the same slope in both. With --trace,
also the Python allocations that grew most over the second half (tracemalloc).

    .venv/bin/python benchmarks/memory.py [--runs 20] [--cycles 40] [--trim] [--series] [--trace]
"""

from __future__ import annotations

import argparse
import asyncio
import ctypes
import ctypes.util
import gc
import os
import sys
import tempfile
import tracemalloc
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

PAGE = os.sysconf("SC_PAGE_SIZE")


def rss_mb() -> float:
    gc.collect()
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * PAGE / 1e6


def _malloc_trim():
    """glibc's malloc_trim (gives the free memory of malloc's arenas back), or None."""
    name = ctypes.util.find_library("c")
    libc = ctypes.CDLL(name) if name else None
    return getattr(libc, "malloc_trim", None)


MALLOC_TRIM = _malloc_trim()


def sample(trim: bool) -> dict[str, float]:
    """The figures after a run or a cycle (see the module's docstring)."""
    from tests.test_memory import alive

    figures = {"RSS MB": rss_mb()}
    if trim and MALLOC_TRIM is not None:
        MALLOC_TRIM(0)
        figures["RSS after malloc_trim MB"] = rss_mb()
    counts = alive()  # after the RSS: its list of every object is memory too
    ours = sum(n for name, n in counts.items() if name.startswith("hfdlab."))
    figures["widgets and styles caches"] = sum(counts.values()) - ours
    figures["objects of hfdlab classes"] = ours
    return figures


def slope(values: list[float]) -> tuple[float, float]:
    """MB per step over the first half and over the second half."""
    half = len(values) // 2
    first = (values[half] - values[0]) / max(half, 1)
    second = (values[-1] - values[half]) / max(len(values) - 1 - half, 1)
    return first, second


async def measure(runs: int, cycles: int, trace: bool, trim: bool, series: bool) -> None:
    from hfdlab.sim.lab import Lab
    from hfdlab.tui.app import HfdLabApp
    from hfdlab.tui.cli import main
    from tests.test_app import settle, start_pose
    from tests.test_replay import answer, replaying
    from tests.test_training import open_training, trained, type_value

    folder = Path(tempfile.mkdtemp(prefix="hfdlab-memory-"))
    session = folder / "small.hfd"
    assert main(["train", "--episodes", "3", "--sessions", "2", "--quiet", "--no-plots",
                 "--max-steps", "20000", "--save", str(session)]) == 0  # fmt: skip
    lab = Lab.load()
    app = HfdLabApp(lab=lab, start=start_pose(lab), seed=3, speed=32.0)
    async with app.run_test(size=(120, 40)) as pilot:
        screen = await open_training(pilot)
        await type_value(pilot, "episodes", "20")
        await type_value(pilot, "sessions", "2")
        after_runs = [sample(trim)]
        snapshots = {}
        for n in range(runs):
            await pilot.press("f5")
            await trained(pilot, screen)
            await pilot.press("escape")
            await settle(pilot)
            await pilot.press("T")
            await trained(pilot, screen)
            after_runs.append(sample(trim))
            if trace and n == runs // 2:
                snapshots["runs"] = tracemalloc.take_snapshot()
        if trace:
            snapshots["runs-end"] = tracemalloc.take_snapshot()
        await pilot.press("escape")
        await settle(pilot)
        after_cycles = [sample(trim)]
        for n in range(cycles):
            await pilot.press("ctrl+o")
            await answer(pilot, str(session))
            replay = await replaying(pilot)
            await pilot.press("v")
            for _ in range(100):
                await pilot.pause(0.01)
                if replay._view_wanted != "replay-pane" and app.settled:
                    break
            await pilot.press("escape", "escape")
            await settle(pilot)
            after_cycles.append(sample(trim))
            if trace and n == cycles // 2:
                snapshots["cycles"] = tracemalloc.take_snapshot()
        if trace:
            snapshots["cycles-end"] = tracemalloc.take_snapshot()

    for what, samples in (("training run", after_runs), ("ctrl+o/Esc cycle", after_cycles)):
        print(f"{len(samples) - 1} times a {what}: before -> after, and per {what} over the "
              f"first half and the second half")  # fmt: skip
        for name in samples[0]:
            values = [s[name] for s in samples]
            first, second = slope(values)
            if series:
                print("   ", " ".join(f"{v:.1f}" for v in values))
            print(f"  {name:<26} {values[0]:9.1f} -> {values[-1]:9.1f}   first half "
                  f"{first:+8.3f}   second half {second:+8.3f}")  # fmt: skip
    if trace:
        for what in ("runs", "cycles"):
            print(f"\nPython allocations grown most over the second half of the {what}:")
            diff = snapshots[f"{what}-end"].compare_to(snapshots[what], "lineno")
            for stat in diff[:12]:
                print(f"  {stat}")


def cli() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--runs", type=int, default=20)
    parser.add_argument("--cycles", type=int, default=40)
    parser.add_argument("--trace", action="store_true")
    parser.add_argument("--trim", action="store_true", help="also the RSS after malloc_trim")
    parser.add_argument("--series", action="store_true", help="every value, not only slopes")
    args = parser.parse_args()
    if args.trace:
        tracemalloc.start(5)
    asyncio.run(measure(args.runs, args.cycles, args.trace, args.trim, args.series))


if __name__ == "__main__":
    cli()
