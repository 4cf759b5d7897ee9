"""`hfdlab serve`'s tabs come from a warm pool (tui/forkserver.py): real servers, real tab
processes, and headless Chromium; every wait bounded."""

from __future__ import annotations

import asyncio
import contextlib
import json
import os
import signal
import socket
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import psutil
import pytest

from hfdlab.tui.web import Tab

from .browser import PageTerminal, Served, launch_chromium
from .test_serve import _open_a_tab, _running, _wait
from .test_serve_limits import InProcess

pytestmark = [pytest.mark.browser, pytest.mark.process]

BOUND = 60.0  # seconds any one wait may take before the test fails
GONE = 10.0  # seconds after the server's SIGKILL by which every one of its processes is gone
POOL = "hfdlab.tui.forkserver"
TAB = "hfdlab.tui.tab"


def _cmdline(process: psutil.Process) -> str:
    try:
        return " ".join(process.cmdline())
    except psutil.Error:
        return ""


def _descendants(pid: int) -> list[psutil.Process]:
    try:
        return psutil.Process(pid).children(recursive=True)
    except psutil.NoSuchProcess:
        return []


def _pool(server: Served) -> psutil.Process:
    pools = [p for p in _descendants(server.process.pid) if POOL in _cmdline(p)]
    assert len(pools) == 1, [_cmdline(p) for p in _descendants(server.process.pid)]
    return pools[0]


def _uss(process: psutil.Process) -> int:
    return process.memory_full_info().uss


def test_a_tab_is_forked_from_the_pool_and_holds_a_fraction_of_a_fresh_tabs_memory(tmp_path):
    """The tab's parent is the pool's process (started by the server), not the server;
    what it holds of its own is well under what a tab started as a fresh process
    (HFDLAB_TAB_POOL=0, as before the pool) holds, measured here beside it."""
    held = {}
    for way, env in (("pool", {}), ("fresh", {"HFDLAB_TAB_POOL": "0"})):
        saves = tmp_path / way
        saves.mkdir()
        old = {k: os.environ.get(k) for k in env}
        os.environ.update(env)
        try:
            server = Served("--port", "0", "--save-dir", str(saves), cwd=saves)
        finally:
            for k, v in old.items():
                os.environ.pop(k) if v is None else os.environ.__setitem__(k, v)

        async def look(server=server, way=way) -> None:
            [tab] = server.tabs()
            if way == "pool":
                pool = _pool(server)
                assert tab.ppid() == pool.pid and pool.ppid() == server.process.pid
                assert TAB in _cmdline(tab)  # ps shows the tab's own command
            else:
                assert tab.ppid() == server.process.pid
                assert not [p for p in _descendants(server.process.pid) if POOL in _cmdline(p)]
            await asyncio.sleep(1.0)  # the lab is drawn: what it holds has settled
            held[way] = _uss(tab)

        try:
            text = asyncio.run(_open_a_tab(server, "lab ready", then=look))
        finally:
            assert server.stop() == 0
        assert "lab ready" in text, text
    assert held["pool"] < 0.6 * held["fresh"], held


