"""A class in the browser (`hfdlab serve --class`): how fast its tabs start and what each
holds, with the pool of tabs and the fresh-process way, and the throughput of its
training queue beside the same sets trained in-process; each pair in the same run.

Run: .venv/bin/python benchmarks/class.py [--tabs 30] [--within 30] [--sets 4]
     [--protocol 3x30] [--workers N] [--only tabs|queue]

Tabs (issue 23's benchmark):

1. A class server (`hfdlab serve --class`, --max-tabs above --tabs, one training worker
   that waits idle) is started twice: with the pool of tabs (tui/forkserver.py, the
   default), and with HFDLAB_TAB_POOL=0, an internal switch that only this benchmark
   uses, under which every tab starts as a fresh process (`python -m
   hfdlab.tui.class_tab`), as every tab did before the pool.
2. --tabs students join (the form's POST); headless Chromium (Debian's, through
   Playwright, 127.0.0.1 only) opens each one's lab page in its own browser context,
   evenly spread over --within seconds. One tab is opened and closed first, not
   counted (the pool is up, the disk's cache warm, for both ways alike).
3. Per tab: the time from its page's load event to "lab ready" in its terminal (the
   text rebuilt from the websocket's bytes, checked as each frame arrives); then, all
   open and ready, the unique memory (USS, psutil) of each tab's process and of the
   pool's process. Median and worst of each, and the pool's ratio to the fresh way.
   A class server is used, not `hfdlab serve` alone, because one address opens at
   most 4 tabs and then one per 5 s there (a class shares a school's address).

The machine may be shared: the load average is printed; the ratio beside the fresh
way, measured in the same run, is the figure that counts.

The training queue:

1. In-process: each of --sets teacher sets (3 demonstrations each) is trained with
   run_experiment (the class's protocol, one thread), one after another.
2. The queue: a class store gets the same sets handed in by as many students, and
   --workers worker processes (saves/class_training.py, as the server starts them,
   this process standing in for the server) train them. "cold": from the workers'
   start (imports and numba's cache included) until the last set's results are
   stored; "warm": the same sets handed in again to the pool that is up.
Prints sets per minute of both and their ratio.
"""

from __future__ import annotations

import argparse
import http.client
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from urllib.parse import urlsplit

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
READY = "lab ready"
BOUND = 300.0  # seconds all tabs of one way may take to be ready before the run fails


def _until_done(store, total: int, started: float) -> float:
    while store.counts()["done"] + store.counts()["failed"] < total:
        time.sleep(0.05)
    return time.perf_counter() - started


def queue(args) -> None:
    """The training queue against the same sets trained in-process."""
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


def _join(base: str, code_path: str, name: str) -> tuple[str, str]:
    """A student joins as the form does: the cookie (name, value) their browser keeps."""
    connection = http.client.HTTPConnection("127.0.0.1", urlsplit(base).port, timeout=30)
    try:
        form = {"Origin": base, "Content-Type": "application/x-www-form-urlencoded"}
        connection.request("POST", code_path + "join", body=f"name={name}", headers=form)
        response = connection.getresponse()
        response.read()
        assert response.status == 303, response.status
        cookie = response.getheader("Set-Cookie").split(";")[0]
    finally:
        connection.close()
    name, value = cookie.split("=", 1)
    return name, value


def _class_tabs(served) -> dict[int, object]:
    """The server's tab processes (psutil) by pid, and the pool's under key 0."""
    import psutil

    found = {}
    for child in psutil.Process(served.process.pid).children(recursive=True):
        try:
            words = " ".join(child.cmdline())
        except psutil.Error:
            continue
        if "hfdlab.tui.class_tab" in words:
            found[child.pid] = child
        elif "hfdlab.tui.forkserver" in words:
            found[0] = child
    return found


