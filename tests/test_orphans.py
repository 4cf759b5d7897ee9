"""No process hfdlab starts outlives the process that started it (issue 28), however
that one died (here: SIGKILL, which closes and ends nothing) and at whatever moment,
from before its first child exists to the middle of the work.

pytestmark = pytest.mark.process

Each parent runs in a session of its own, so that its descendants can be found even
once they have been handed to another parent: they are recorded while the parent
runs (psutil), and the one assertion is that none of them is alive GONE seconds
after the kill. Every wait is bounded; whatever survives is killed by the test.
"""

from __future__ import annotations

import asyncio
import contextlib
import os
import random
import re
import subprocess
import sys
import textwrap
import threading
import time
from collections.abc import Callable
from pathlib import Path

import psutil
import pytest

HFDLAB = Path(sys.executable).with_name("hfdlab")
GONE = 10.0  # seconds after the parent's death by which every descendant must be gone
BOUND = 120.0  # seconds any one moment of a start-up may take to come
LOOK = 0.02  # seconds between two looks at a family


class Family:
    """A command started in a new session (its pid is the session's id), and every
    process seen in that session while it ran; its output lines as they come."""

    def __init__(self, argv: list[str], cwd: Path):
        self.process = subprocess.Popen(argv, cwd=cwd, start_new_session=True, text=True,
                                        stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                        stderr=subprocess.STDOUT)  # fmt: skip
        self.parent = psutil.Process(self.process.pid)
        self.seen: dict[int, psutil.Process] = {}
        self.words: dict[int, str] = {}  # each one's command line, as last read
        self.lines: list[str] = []
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        for line in self.process.stdout:
            self.lines.append(line.rstrip("\n"))

    def say(self, line: str) -> None:
        self.process.stdin.write(line + "\n")
        self.process.stdin.flush()

    def line(self, pattern: str) -> re.Match:
        """The first output line that matches `pattern` (waiting for it)."""
        found: list[re.Match] = []

        def printed() -> bool:
            found[:] = [m for m in map(re.compile(pattern).search, list(self.lines)) if m]
            return bool(found)

        self.wait_for(printed, f"a line like {pattern!r}")
        return found[0]

    def look(self) -> list[psutil.Process]:
        """The descendants now alive, each recorded (the parent's children, and whatever
        else is in its session: a descendant already handed to another parent)."""
        found = []
        with contextlib.suppress(psutil.NoSuchProcess):
            found += self.parent.children(recursive=True)
        for process in psutil.process_iter():
            try:
                if process.pid != self.parent.pid and os.getsid(process.pid) == self.parent.pid:
                    found.append(process)
            except (ProcessLookupError, PermissionError):
                continue
        for process in found:
            self.seen.setdefault(process.pid, process)
            # A zombie has no command line left, only its name.
            words = " ".join(_cmdline(process)) or self.words.get(process.pid)
            self.words[process.pid] = words or _name(process)
        return [p for p in found if _alive(p)]

    def ever(self, words: str) -> bool:
        """Whether a descendant whose command line holds `words` was seen."""
        return any(words in line for line in self.words.values())

    def wait_for(self, moment: Callable[[], bool], what: str) -> None:
        end = time.monotonic() + BOUND
        while not moment():
            self.look()
            if self.ended():
                time.sleep(0.2)  # its last words
                raise AssertionError(f"the parent ended before {what}: {self.lines[-20:]}")
            assert time.monotonic() < end, f"{what}: not within {BOUND:.0f} s"
            time.sleep(LOOK)

    def ended(self) -> bool:
        """Whether the parent has ended, without reaping it: while it is a zombie its pid,
        which is its session's id, cannot be given to another process (pid_max is 32768
        here, and tests running beside this one start session leaders all the time)."""
        info = os.waitid(os.P_PID, self.process.pid, os.WEXITED | os.WNOHANG | os.WNOWAIT)
        return info is not None

    def kill(self) -> None:
        """SIGKILL the parent (once), then record what it had started in its last instant;
        it is reaped only once :meth:`survivors` has looked."""
        if not self.ended():
            self.look()
            self.process.kill()
        os.waitid(os.P_PID, self.process.pid, os.WEXITED | os.WNOWAIT)
        self.look()

    def survivors(self) -> list[str]:
        """Each descendant still alive GONE seconds after the kill (and then killed)."""
        end = time.monotonic() + GONE
        while time.monotonic() < end:
            self.look()
            if not [p for p in self.seen.values() if _alive(p)]:
                return []
            time.sleep(0.1)
        left = [p for p in self.seen.values() if _alive(p)]
        words = [f"{p.pid} {self.words[p.pid][:160]}" for p in left]
        for process in left:
            process.kill()  # the machine is shared: nothing is left behind
        return words

    def reap(self) -> None:
        self.process.wait(10)