def test_tabs_opened_at_once_in_chromium_each_get_their_own_lab(tmp_path):
    """Four pages opened together (as many as one address may open at once): each draws
    its own lab, from its own process of the pool, and a key in one moves only that
    one's robot."""
    from playwright.sync_api import sync_playwright

    saves = tmp_path / "saves"
    saves.mkdir()
    server = Served("--port", "0", "--save-dir", str(saves), cwd=tmp_path)
    try:
        with sync_playwright() as playwright:
            browser = launch_chromium(playwright, tmp_path / "profile")
            pages = [browser.new_page() for _ in range(4)]
            terminals = [PageTerminal(page) for page in pages]
            for page in pages:
                page.goto(server.url, wait_until="commit")
            for terminal in terminals:
                terminal.wait_for(lambda t: "lab ready" in t and "start at" in t, BOUND,
                                  "every lab")  # fmt: skip
            tabs = server.tabs()
            pool = _pool(server)
            assert len({t.pid for t in tabs}) == 4 and {t.ppid() for t in tabs} == {pool.pid}
            before = [t.status() for t in terminals]
            pages[2].keyboard.press("ArrowLeft")
            terminals[2].wait_for(lambda t: terminals[2].steps() == 1, BOUND, "the turn")
            assert terminals[2].status()[2] == pytest.approx((before[2][2] + 22.5) % 360)
            for n in (0, 1, 3):
                assert terminals[n].status() == before[n] and terminals[n].steps() in (None, 0)
            pages[0].close()
            _wait(lambda: len(server.tabs()) == 3, "the closed page's tab to end")
            browser.close()
    finally:
        code = server.stop()
    assert code == 0
    assert "server stopped" in server.lines


@pytest.mark.parametrize("moment", ["pool warming up", "tabs open"])
def test_a_killed_server_leaves_no_tab_and_no_pool(tmp_path, moment):
    """SIGKILL, while the pool is still loading or with two tabs open: the pool's
    process and every tab are gone within GONE seconds."""
    server = Served("--port", "0", "--save-dir", str(tmp_path), cwd=tmp_path)
    seen: dict[psutil.Process, str] = {}  # each process, and its command as it was

    async def kill() -> None:
        seen.update((p, _cmdline(p)) for p in _descendants(server.process.pid))
        server.process.send_signal(signal.SIGKILL)

    async def two_tabs() -> None:
        first = asyncio.Event()

        async def hold() -> None:
            first.set()
            await asyncio.sleep(BOUND)

        async def second() -> None:
            await first.wait()
            await _open_a_tab(server, "lab ready", then=kill)

        waiting = asyncio.ensure_future(_open_a_tab(server, "lab ready", then=hold))
        try:
            await second()
        finally:
            waiting.cancel()
            with contextlib.suppress(asyncio.CancelledError, Exception):  # its server died
                await waiting

    try:
        if moment == "tabs open":
            asyncio.run(two_tabs())
            assert len([p for p, words in seen.items() if TAB in words]) == 2
        else:
            _wait(lambda: any(POOL in _cmdline(p) for p in _descendants(server.process.pid)),
                  "the pool's process")  # fmt: skip
            asyncio.run(kill())
    finally:
        if server.process.poll() is None:
            server.process.kill()
        server.process.wait(10)
    assert any(POOL in words for words in seen.values()), seen
    end = time.monotonic() + GONE
    while time.monotonic() < end and any(_running(p) for p in seen):
        time.sleep(0.1)
    left = [(p.pid, seen[p]) for p in seen if _running(p)]
    for p in seen:
        if _running(p):
            p.kill()
    assert not left, f"alive {GONE:.0f} s after the server's SIGKILL: {left}"


def test_a_forked_tab_whose_app_fails_is_one_line_with_its_status_and_error(tmp_path):
    """The map changed after the server checked it (here: deleted): the tab, forked from
    the pool, fails as a fresh one does, and the console says so in one line."""

    room = tmp_path / "room.toml"
    room.write_text('name = "doomed"\nwidth = 5.0\nheight = 4.0\ncell = 0.25\n'
                    "[goal]\nx = [4.0, 5.0]\ny = [0.0, 1.0]\n")  # fmt: skip
    served = InProcess(Tab(save_dir=tmp_path, map_path=room))
    room.unlink()

    try:
        served.open_a_tab_until_it_closes()
        forked = served.server.tab_pool.forked
    finally:
        served.stop()
    lines = served.printed.getvalue().strip().splitlines()
    assert forked == 1
    assert lines[0] == "tab opened (1 open)"
    assert len(lines) == 2 and lines[1].startswith(
        "tab closed (0 open); its app failed (exit status 2): hfdlab tab: "), lines
    assert "room.toml" in lines[1], lines
    assert served.server.ended == [2]