def one_way(pool: bool, tabs: int, within: float) -> dict[str, object]:
    """Open `tabs` student tabs over `within` seconds against a class server (with the
    pool of tabs, or fresh processes): seconds from load to ready, USS per tab."""
    from playwright.sync_api import sync_playwright

    from tests.browser import CHROMIUM, CHROMIUM_FLAGS, PageTerminal
    from tests.test_class_serve import ClassServed

    class Timed(PageTerminal):
        """A page's terminal that notes when its lab is ready, as the frame arrives."""

        def __init__(self, page):
            super().__init__(page)
            self.loaded = self.ready = None
            page.on("load", self._load)

        def _load(self, *_):
            self.loaded = time.perf_counter()

        def _received(self, payload) -> None:
            super()._received(payload)
            if self.ready is None and READY in self.text():
                self.ready = time.perf_counter()

    load = os.getloadavg()[0]
    saved = os.environ.get("HFDLAB_TAB_POOL")
    os.environ["HFDLAB_TAB_POOL"] = "1" if pool else "0"
    with tempfile.TemporaryDirectory(prefix="hfdlab-bench-class-") as folder:
        try:
            served = ClassServed(Path(folder), "--class-workers", "1",
                                 "--max-tabs", str(tabs + 2))  # fmt: skip
        finally:
            os.environ.pop("HFDLAB_TAB_POOL")
            if saved is not None:
                os.environ["HFDLAB_TAB_POOL"] = saved
        code_path = urlsplit(served.students).path
        try:
            with sync_playwright() as playwright:
                browser = playwright.chromium.launch(
                    executable_path=str(CHROMIUM), headless=True, args=CHROMIUM_FLAGS)
                try:

                    def open_tab(n: int) -> Timed:
                        name, value = _join(served.base, code_path, f"student {n}")
                        context = browser.new_context(viewport={"width": 1280, "height": 720})
                        context.add_cookies([{"name": name, "value": value,
                                              "url": served.base}])  # fmt: skip
                        page = context.new_page()
                        terminal = Timed(page)
                        page.goto(served.students, wait_until="commit")
                        return terminal

                    first = open_tab(0)  # not counted: the pool is up, the cache warm
                    _until(first.page, lambda: first.ready is not None, "the first tab")
                    first.page.context.close()
                    end = time.perf_counter() + BOUND
                    while set(_class_tabs(served)) - {0}:
                        assert time.perf_counter() < end, "the first tab did not end"
                        time.sleep(0.1)
                    terminals = [open_tab(1)]
                    started = time.perf_counter()
                    for n in range(2, tabs + 1):
                        wait = started + (n - 1) * within / tabs - time.perf_counter()
                        if wait > 0:
                            terminals[0].page.wait_for_timeout(wait * 1000)
                        terminals.append(open_tab(n))
                    _until(terminals[0].page,
                           lambda: all(t.ready is not None for t in terminals), "every tab")
                    processes = _class_tabs(served)
                    pool_process = processes.pop(0, None)
                    uss = [p.memory_full_info().uss for p in processes.values()]
                    pool_uss = None if pool_process is None else \
                        pool_process.memory_full_info().uss  # fmt: skip
                finally:
                    browser.close()
        finally:
            served.stop()
    return {"ready": [t.ready - t.loaded for t in terminals], "uss": uss, "pool": pool_uss,
            "opened in": terminals[-1].loaded - terminals[0].loaded, "load": load}  # fmt: skip


def _until(page, condition, what: str) -> None:
    """Wait for `condition`, letting Playwright deliver the page's events meanwhile."""
    end = time.perf_counter() + BOUND
    while not condition():
        if time.perf_counter() > end:
            raise RuntimeError(f"{what}: not within {BOUND:.0f} s")
        page.wait_for_timeout(20)


def tabs(args) -> None:
    """Issue 23's tabs: the pool against fresh processes, in this run."""
    results = {way: one_way(way == "pool", args.tabs, args.within) for way in ("pool", "fresh")}
    mib = 2**20
    print(f"{args.tabs} student tabs of `hfdlab serve --class` opened over {args.within:.0f} s "
          f"in headless Chromium, each way")
    for way, r in results.items():
        ready, uss = r["ready"], r["uss"]
        pool = "" if r["pool"] is None else f"; the pool's own process {r['pool'] / mib:.0f} MiB"
        print(f"{way:>5}: page load to lab ready  median {statistics.median(ready):5.2f} s  "
              f"worst {max(ready):5.2f} s;  unique memory per tab  median "
              f"{statistics.median(uss) / mib:4.0f} MiB  worst {max(uss) / mib:4.0f} MiB{pool}  "
              f"(opened in {r['opened in']:.1f} s; load average {r['load']:.2f} before)")
    pool, fresh = results["pool"], results["fresh"]
    median = statistics.median
    print(f"pool ÷ fresh: median ready ×{median(pool['ready']) / median(fresh['ready']):.2f}, "
          f"worst ready ×{max(pool['ready']) / max(fresh['ready']):.2f}, median USS "
          f"×{median(pool['uss']) / median(fresh['uss']):.2f}")
    print("targets (issue 23, two idle cores): worst ≤ 2 s, ≤ 50 MB unique per tab")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--tabs", type=int, default=30, help="student tabs per way")
    parser.add_argument("--within", type=float, default=30.0,
                        help="seconds over which the tabs are opened")
    parser.add_argument("--sets", type=int, default=4)
    parser.add_argument("--protocol", default="3x30")
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    parser.add_argument("--only", choices=("tabs", "queue"))
    args = parser.parse_args()
    print(f"load average {os.getloadavg()[0]:.2f} at the start")
    if args.only != "queue":
        tabs(args)
    if args.only != "tabs":
        queue(args)
    print(f"load average {os.getloadavg()[0]:.2f} at the end")
    return 0


if __name__ == "__main__":
    sys.exit(main())
