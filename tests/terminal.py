"""A program in a pseudo-terminal of its own, for the tests (and benchmarks) that need
a real terminal process: its output is read as it comes, keys are written as a
terminal sends them, and every wait is bounded."""

from __future__ import annotations

import contextlib
import fcntl
import os
import pty
import select
import signal
import struct
import termios
import time
from pathlib import Path

import pyte


class Terminal:
    """`argv` run in a pseudo-terminal of `size` (columns, rows)."""

    def __init__(self, argv: list[str], env: dict[str, str], size: tuple[int, int] = (120, 40),
                 cwd: str | Path | None = None):  # fmt: skip
        self.output = bytearray()
        # What the terminal shows: Textual writes only what changed, so text on screen
        # may reach the output in pieces, between cursor moves and styles.
        self.screen = pyte.Screen(*size)
        self._stream = pyte.ByteStream(self.screen)
        self.status: int | None = None  # the exit status, once it ended
        pid, fd = pty.fork()
        if pid == 0:  # the child
            try:
                # Its size is set before it runs, so that it reads it at its start
                # (set only after the fork, it would depend on catching SIGWINCH).
                columns, rows = size
                fcntl.ioctl(0, termios.TIOCSWINSZ, struct.pack("HHHH", rows, columns, 0, 0))
                if cwd is not None:
                    os.chdir(cwd)
                os.execve(argv[0], argv, env)
            finally:
                os._exit(127)
        self.pid, self.fd = pid, fd
        self.resize(*size)

    def resize(self, columns: int, rows: int) -> None:
        self.screen.resize(rows, columns)
        fcntl.ioctl(self.fd, termios.TIOCSWINSZ, struct.pack("HHHH", rows, columns, 0, 0))
        os.kill(self.pid, signal.SIGWINCH)

    def send(self, data: bytes) -> None:
        os.write(self.fd, data)

    def _read(self, timeout: float) -> bool:
        """Read what is there within `timeout` seconds; False once the terminal is closed."""
        ready, _, _ = select.select([self.fd], [], [], timeout)
        if not ready:
            return True
        try:
            chunk = os.read(self.fd, 65536)
        except OSError:  # the program ended and its side of the terminal is gone
            return False
        self.output.extend(chunk)
        self._stream.feed(chunk)
        return bool(chunk)

    def read_until(self, needle: bytes, timeout: float, since: int = 0) -> bool:
        """Read output until `needle` has been written (since byte `since` of the output)
        or, with no `since`, shows on the screen; or `timeout`."""
        end = time.monotonic() + timeout
        while not self._has(needle, since):
            if time.monotonic() > end or not self._read(0.05):
                return self._has(needle, since)
        return True

    def _has(self, needle: bytes, since: int) -> bool:
        if self.output.find(needle, since) >= 0:
            return True
        return not since and needle.decode(errors="replace") in "\n".join(self.screen.display)

    def shown(self) -> str:
        """What the terminal shows now, line by line (for a failing test's message)."""
        return "\n".join(line.rstrip() for line in self.screen.display)

    def drain(self, quiet: float = 0.3, timeout: float = 30.0) -> None:
        """Read until nothing has been written for `quiet` seconds (at most `timeout`)."""
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            before = len(self.output)
            if not self._read(quiet) or len(self.output) == before:
                return

    def wait(self, timeout: float) -> int | None:
        """The exit status once the program ends within `timeout` seconds (a signal that
        killed it: minus its number), else None; its output is read meanwhile."""
        end = time.monotonic() + timeout
        while self.status is None:
            pid, status = os.waitpid(self.pid, os.WNOHANG)
            if pid:
                self.status = os.waitstatus_to_exitcode(status)
                break
            if time.monotonic() > end:
                return None
            if not self._read(0.02):
                time.sleep(0.02)
        return self.status

    def kill_with(self, signum: int) -> None:
        os.kill(self.pid, signum)

    def kill(self) -> None:
        """End it if it still runs, and close the terminal."""
        if self.status is None:
            with contextlib.suppress(ProcessLookupError):
                os.kill(self.pid, signal.SIGKILL)
            self.wait(10)
        os.close(self.fd)