def test_a_dead_pool_is_said_in_one_line_and_another_takes_its_place(tmp_path):
    """The pool's process killed under an open tab: that tab ends (its page closes),
    the server says so in one line and starts another pool, whose tabs work."""
    server = Served("--port", "0", "--save-dir", str(tmp_path), cwd=tmp_path)
    killed = []

    async def kill_the_pool() -> None:
        pool = _pool(server)
        killed.append(pool.pid)
        pool.send_signal(signal.SIGKILL)
        await asyncio.sleep(0.1)

    try:
        asyncio.run(_open_a_tab(server, "lab ready", then=kill_the_pool))
        _wait(lambda: any("the tab pool ended" in line for line in server.lines),
              "the server's line on its pool")  # fmt: skip
        _wait(lambda: not server.tabs(), "the dead pool's tab to end")
        text = asyncio.run(_open_a_tab(server, "lab ready"))
        assert "lab ready" in text, text
        new_pool = _pool(server)
        assert new_pool.pid not in killed
    finally:
        code = server.stop()
    assert code == 0
    [line] = [line for line in server.lines if "the tab pool ended" in line]
    assert "SIGKILL" in line and "starting another" in line, line
    assert not any("Traceback" in line for line in server.lines), server.lines


def test_the_pool_forks_with_no_thread_but_its_own(tmp_path):
    """The pool's process, ready and idle, runs one thread (a fork copies only the
    forking one: a lock held by another would stay held in every tab)."""
    server = Served("--port", "0", "--save-dir", str(tmp_path), cwd=tmp_path)
    try:
        text = asyncio.run(_open_a_tab(server, "lab ready"))  # the pool is ready
        assert "lab ready" in text
        assert _pool(server).num_threads() == 1
    finally:
        assert server.stop() == 0


def test_the_class_servers_tabs_come_from_the_pool_too(tmp_path):
    """`hfdlab serve --class`: the teacher's tab is a class tab forked from the pool."""
    from .test_class_serve import ClassServed

    served = ClassServed(tmp_path, "--class-workers", "1")
    try:

        async def teacher() -> None:
            import aiohttp

            url = served.teacher.replace("http://", "ws://") + "ws?width=120&height=40"
            async with aiohttp.ClientSession() as session, session.ws_connect(
                url, origin=served.base
            ) as websocket:
                end = time.monotonic() + BOUND
                while not served.tabs():
                    assert time.monotonic() < end, "no teacher's tab"
                    await websocket.receive(timeout=BOUND)
                [tab] = served.tabs()
                parent = psutil.Process(tab.ppid())
                assert POOL in _cmdline(parent) and parent.ppid() == served.process.pid

        asyncio.run(asyncio.wait_for(teacher(), 2 * BOUND))
    finally:
        assert served.stop() == 0


# The pool's own loop and child start (tui/forkserver.py), in a process that draws
# random numbers where a tab's app would start.
DRAWING_POOL = textwrap.dedent("""
    import os, random, socket, sys
    import numpy as np
    from hfdlab.tui import forkserver

    random.seed(7)
    np.random.seed(7)  # the state every child inherits
    server, me = int(sys.argv[1]), os.getpid()
    sock = socket.socket(fileno=int(sys.argv[2]))
    sock.send(b'{"ready": 1}')
    got = forkserver._serve(sock, server)
    if got is not None:
        def draw(args):
            print(random.random(), np.random.random())
            return 0
        sys.exit(forkserver._become(*got, me, server, {"hfdlab.tui.tab": draw}))
""")


