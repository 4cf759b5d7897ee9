"""`hfdlab serve` as a user meets it: the server as a process, Debian's Chromium driven by
Playwright, and the text of the page's terminal.

xterm.js draws the terminal on a canvas, so the page holds no text to read; the text
is rebuilt here (pyte) from the very bytes the app sent the page over its websocket,
at the size the page asked for. Nothing here can skip: a missing browser or package is
a failure that says what to install.
"""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from urllib.parse import parse_qs, urlsplit

CHROMIUM = Path("/usr/bin/chromium")
# Flags that work in a container without a GPU, a sandbox or a network.
CHROMIUM_FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
                  "--no-first-run", "--disable-background-networking",
                  "--disable-component-update", "--disable-sync"]  # fmt: skip
STARTUP = 180.0  # seconds a server may take to check its map and listen (cold numba)
URL = re.compile(r"at (http://\S+/)")
# The robot in the status panel, three lines (compact) or tall (beside the map).
COMPACT = re.compile(r"x (\d+\.\d\d) y (\d+\.\d\d) θ (\d+\.\d)° \((\d+),(\d+),(\d+)\)")
TALL = re.compile(r"pose +x (\d+\.\d\d) +y (\d+\.\d\d) +θ (\d+\.\d)°.*\n.*state +i (\d+) +j (\d+) "
                  r"+k (\d+)")
STEPS = re.compile(r"steps +(\d+)")


class Served:
    """A running ``hfdlab serve``; its output lines are collected as they come."""

    URL = URL  # the line that says where it serves (its first group: the URL)

    def __init__(self, *args: str, cwd: Path):
        self.process = subprocess.Popen(
            [sys.executable, "-m", "hfdlab.tui.cli", "serve", *args],
            cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
            env={**os.environ, "COLUMNS": "250"},
        )  # fmt: skip
        self.lines: list[str] = []
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()
        self.url = self._wait_for_url()

    def _read(self) -> None:
        for line in self.process.stdout:
            self.lines.append(line.rstrip("\n"))

    def _wait_for_url(self) -> str:
        end = time.monotonic() + STARTUP
        while time.monotonic() < end:
            for line in self.lines:
                if found := self.URL.search(line):
                    return found.group(1)
            if self.process.poll() is not None:
                self._reader.join(5)
                raise AssertionError(f"hfdlab serve exited {self.process.returncode}: "
                                     + " / ".join(self.lines))  # fmt: skip
            time.sleep(0.05)
        self.process.kill()
        raise AssertionError(f"hfdlab serve printed no URL in {STARTUP:.0f} s: {self.lines}")

    @property
    def port(self) -> int:
        return urlsplit(self.url).port

    def children(self, needle: str) -> list:
        """The processes under the server (psutil), whatever their depth, whose command
        line holds `needle`."""
        import psutil

        try:
            children = psutil.Process(self.process.pid).children(recursive=True)
        except psutil.NoSuchProcess:
            return []
        found = []
        for child in children:
            try:
                if needle in " ".join(child.cmdline()):
                    found.append(child)
            except (psutil.NoSuchProcess, psutil.ZombieProcess):
                continue
        return found

    def tabs(self) -> list:
        """The tab processes under the server."""
        return self.children("hfdlab.tui.tab")

    def stop(self, timeout: float = 60.0) -> int:
        """Ctrl+C, as a lecturer stops it; the exit status."""
        if self.process.poll() is None:
            self.process.send_signal(signal.SIGINT)
        try:
            code = self.process.wait(timeout)
        except subprocess.TimeoutExpired:
            self.process.kill()
            self.process.wait(5)
            raise AssertionError(f"hfdlab serve did not stop in {timeout:.0f} s") from None
        self._reader.join(5)
        return code


def launch_chromium(playwright, profile: Path, width: int = 1280, height: int = 720):
    """Debian's Chromium with a fresh profile; a persistent context (the only way
    Playwright takes --user-data-dir)."""
    assert CHROMIUM.exists(), (
        f"{CHROMIUM} is missing: `apt-get install -y chromium` (make test installs it "
        "when run as root)"
    )
    return playwright.chromium.launch_persistent_context(
        str(profile), executable_path=str(CHROMIUM), headless=True, args=CHROMIUM_FLAGS,
        viewport={"width": width, "height": height},
    )  # fmt: skip


class PageTerminal:
    """The text of a page's terminal, from what its websocket received."""

    def __init__(self, page):
        import pyte

        self.page = page
        self._pyte = pyte
        self.screen = None
        self.stream = None
        self.sockets = 0
        page.on("websocket", self._attach)

    def _attach(self, websocket) -> None:
        query = parse_qs(urlsplit(websocket.url).query)
        width, height = int(query["width"][0]), int(query["height"][0])
        self.screen = self._pyte.Screen(width, height)
        self.stream = self._pyte.ByteStream(self.screen)
        self.sockets += 1
        websocket.on("framereceived", self._received)
        websocket.on("framesent", self._sent)

    def _received(self, payload) -> None:
        if isinstance(payload, bytes):
            self.stream.feed(payload)

    def _sent(self, payload) -> None:
        if isinstance(payload, str) and payload.startswith('["resize"'):
            size = re.search(r'"width":(\d+),"height":(\d+)', payload)
            self.screen.resize(int(size.group(2)), int(size.group(1)))

    @property
    def size(self) -> tuple[int, int]:
        return self.screen.columns, self.screen.lines

    def lines(self) -> list[str]:
        return [] if self.screen is None else [line.rstrip() for line in self.screen.display]

    def text(self) -> str:
        return "\n".join(self.lines())

    def wait_for(self, predicate, timeout: float = 60.0, what: str = "") -> str:
        """Poll (letting Playwright deliver the frames) until predicate(text) holds."""
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            text = self.text()
            if predicate(text):
                return text
            self.page.wait_for_timeout(50)
        raise AssertionError(f"the page never showed {what or predicate}:\n{self.text()}")

    def status(self) -> tuple[float, float, float, int, int, int]:
        """The robot's pose in the status panel: x, y, θ in degrees, cell i, j, bin k."""
        text = self.text()
        found = COMPACT.search(text) or TALL.search(text)
        assert found, f"no pose in the status panel:\n{text}"
        x, y, theta, i, j, k = found.groups()
        return float(x), float(y), float(theta), int(i), int(j), int(k)

    def steps(self) -> int | None:
        """The actions of the demonstration under way, as the status panel counts them."""
        found = STEPS.search(self.text())
        return None if found is None else int(found.group(1))

    def cell_box(self) -> tuple[float, float, float, float]:
        """Left, top, width and height in pixels of one character cell of the terminal."""
        box = self.page.locator(".xterm-screen").bounding_box()
        columns, rows = self.size
        return box["x"], box["y"], box["width"] / columns, box["height"] / rows
