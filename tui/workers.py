"""How the app's work runs so that no flood of keys and no slow worker can freeze it or
hold up quitting.

- :class:`DaemonExecutor` is the event loop's default executor, where Textual runs
  every thread worker: one daemon thread a task and a shutdown that does not wait,
  so that ctrl+q ends the app while numba compiles, a file is read or a training
  finishes its chunk (the threads end with the process).
- :class:`Latest` runs one kind of work (spreading H, learning a Q table) in one
  thread worker at a time, always on the latest request: a flood of requests runs
  the work at most twice, the first and the last.
- :class:`Throttle` calls a redraw at most once per interval: at once when it has not
  run for that long, else once when the interval ends, however many requests came.
- :class:`SteadyKeys` lets a screen refresh its footer only when a key was switched
  on or off: each refresh rebuilds the footer, which a flood of keys cannot afford.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from concurrent.futures import Future, ThreadPoolExecutor
from typing import Any

from textual.dom import DOMNode
from textual.timer import Timer
from textual.worker import get_current_worker

FRAME = 1 / 30  # seconds: what a redraw is throttled to


class DaemonExecutor(ThreadPoolExecutor):
    """Runs each task in a daemon thread of its own; `shutdown` never waits.

    asyncio.run (which `App.run` uses) waits for its default executor's threads when
    the loop ends, and Python waits for non-daemon threads at exit: with the standard
    executor, quitting waits for the longest worker (a numba compile took 40 s)."""

    def __init__(self) -> None:
        super().__init__(max_workers=1, thread_name_prefix="hfdlab")
        self._threads: set[threading.Thread] = set()
        self._lock = threading.Lock()

    def submit(self, fn: Callable[..., Any], /, *args: Any, **kwargs: Any) -> Future:
        future: Future = Future()

        def run() -> None:
            try:
                if not future.set_running_or_notify_cancel():
                    return
                try:
                    result = fn(*args, **kwargs)
                except BaseException as exc:
                    future.set_exception(exc)
                else:
                    future.set_result(result)
            finally:
                with self._lock:
                    self._threads.discard(threading.current_thread())

        thread = threading.Thread(target=run, name=f"hfdlab-{getattr(fn, '__name__', 'work')}",
                                  daemon=True)  # fmt: skip
        with self._lock:
            self._threads.add(thread)
        thread.start()
        return future

    def shutdown(self, wait: bool = True, *, cancel_futures: bool = False) -> None:
        """Nothing to wait for: the threads are daemons (see :meth:`running`)."""

    def running(self) -> list[threading.Thread]:
        """The threads still at work."""
        with self._lock:
            return [t for t in self._threads if t.is_alive()]

    def join(self, timeout: float) -> bool:
        """Wait up to `timeout` seconds for every thread; True if none is left."""
        deadline = time.monotonic() + timeout
        for thread in self.running():
            thread.join(max(0.0, deadline - time.monotonic()))
        return not self.running()


class Latest:
    """Work of one kind in one thread worker of `node`, on the latest request only.

    `request(*args)` hands `work(*args)` the newest arguments: if a worker is at it,
    the request waits (replacing any that waited) and the same worker runs it next;
    otherwise a worker starts. The work speaks to the screen by `post_message`."""

    def __init__(self, node: DOMNode, work: Callable[..., None], group: str):
        self.node, self.work, self.group = node, work, group
        self._lock = threading.Lock()
        self._pending: tuple | None = None
        self._active = False
        self.requests = 0  # how many were asked for
        self.runs = 0  # how many were worked (the rest were replaced by newer ones)

    @property
    def busy(self) -> bool:
        """A request is being worked on or waits."""
        with self._lock:
            return self._active

    def request(self, *args: Any) -> None:
        with self._lock:
            self.requests += 1
            self._pending = args
            if self._active:
                return
            self._active = True
        self.node.run_worker(self._loop, name=self.group, group=self.group, thread=True)

    def _loop(self) -> None:
        worker = get_current_worker()
        while True:
            with self._lock:
                args, self._pending = self._pending, None
                if args is None or worker.is_cancelled:
                    self._active = False
                    return
                self.runs += 1
            try:
                self.work(*args)
            except BaseException:
                with self._lock:
                    self._active, self._pending = False, None
                raise


class Throttle:
    """Calls `callback` at most once per `interval` seconds (on the main thread)."""

    def __init__(self, node: DOMNode, callback: Callable[[], None], interval: float = FRAME):
        self.node, self.callback, self.interval = node, callback, interval
        self._timer: Timer | None = None
        self._last = -float("inf")
        self.calls = 0

    @property
    def pending(self) -> bool:
        """A call is due at the end of the interval."""
        return self._timer is not None

    def request(self) -> None:
        if self._timer is not None:
            return
        wait = self._last + self.interval - time.monotonic()
        if wait <= 0:
            self._run()
        else:
            self._timer = self.node.set_timer(wait, self._fire)

    def now(self) -> None:
        """Call it at once (a pending call is dropped: this one is newer)."""
        self.cancel()
        self._run()

    def cancel(self) -> None:
        if self._timer is not None:
            self._timer.stop()
            self._timer = None

    def _fire(self) -> None:
        self._timer = None
        self._run()

    def _run(self) -> None:
        self._last = time.monotonic()
        self.calls += 1
        self.callback()


class SteadyKeys:
    """A mixin for screens: `refresh_keys()` refreshes the bindings (the footer) only if
    the state of one of KEYS_THAT_CHANGE, or of the app's ctrl+s and ctrl+o, changed
    since they were last refreshed."""

    KEYS_THAT_CHANGE: tuple[tuple[str, tuple], ...] = ()
    _keys_shown: tuple | None = None

    def _keys_state(self) -> tuple:
        app = self.app
        return (*(self.check_action(name, args) for name, args in self.KEYS_THAT_CHANGE),
                *(app.check_action(name, ()) for name in ("save_session", "open_session")))

    def refresh_keys(self) -> None:
        if not self.is_mounted or self._keys_state() != self._keys_shown:
            self.refresh_bindings()

    def refresh_bindings(self) -> None:
        self._keys_shown = self._keys_state() if self.is_mounted else None
        super().refresh_bindings()