def _alive(process: psutil.Process) -> bool:
    try:
        return process.is_running() and process.status() != psutil.STATUS_ZOMBIE
    except psutil.NoSuchProcess:
        return False


def _cmdline(process: psutil.Process) -> list[str]:
    try:
        return process.cmdline()
    except psutil.Error:
        return []


def _name(process: psutil.Process) -> str:
    try:
        return process.name()
    except psutil.Error:
        return "?"


WORKER = "multiprocessing.forkserver"  # words of a pool worker's command line (its server's)
TRACKER = "resource_tracker"  # and of multiprocessing's resource tracker's
TAB = "hfdlab.tui.tab"  # and of a tab of hfdlab serve


def _kill_and_hold(family: Family) -> None:
    try:
        family.kill()
    finally:
        left = family.survivors()
        family.reap()
    assert not left, f"alive {GONE:.0f} s after their parent's SIGKILL: {left}"


# -- the sweep's local pool, and multiprocessing's resource tracker ----------------------

SHORT_SWEEP = [str(HFDLAB), "sweep", "--grid", "tau=0.25,0.5", "--episodes", "300",
               "--sessions", "4", "--store", "st", "--no-plots", "--quiet",
               "--workers", "2"]  # fmt: skip


def _sessions_stored(folder: Path) -> bool:
    store = folder / "st"  # a session lies in partial/ (or a whole cell in cells/)
    return any(p.is_file() and p.suffix in (".npy", ".parquet")
               for part in ("partial", "cells") for p in (store / part).rglob("*"))


@pytest.mark.parametrize("moment", ["at once", "tracker", "worker starting", "mid-work"])
def test_a_killed_sweep_leaves_no_worker_and_no_tracker(tmp_path, moment):
    """Killed before any child exists, once the resource tracker runs but no worker
    yet, while the first worker is still starting, and with cells under way."""
    sweep = Family(SHORT_SWEEP, tmp_path)
    kinds = {
        "at once": lambda: True,
        "tracker": lambda: sweep.look() and sweep.ever(TRACKER),
        "worker starting": lambda: sweep.look() and sweep.ever(WORKER),
        "mid-work": lambda: _sessions_stored(tmp_path),
    }
    sweep.wait_for(kinds[moment], moment)
    _kill_and_hold(sweep)
    if moment == "at once":
        assert not sweep.seen  # before its first child
    else:
        assert sweep.ever(TRACKER)
    if moment in ("worker starting", "mid-work"):
        assert sweep.ever(WORKER)


def test_the_issues_sweep_killed_ten_times_at_random_leaves_nothing(tmp_path):
    """Issue 28's own case: this sweep, SIGKILLed 0.1 to 3 s after its start, ten
    times (seeded delays); not one of its processes outlives it. (Which moments of
    the start-up those are depends on the machine's load; the test above holds each
    moment whatever the load.)"""
    argv = [str(HFDLAB), "sweep", "--grid", "tau=0.25,0.5,0.75", "--episodes", "300",
            "--sessions", "4", "--store", "st", "--no-plots", "--quiet"]  # fmt: skip
    killed = 0
    for n, delay in enumerate(random.Random(28).sample(range(100, 3001), 10)):
        folder = tmp_path / f"run{n}"
        folder.mkdir()
        sweep = Family(argv, folder)
        start = time.monotonic()
        # On idle cores with a warm cache the whole sweep can end within its delay:
        # then there is nothing to kill, and still nothing of it may be left.
        while time.monotonic() - start < delay / 1000 and not sweep.ended():
            sweep.look()
            time.sleep(LOOK)
        killed += not sweep.ended()
        _kill_and_hold(sweep)
    assert killed, "every run had ended before its delay: nothing was killed"


