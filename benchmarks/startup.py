"""`hfdlab train --quiet --no-plots` (the paper's full protocol) from a cold process:
this tree against another commit, measured in one run, turn about.

    .venv/bin/python benchmarks/startup.py [--before REF] [--runs 7] [--command train]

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
imports scipy.stats while the sessions run.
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


def timed(argv: list[str], path: Path | None) -> tuple[float, float]:
    """Wall and CPU (user + system) seconds of one run."""
    env = dict(os.environ)
    if path is not None:
        env["PYTHONPATH"] = str(path)
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    subprocess.run([sys.executable, "-c", MAIN, *argv], env=env, check=True,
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
    "scipy.stats": "from scipy import stats",
}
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


def floor(runs: int) -> dict[str, float]:
    """Median wall seconds of each step of :data:`FLOOR`, net of the steps before it, and
    of the protocol's sessions in a warm process."""
    walls, steps, before = {}, [], 0.0
    for name, step in FLOOR.items():
        steps.append(step)
        code = "; ".join(steps)
        ts = []
        for _ in range(runs):
            start = time.perf_counter()
            subprocess.run([sys.executable, "-c", code], check=True)
            ts.append(time.perf_counter() - start)
        walls[name] = statistics.median(ts) - before
        before += walls[name]
    walls["the sessions, warm"] = statistics.median(
        float(subprocess.run([sys.executable, "-c", SESSIONS], capture_output=True, text=True,
                             check=True).stdout)
        for _ in range(max(1, runs // 2)))  # fmt: skip
    return walls


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--before", default="main", help="the commit to compare with")
    parser.add_argument("--runs", type=int, default=7)
    parser.add_argument("--command", default="train --quiet --no-plots",
                        help="the hfdlab command line to time")
    args = parser.parse_args()
    argv = args.command.split()
    print(f"hfdlab {args.command}: this tree against {args.before}; load average "
          + " ".join(f"{x:.1f}" for x in os.getloadavg()))
    with tempfile.TemporaryDirectory(prefix="hfdlab-startup-") as tmp:
        before = export(args.before, Path(tmp))
        for path in (before, None):  # fill each tree's numba cache
            timed(argv, path)
        times: dict[str, list[tuple[float, float]]] = {"before": [], "after": []}
        for _ in range(args.runs):
            times["before"].append(timed(argv, before))
            times["after"].append(timed(argv, None))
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
    parts = floor(args.runs)
    print("  what the protocol pays (median wall, each step net of those before it):")
    for name, seconds in parts.items():
        print(f"    {seconds:6.2f} s  {name}")
    least = sum(parts.values())
    after = statistics.median(w for w, _ in times["after"])
    print(f"    {least:6.2f} s  in all, one after another; this tree takes "
          f"{after / least:.2f}× that")
    print("load average " + " ".join(f"{x:.1f}" for x in os.getloadavg()))


if __name__ == "__main__":
    main()