def test_each_forked_tab_draws_its_own_random_numbers(tmp_path):
    """Two children of one pool process: their global generators (Python's, numpy's)
    do not continue the pool's state, nor each other's."""
    ours, its = socket.socketpair(socket.AF_UNIX, socket.SOCK_SEQPACKET)
    pool = subprocess.Popen([sys.executable, "-c", DRAWING_POOL, str(os.getpid()),
                             str(its.fileno())], pass_fds=(its.fileno(),),
                            env={**os.environ, "OPENBLAS_NUM_THREADS": "1"})  # as the server does
    its.close()
    ours.settimeout(BOUND)
    draws = []
    try:
        assert json.loads(ours.recv(65536)) == {"ready": 1}
        for n in range(2):
            (in_r, in_w), (out_r, out_w), (err_r, err_w) = os.pipe(), os.pipe(), os.pipe()
            request = {"id": n, "argv": [sys.executable, "-m", TAB], "env": dict(os.environ),
                       "cwd": str(tmp_path)}  # fmt: skip
            socket.send_fds(ours, [json.dumps(request).encode()], [in_r, out_w, err_w])
            for fd in (in_r, out_w, err_w):
                os.close(fd)
            reply = json.loads(ours.recv(65536))
            with os.fdopen(out_r) as out:
                draws.append(out.read())  # to its end: the child has exited
            assert json.loads(ours.recv(65536)) == {"exited": reply["pid"], "status": 0}
            os.close(in_w)
            os.close(err_r)
    finally:
        ours.close()
        pool.wait(BOUND)
    (python0, numpy0), (python1, numpy1) = (d.split() for d in draws)
    assert python0 != python1 and numpy0 != numpy1, draws


def _request_a_tab(sock: socket.socket, tmp_path: Path) -> tuple[int, int]:
    """Ask a pool for a tab as the server does; our ends of its stdout and stdin."""
    (in_r, in_w), (out_r, out_w), (err_r, err_w) = os.pipe(), os.pipe(), os.pipe()
    request = {"id": 1, "argv": [sys.executable, "-m", TAB], "env": dict(os.environ),
               "cwd": str(tmp_path)}  # fmt: skip
    socket.send_fds(sock, [json.dumps(request).encode()], [in_r, out_w, err_w])
    for fd in (in_r, out_w, err_w, err_r):
        os.close(fd)
    return out_r, in_w


def test_a_pool_with_a_second_thread_refuses_to_fork_and_says_why(tmp_path):
    """A thread started in the pool's process before a fork (here, on purpose) is
    found: the pool forks nothing and ends, with the reason on its standard error."""
    threaded = DRAWING_POOL.replace(
        "sock.send(b'{\"ready\": 1}')",
        "import threading, time\nthreading.Thread(target=time.sleep, args=(60,), "
        "daemon=True).start()\nsock.send(b'{\"ready\": 1}')")  # fmt: skip
    assert threaded != DRAWING_POOL
    ours, its = socket.socketpair(socket.AF_UNIX, socket.SOCK_SEQPACKET)
    pool = subprocess.Popen([sys.executable, "-c", threaded, str(os.getpid()),
                             str(its.fileno())], pass_fds=(its.fileno(),),
                            stderr=subprocess.PIPE, text=True,
                            env={**os.environ, "OPENBLAS_NUM_THREADS": "1"})  # fmt: skip
    its.close()
    ours.settimeout(BOUND)
    try:
        assert json.loads(ours.recv(65536)) == {"ready": 1}
        out_r, in_w = _request_a_tab(ours, tmp_path)
        assert ours.recv(65536) == b""  # no answer: the pool has ended
        with os.fdopen(out_r) as out:
            assert out.read() == ""  # and no tab ever wrote
        os.close(in_w)
        _, errors = pool.communicate(timeout=BOUND)
    finally:
        ours.close()
        if pool.poll() is None:
            pool.kill()
    assert pool.returncode == 1
    assert errors.strip().splitlines()[-1] == \
        "the tab pool has 2 threads and cannot fork safely", errors  # fmt: skip


if __name__ == "__main__":
    sys.exit(pytest.main([str(Path(__file__)), "-q"]))
