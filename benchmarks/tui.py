"""How fast the app feels: time to first frame, full redraw, key to motion.

Run: .venv/bin/python benchmarks/tui.py

1. In a pseudo-terminal of 120 × 40, as a user meets it: `hfdlab` is started and its
   output read. The first frame is the first write that holds the map's title row
   (the header with the map's name); "ready" is when the log says the lab is ready.
   Then Up / Left are written as a terminal sends them, one at a time with pauses,
   and the time to the next byte of output (the first frame of the motion) is the
   key-to-motion latency. The numba cache is whatever the machine has; pass
   --cold to point NUMBA_CACHE_DIR at an empty folder, so that everything compiles.
2. In process (App.run_test, 120 × 40): a full redraw of the map (every row's strip
   rebuilt) and of the whole screen (every widget re-rendered and composed into
   one update, as after a resize or the heat map's toggle).
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import fcntl
import os
import pty
import select
import statistics
import struct
import sys
import tempfile
import termios
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
HFDLAB = ROOT / ".venv" / "bin" / "hfdlab"
PYTHON = ROOT / ".venv" / "bin" / "python"
# The app alone, without the command line's imports.
APP_ONLY = ("from hfdlab.sim.maps import load_map; from hfdlab.tui.app import HfdLabApp; "
            "HfdLabApp(load_map(None)).run()")


def _read_until(fd: int, needle: bytes, timeout: float, buffer: bytearray) -> float | None:
    """Read output until `needle` shows up; the time it did, or None."""
    end = time.perf_counter() + timeout
    while time.perf_counter() < end:
        ready, _, _ = select.select([fd], [], [], 0.05)
        if ready:
            try:
                chunk = os.read(fd, 65536)
            except OSError:
                return None
            buffer.extend(chunk)
            if needle in buffer:
                return time.perf_counter()
    return None


def _drain(fd: int, quiet: float = 0.3) -> None:
    """Read until the app has written nothing for `quiet` seconds."""
    while True:
        ready, _, _ = select.select([fd], [], [], quiet)
        if not ready:
            return
        try:
            os.read(fd, 65536)
        except OSError:
            return


def in_a_terminal(cold: bool, presses: int = 20, app_only: bool = False) -> dict:
    env = dict(os.environ, TERM="xterm-256color", COLUMNS="120", LINES="40")
    if cold:
        env["NUMBA_CACHE_DIR"] = tempfile.mkdtemp(prefix="hfdlab-cold-")
    pid, fd = pty.fork()
    if pid == 0:  # the child: the app in the terminal
        if app_only:
            os.execve(str(PYTHON), [str(PYTHON), "-c", APP_ONLY], env)
        os.execve(str(HFDLAB), [str(HFDLAB)], env)
    fcntl.ioctl(fd, termios.TIOCSWINSZ, struct.pack("HHHH", 40, 120, 0, 0))
    started = time.perf_counter()
    out = bytearray()
    first = _read_until(fd, b"FEI robotics lab", 30, out)
    ready = _read_until(fd, b"lab ready", 120, out)
    _drain(fd)
    latencies = []
    for n in range(presses):
        os.write(fd, b"\x1b[A" if n % 3 else b"\x1b[D")  # Up, Up, Left, ...
        sent = time.perf_counter()
        ready_fds, _, _ = select.select([fd], [], [], 2.0)
        if ready_fds:
            latencies.append(time.perf_counter() - sent)
        _drain(fd, 0.4)  # the action plays out, then quiet
    os.write(fd, b"\x11")  # ctrl+q
    _drain(fd, 0.5)
    with contextlib.suppress(ChildProcessError):
        os.waitpid(pid, 0)
    return {
        "first frame (s)": None if first is None else first - started,
        "lab ready (s)": None if ready is None else ready - started,
        "key to motion, median (ms)": 1000 * statistics.median(latencies),
        "key to motion, max (ms)": 1000 * max(latencies),
    }


async def _redraws(repeat: int = 30) -> dict:
    sys.path.insert(0, str(ROOT / "tests"))
    from hfdlab.sim.lab import Lab
    from hfdlab.tui.app import HfdLabApp
    from hfdlab.tui.widgets.map_view import LabMap

    lab = Lab.load()
    app = HfdLabApp(lab=lab, start=(*lab.centre(10, 8), 2), speed=32.0)
    async with app.run_test(size=(120, 40)) as pilot:
        while not app.settled:
            await pilot.pause(0.02)
        await pilot.press("t")
        while not app.settled:
            await pilot.pause(0.02)
        await pilot.press("o", "s")
        for key in ("up", "left", "up", "right", "up"):
            await pilot.press(key)
            while not app.settled:
                await pilot.pause(0.02)
        view = app.query_one(LabMap)
        map_times, screen_times = [], []
        for _ in range(repeat):
            view._strips.clear()
            t = time.perf_counter()
            for y in range(view.size.height):
                view.render_line(y)
            map_times.append(time.perf_counter() - t)
        screen = app.screen
        for _ in range(repeat):
            for widget in screen.walk_children(with_self=True):
                widget.refresh()
            view._strips.clear()
            t = time.perf_counter()
            update = screen._compositor.render_full_update()
            update.render_segments(app.console)
            screen_times.append(time.perf_counter() - t)
        metrics = dict(app.metrics)
    return {
        "map full redraw, median (ms)": 1000 * statistics.median(map_times),
        "screen full frame, median (ms)": 1000 * statistics.median(screen_times),
        "in-app key to first motion frame painted, median (ms)": 1000
        * statistics.median(metrics["key_to_motion"] or [float("nan")]),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--cold", action="store_true", help="an empty numba cache")
    args = parser.parse_args()
    results = in_a_terminal(args.cold)
    alone = in_a_terminal(args.cold, presses=3, app_only=True)
    results["first frame, the app without the CLI's imports (s)"] = alone["first frame (s)"]
    results.update(asyncio.run(_redraws()))
    for name, value in results.items():
        print(f"{name:<55} {'–' if value is None else f'{value:.3f}'}")


if __name__ == "__main__":
    main()
