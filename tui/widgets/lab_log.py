"""The lab's log: what the lab, its keys and the app's file jobs say, one line each."""

from __future__ import annotations

import time
from collections import deque

from textual.widgets import RichLog

from ..safe_text import printable
from ..workers import FRAME, Throttle

MAX_LINES = 500  # the log keeps its latest lines
PER_FRAME = 5  # lines written at once in a frame; more wait for its end
BURST = 20  # of the lines waiting, the latest that are written


class LabLog(RichLog):
    """A wrapped log that never floods the screen: a burst of lines (of keys that each
    say something, an SSH session's key repeat) is written once a frame, PER_FRAME at
    once and then, at the frame's end, the latest BURST of those waiting and how many
    were left out. Every line has its control characters shown as escapes (it may
    quote a file)."""

    def __init__(self, **kwargs):
        super().__init__(max_lines=MAX_LINES, wrap=True, **kwargs)
        self.can_focus = False
        self._waiting: deque[str] = deque(maxlen=BURST)
        self._skipped = 0  # lines pushed out of _waiting before they were written
        self._frame, self._written = 0.0, 0  # when this frame began, lines written in it
        self._flusher = Throttle(self, self._flush)

    @property
    def pending(self) -> bool:
        """Lines wait for the end of the frame."""
        return bool(self._waiting)

    def add_line(self, line: str) -> None:
        """Write `line` now, or at the end of the frame if this frame has had its lines."""
        line = printable(line)
        now = time.monotonic()
        if now - self._frame >= FRAME:
            self._frame, self._written = now, 0
        if self._written < PER_FRAME and not self._waiting:
            self._written += 1
            self.write(line)
            return
        if len(self._waiting) == self._waiting.maxlen:
            self._skipped += 1
        self._waiting.append(line)
        self._flusher.request()

    def _flush(self) -> None:
        if self._skipped:
            self.write(f"… {self._skipped:,} more lines, too many at once to show")
            self._skipped = 0
        while self._waiting:
            self.write(self._waiting.popleft())