def test_a_sweep_on_dask_starts_no_process_and_leaves_none(tmp_path):
    """On Dask, hfdlab only connects to a scheduler that runs already: a sweep killed
    once connected has started no process of its own (the cluster's workers are its
    owner's, here threads of the test). The Client's report of its system runs
    ``uname -p`` (Python's platform module), which ends by itself at once."""
    from .dask_local import listening_beyond_loopback, loopback_cluster

    cluster = loopback_cluster(1, processes=False)
    with cluster:
        assert listening_beyond_loopback() == []
        argv = [*SHORT_SWEEP[:-2], "--scheduler", cluster.scheduler_address]
        sweep = Family(argv, tmp_path)
        argv_seen = sweep.parent.cmdline()
        ours = set(cluster.scheduler.clients)
        sweep.wait_for(lambda: set(cluster.scheduler.clients) - ours, "the sweep's client")
        _kill_and_hold(sweep)
    # uname, or the fork that was about to become it (the sweep's own command line)
    assert set(sweep.words.values()) <= {"uname -p", "uname", " ".join(argv_seen)}, sweep.words


# -- a pool started from a thread that ends -----------------------------------------

POOL_FROM_A_THREAD = textwrap.dedent("""
    import multiprocessing, os, sys, threading
    from concurrent.futures import ProcessPoolExecutor
    from hfdlab.core import lifeline

    pools = []
    def start():
        pool = ProcessPoolExecutor(1, mp_context=multiprocessing.get_context("spawn"),
                                   initializer=lifeline.hold, initargs=(lifeline.parent(),))
        pool.submit(os.getpid).result()
        pools.append(pool)
    thread = threading.Thread(target=start)
    thread.start()
    thread.join()
    print("thread ended", flush=True)
    for line in sys.stdin:  # each line: the worker still answers
        print("worker", pools[0].submit(os.getpid).result(), flush=True)
""")


def test_a_pool_outlives_the_thread_that_started_it_but_not_its_process(tmp_path):
    """The kernel's parent-death signal fires on the death of the parent *thread*: a
    worker started from a thread that has ended still works, and still ends with
    its process."""
    family = Family([sys.executable, "-c", POOL_FROM_A_THREAD], tmp_path)
    family.line("^thread ended$")
    time.sleep(1.0)  # the thread is gone: a worker killed with it would be gone by now
    family.say("")
    pid = int(family.line(r"^worker (\d+)$").group(1))
    assert pid in [p.pid for p in family.look()]
    _kill_and_hold(family)


# -- hfdlab serve's tabs ------------------------------------------------------------

URL = r"http://127\.0\.0\.1:(\d+)"


async def _open_a_tab(port: int, moment: Callable[[str], bool], then: Callable[[], None]):
    """Open a tab as the page does, read its terminal until `moment(text)`, and call
    `then()` with the tab still open."""
    import aiohttp
    import pyte

    screen = pyte.Screen(120, 40)
    stream = pyte.ByteStream(screen)
    origin = f"http://127.0.0.1:{port}"
    url = f"ws://127.0.0.1:{port}/ws?width=120&height=40"
    async with aiohttp.ClientSession() as session, session.ws_connect(url, origin=origin) as ws:
        end = time.monotonic() + BOUND
        while not moment("\n".join(screen.display)):
            assert time.monotonic() < end, "the tab's moment did not come"
            try:
                message = await ws.receive(timeout=LOOK)
            except TimeoutError:
                continue
            if message.type == aiohttp.WSMsgType.BINARY:
                stream.feed(message.data)
        then()


@pytest.mark.parametrize("moment", ["before any tab", "tab starting", "tab ready"])
def test_a_killed_server_leaves_no_tab(tmp_path, moment):
    """Killed with no tab open, the moment a tab's process exists (its app still
    starting), and once its app is ready."""
    server = Family([str(HFDLAB), "serve", "--port", "0", "--save-dir", str(tmp_path)],
                    tmp_path)  # fmt: skip
    port = int(server.line(URL).group(1))

    def now(text: str) -> bool:
        if not (server.look() and server.ever(TAB)):
            return False
        return moment == "tab starting" or "lab ready" in text

    if moment != "before any tab":
        asyncio.run(asyncio.wait_for(_open_a_tab(port, now, server.kill), 2 * BOUND))
    _kill_and_hold(server)
    assert server.ever(TAB) == (moment != "before any tab")
