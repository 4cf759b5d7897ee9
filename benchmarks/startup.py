"""`hfdlab train --quiet --no-plots` (the paper's full protocol) from a cold process:
this tree against another commit, measured in one run, turn about.

    .venv/bin/python benchmarks/startup.py [--before REF] [--runs 7] [--command train]
        [--reproduce "reproduce --demo-sets 2 ..."] [--no-cold]

This tree is first brought where ``make run`` leaves it (``python -m hfdlab.core.warm``:
the compiled engine and hfdlab's own bytecode).

REF (default ``main``) is exported with ``git archive`` into a temporary folder and
imported from there in place of the installed tree; both run in this venv, through
the same ``python -c``. Each tree runs once first to fill its numba cache, then they
alternate `--runs` times. Prints the median and least wall time of each and the CPU
time (user + system: on a machine shared with other work the wall time says more
about the others than about us), the ratios,
and where the time of this tree's start goes (``-X importtime``: UI libraries and
the heaviest imports).

Beside them, what any run of the protocol pays before its own code, each step in a
fresh process that also does the steps before it (so each figure is net of them): the
interpreter; numpy and rich; numba's first call of a cached function (it loads numba's
typing registries, and through them scipy.linalg); scipy.stats, for the tests. And the
protocol's sessions in a warm process (their wall on this machine's cores, nothing
imported). Their sum is what the protocol costs here when nothing overlaps; this tree
imports its statistics while the sessions run. Each stage is printed for both trees,
with its share of that tree's median wall.

Then, unless ``--no-cold``: each tree's first `train` and first lab on a cold numba
cache (an empty ``NUMBA_CACHE_DIR``: everything compiles; the lab is what the app's
lab worker does before the lab is ready), and `reproduce` (``--reproduce``, a short
one by default) on the warm cache, side by side.
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
ROOMS = ("sim", "core", "saves", "tui")
MAIN = "import sys; from hfdlab.tui.cli import main; sys.exit(main(sys.argv[1:]))"
UI = ("textual", "textual_plotext", "plotext")


def export(ref: str, folder: Path) -> Path:
    """The rooms of `ref` as a package ``hfdlab`` under `folder`; its import path."""
    src = folder / "src"
    src.mkdir()
    archive = subprocess.run(["git", "-C", str(ROOT), "archive", ref, *ROOMS],
                             capture_output=True, check=True).stdout  # fmt: skip
    subprocess.run(["tar", "-x", "-C", str(src)], input=archive, check=True)
    pkg = folder / "path" / "hfdlab"
    pkg.mkdir(parents=True)
    for room in ROOMS:
        (pkg / room).symlink_to(src / room, target_is_directory=True)
    return folder / "path"


def environment(path: Path | None, cache: str | None = None) -> dict[str, str]:
    env = dict(os.environ)
    if path is not None:
        env["PYTHONPATH"] = str(path)
    if cache is not None:
        env["NUMBA_CACHE_DIR"] = cache
    return env


def timed(argv: list[str], path: Path | None, cache: str | None = None,
          code: str = MAIN) -> tuple[float, float]:  # fmt: skip
    """Wall and CPU (user + system) seconds of one run."""
    env = environment(path, cache)
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    subprocess.run([sys.executable, "-c", code, *argv], env=env, check=True,
                   stdout=subprocess.DEVNULL)  # fmt: skip
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def imports(argv: list[str]) -> tuple[list[str], list[tuple[float, str]]]:
    """UI libraries imported, and the top-level imports by cumulative time."""
    err = subprocess.run([sys.executable, "-X", "importtime", "-c", MAIN, *argv],
                         capture_output=True, text=True, check=True).stderr  # fmt: skip
    ui, top = set(), []
    for line in err.splitlines():
        if not line.startswith("import time:") or "|" not in line:
            continue
        _, cumulative, name = line.split("|")
        module = name.strip()
        if module.split(".")[0] in UI:
            ui.add(module.split(".")[0])
        depth = (len(name) - len(name.lstrip())) // 2
        if depth == 0 and cumulative.strip().isdigit():
            top.append((int(cumulative) / 1e6, module))
    return sorted(ui), sorted(top, reverse=True)[:8]


FLOOR = {
    "the interpreter": "pass",
    "numpy and rich": "import numpy, rich.console",
    "numba's first cached call": "from hfdlab.sim.lab import Lab; Lab.load()",
    "the statistics (core.stats)": "import hfdlab.core.stats",
}
# What the app's lab worker does before the lab is ready (tui/app.py, _prepare_lab).
LAB = """
from hfdlab.sim import engine
from hfdlab.sim.lab import Lab
from hfdlab.sim.physics import PhysicsEngine
from hfdlab.sim.rng import seed_state
lab = Lab.load()
x, y, k = engine.random_start(lab.world, seed_state(0))
engine.step(lab.world, x, y, k, 0)
engine.state_index(lab.world, x, y, k)
PhysicsEngine(lab)
"""
REPRODUCE = "reproduce --demo-sets 2 --choice-sets 0 --study-sets 0 --quiet"
SESSIONS = """
import time
from hfdlab.core.experiment import run_experiment
from hfdlab.core.params import Experiment
from hfdlab.sim.lab import Lab
lab, exp = Lab.load(), Experiment()
run_experiment(lab, exp)
start = time.perf_counter()
run_experiment(lab, exp)
print(time.perf_counter() - start)
"""


def floor(runs: int, paths: dict[str, Path | None]) -> dict[str, dict[str, float]]:
    """For each tree: median wall seconds of each step of :data:`FLOOR`, net of the steps
    before it, and of the protocol's sessions in a warm process (trees in turns)."""
    ts: dict[str, dict[str, list[float]]] = {tree: {} for tree in paths}
    for _ in range(runs):
        for tree, path in paths.items():
            steps = []
            for name, step in FLOOR.items():
                steps.append(step)
                start = time.perf_counter()
                subprocess.run([sys.executable, "-c", "; ".join(steps)], check=True,
                               env=environment(path))  # fmt: skip
                ts[tree].setdefault(name, []).append(time.perf_counter() - start)
    walls: dict[str, dict[str, float]] = {}
    for tree, path in paths.items():
        walls[tree], before = {}, 0.0
        for name in FLOOR:
            walls[tree][name] = statistics.median(ts[tree][name]) - before
            before += walls[tree][name]
        walls[tree]["the sessions, warm"] = statistics.median(
            float(subprocess.run([sys.executable, "-c", SESSIONS], capture_output=True,
                                 text=True, check=True, env=environment(path)).stdout)
            for _ in range(max(1, runs // 2)))  # fmt: skip
    return walls


def knows(path: Path | None, command: str, flag: str) -> bool:
    """Whether the tree's `hfdlab COMMAND` has `flag` (its --help says so)."""
    out = subprocess.run([sys.executable, "-c", MAIN, command, "--help"], capture_output=True,
                         text=True, env=environment(path))  # fmt: skip
    return flag in out.stdout


def cold(paths: dict[str, Path | None], argv: list[str], tmp: Path) -> dict[str, tuple]:
    """Each tree's first `argv` and then its first lab on an empty numba cache (wall s)."""
    out = {}
    for tree, path in paths.items():
        cache = tmp / f"cold-{tree}"
        cache.mkdir()
        first = timed(argv, path, str(cache))[0]
        lab = timed([], path, str(cache), LAB)[0]
        out[tree] = (first, lab)
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--before", default="main", help="the commit to compare with")
    parser.add_argument("--runs", type=int, default=7)
    parser.add_argument("--command", default="train --quiet --no-plots",
                        help="the hfdlab command line to time")
    parser.add_argument("--reproduce", default=REPRODUCE,
                        help=f"the reproduce command line to time (default: {REPRODUCE}; "
                        "--second-seed-sets 0 is added for a tree that has that flag)")
    parser.add_argument("--no-cold", action="store_true",
                        help="skip the first runs on a cold numba cache (a minute or more)")
    args = parser.parse_args()
    argv = args.command.split()
    print(f"hfdlab {args.command}: this tree against {args.before}; load average "
          + " ".join(f"{x:.1f}" for x in os.getloadavg()))
    subprocess.run([sys.executable, "-m", "hfdlab.core.warm"], check=True)  # as make run
    with tempfile.TemporaryDirectory(prefix="hfdlab-startup-") as tmp:
        before = export(args.before, Path(tmp))
        for path in (before, None):  # fill each tree's numba cache
            timed(argv, path)
        times: dict[str, list[tuple[float, float]]] = {"before": [], "after": []}
        for _ in range(args.runs):
            times["before"].append(timed(argv, before))
            times["after"].append(timed(argv, None))
        paths = {args.before: before, "this tree": None}
        parts = floor(args.runs, paths)
        first = {} if args.no_cold else cold(paths, argv, Path(tmp))
        reproduce_runs: dict[str, tuple[str, float]] = {}
        for tree, path in paths.items():
            line = args.reproduce.split()
            if knows(path, "reproduce", "--second-seed-sets"):
                line += ["--second-seed-sets", "0"]
            reproduce_runs[tree] = (" ".join(line), timed(line, path)[0])
    for name, ts in times.items():
        label = args.before if name == "before" else "this tree"
        walls, cpus = [w for w, _ in ts], [c for _, c in ts]
        print(f"  {label:12s} wall median {statistics.median(walls):6.2f} s, least "
              f"{min(walls):6.2f} s;  CPU median {statistics.median(cpus):6.2f} s")
    for k, what in ((0, "wall"), (1, "CPU")):
        ratio = (statistics.median(t[k] for t in times["after"])
                 / statistics.median(t[k] for t in times["before"]))  # fmt: skip
        print(f"  ratio        {ratio:6.2f} (this tree / {args.before}, median {what})")
    ui, top = imports(argv)
    print(f"  UI libraries imported by this tree: {', '.join(ui) or 'none'}")
    print("  heaviest top-level imports of this tree (cumulative):")
    for seconds, module in top:
        print(f"    {seconds * 1e3:7.0f} ms  {module}")
    medians = {args.before: statistics.median(w for w, _ in times["before"]),
               "this tree": statistics.median(w for w, _ in times["after"])}
    print("  what the protocol pays (median wall, each step net of those before it; "
          "share: of that tree's median train wall):")
    print(f"    {'':28s}  {args.before:>16s}  {'this tree':>16s}")
    for name in parts["this tree"]:
        cells = "  ".join(f"{parts[t][name]:6.2f} s {parts[t][name] / medians[t]:5.0%}  "
                          for t in paths)  # fmt: skip
        print(f"    {name:28s}  {cells}")
    sums = {t: sum(parts[t].values()) for t in paths}
    print(f"    {'in all, one after another':28s}  "
          + "  ".join(f"{sums[t]:6.2f} s {sums[t] / medians[t]:5.0%}  " for t in paths))
    print("    (in all under 100 %: the tree spends the rest outside these stages; over: "
          "it overlaps them)")
    if first:
        print("  on a cold numba cache (wall, once each):")
        for k, what in ((0, f"first {args.command}"), (1, "first lab, after it")):
            cells = "  ".join(f"{first[t][k]:6.1f} s" for t in paths)
            print(f"    {what:36s} {args.before}, this tree: {cells}")
    print("  reproduce, warm cache (wall, once each):")
    for tree, (line, seconds) in reproduce_runs.items():
        print(f"    {tree:12s} {seconds:6.1f} s  hfdlab {line}")
    ratio = reproduce_runs["this tree"][1] / reproduce_runs[args.before][1]
    print(f"    ratio        {ratio:6.2f} (this tree / {args.before})")
    print("load average " + " ".join(f"{x:.1f}" for x in os.getloadavg()))


if __name__ == "__main__":
    main()
