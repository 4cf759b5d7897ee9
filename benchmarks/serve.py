"""How long the browser takes to show the lab (`hfdlab serve`), beside the terminal.

Run: .venv/bin/python benchmarks/serve.py [--tabs 3] [--presses 10]

1. `hfdlab serve --port 0` is started; "server up" is the time until it prints its URL
   (it builds the lab once first, so a bad map is refused before it listens).
2. Headless Chromium (Debian's, through Playwright, a fresh profile, 1280 × 720) opens
   the page in a new tab, --tabs times one after another. For each: the page loaded,
   the first bytes of the tab's app, and "lab drawn": the terminal shows the lab ready
   and the first demonstration started (the text rebuilt from the websocket's bytes,
   polled every 20 ms). Each tab starts its own app process.
3. In the last tab, ← and ↑ are pressed --presses times, each after the previous action
   has played out: key to the first bytes of the motion on the page's websocket.
4. The reference, in the same run: the app in a 120 × 40 pseudo-terminal
   (benchmarks/tui.py), its time to "lab ready" and its key-to-motion latency.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from tests.browser import PageTerminal, Served, launch_chromium  # noqa: E402


def _poll(page, condition, timeout: float = 120.0, step: int = 20) -> float:
    end = time.perf_counter() + timeout
    while time.perf_counter() < end:
        if condition():
            return time.perf_counter()
        page.wait_for_timeout(step)
    raise RuntimeError("timed out")


def in_a_browser(tabs: int, presses: int) -> dict[str, list[float]]:
    from playwright.sync_api import sync_playwright

    results: dict[str, list[float]] = {}

    def note(name: str, value: float) -> None:
        results.setdefault(name, []).append(value)

    with tempfile.TemporaryDirectory(prefix="hfdlab-bench-") as scratch:
        started = time.perf_counter()
        server = Served("--port", "0", "--save-dir", scratch, cwd=Path(scratch))
        note("server up: command to URL printed (s)", time.perf_counter() - started)
        try:
            with sync_playwright() as playwright:
                browser = launch_chromium(playwright, Path(scratch) / "profile")
                page = None
                for _ in range(tabs):
                    if page is not None:
                        page.close()
                    page = browser.new_page()
                    terminal = PageTerminal(page)
                    frames: list[float] = []
                    page.on("websocket", lambda ws, frames=frames: ws.on(
                        "framereceived", lambda f: frames.append(time.perf_counter())
                        if isinstance(f, bytes) else None))  # fmt: skip
                    opened = time.perf_counter()
                    page.goto(server.url, wait_until="load")
                    note("page loaded (s)", time.perf_counter() - opened)
                    first = _poll(page, lambda frames=frames: frames)
                    note("first bytes of the app (s)", first - opened)
                    drawn = _poll(page, lambda t=terminal: "start at" in t.text())
                    note("lab drawn: ready, first demonstration (s)", drawn - opened)
                page.wait_for_timeout(500)
                for n in range(presses):
                    before = len(frames)
                    sent = time.perf_counter()
                    page.keyboard.press("ArrowUp" if n % 3 else "ArrowLeft")
                    shown = _poll(page, lambda b=before: len(frames) > b, 10, 1)
                    note("key to motion on the page's websocket (ms)", 1000 * (shown - sent))
                    _poll(page, lambda n=n, t=terminal: t.steps() == n + 1, 30)
                    page.wait_for_timeout(300)
                browser.close()
        finally:
            server.stop()
    return results


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--tabs", type=int, default=3)
    parser.add_argument("--presses", type=int, default=10)
    args = parser.parse_args()
    import importlib.util

    spec = importlib.util.spec_from_file_location("bench_tui", ROOT / "benchmarks" / "tui.py")
    tui = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(tui)
    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    browser = in_a_browser(args.tabs, args.presses)
    terminal = tui.in_a_terminal(cold=False, presses=args.presses)
    for name, values in browser.items():
        each = ", ".join(f"{v:.3f}" for v in values)
        print(f"{name:<48} median {statistics.median(values):8.3f}   ({each})")
    print("reference: the app in a 120 × 40 pseudo-terminal")
    for name, value in terminal.items():
        print(f"  {name:<46} {value:8.3f}")
    drawn = statistics.median(browser["lab drawn: ready, first demonstration (s)"])
    print(f"browser / terminal, time to the lab ready: {drawn / terminal['lab ready (s)']:.2f}")


if __name__ == "__main__":
    main()
