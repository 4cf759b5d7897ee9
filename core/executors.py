"""Where a sweep's cells run: a local pool of processes, or a Dask cluster.

Both run the same function (:func:`hfdlab.core.sweep.run_cell`) on the same cells,
each cell in one thread of one process, so the results are the same bit for bit
whichever ran them. Both hand back each cell as it finishes, in whatever order the
cells finish, and both survive a worker that dies: its cell alone is run again.

The local pool keeps one single-process executor per core (the standard library's
:class:`~concurrent.futures.ProcessPoolExecutor`): a process that dies breaks only
its own executor, which is replaced, so it costs only the cell it was running. On
Dask, the scheduler reschedules the cells of a lost worker itself.

The pool's processes are forked from a fork server (:mod:`.pool_server`: a fresh
interpreter, started by the pool as soon as it is made, so no lock of the sweep's
threads is inherited), which has loaded the compiled engine once: a worker starts
warm, in milliseconds, instead of paying numba's import and the engine's loading
itself (where there is no fork server, on Windows, each worker is spawned and does).
The server holds a :mod:`.lifeline` to the sweep and each worker one to the server
(its parent), first thing: a sweep that is killed, at whatever moment, takes the
server and the workers with it instead of leaving them waiting for work forever.
multiprocessing's resource tracker, which the sweep also starts, ends by itself once
the sweep and its workers are gone (it reads a pipe that only they hold open).

On Dask, hfdlab only connects to a scheduler that runs already: it starts no process.
"""

from __future__ import annotations

import multiprocessing
import os
import socket
from collections import deque
from collections.abc import Iterable, Iterator
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from queue import Empty

from hfdlab.sim.maps import Map

from . import lifeline
from .pool_server import PARENT
from .sweep import Cell, CellResult, OnSession, SweepError, run_cell, warm_up
from .sweep_plan import largest_first

# A cell whose worker dies this many times is not tried again: it kills them.
MAX_ATTEMPTS = 3
STREAM_SECONDS = 0.2  # how often the pool takes the finished sessions in
QUEUED = 1  # cells waiting at each worker of the local pool behind the one it runs


class CellFailed(SweepError):
    """A cell that could not be computed."""


_STREAM = None  # in a worker of the local pool: where finished sessions go


def _worker_start(sweep: lifeline.Parent, stream) -> None:
    """A worker ends when the `sweep` that started it is gone (however it ended, even
    before this worker got here), leaves ctrl-c to the sweep, which stops the workers
    itself, and sends each session it finishes to `stream`."""
    import signal
    import sys

    server = sys.modules.get("hfdlab.core.pool_server")  # imported: forked from the server
    lifeline.hold((server and server.server()) or sweep)
    global _STREAM
    _STREAM = stream
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _run_streamed(cell: Cell, the_map: Map, sessions: tuple[int, ...] | None) -> CellResult:
    def send(cell_id: str, session: int, records) -> None:
        _STREAM.put((cell_id, session, records))

    return run_cell(cell, the_map, sessions, send if _STREAM is not None else None)


class LocalPool:
    """`workers` processes on this machine (default: one per core)."""

    name = "local"

    def __init__(self, workers: int | None = None):
        self.workers = max(1, workers or os.cpu_count() or 1)
        self._context = _start_server()
        self._stream = self._context.Queue()  # finished sessions, from the workers
        self._slots: list[ProcessPoolExecutor | None] = [None] * self.workers

    def describe(self) -> str:
        return f"a local pool of {self.workers} process{'es' if self.workers > 1 else ''}"

    def _executor(self, slot: int) -> ProcessPoolExecutor:
        if self._slots[slot] is None:
            # Its process starts at the first submit, just after this, in this thread
            # (which lifeline.parent() tells the worker).
            sweep = lifeline.parent()
            self._slots[slot] = ProcessPoolExecutor(1, mp_context=self._context,
                                                    initializer=_worker_start,
                                                    initargs=(sweep, self._stream))  # fmt: skip
        return self._slots[slot]

    def _discard(self, slot: int) -> None:
        executor, self._slots[slot] = self._slots[slot], None
        _stop([executor])

    def run(self, cells: Iterable[Cell], the_map: Map,
            sessions: dict[str, tuple[int, ...]] | None = None,
            on_session: OnSession | None = None) -> Iterator[CellResult]:  # fmt: skip
        """Each cell's result as it finishes (of a cell named in `sessions`, only those
        sessions are run); `on_session` gets each session as it finishes, before its
        cell does. The largest cells start first; each worker has its next cell waiting
        while there are enough left for all. A cell whose process dies runs again,
        without the sessions that had finished."""
        sessions = dict(sessions or {})
        queue = deque(largest_first(cells, sessions))
        attempts: dict[str, int] = {}
        running: dict[Future, tuple[int, Cell]] = {}  # -> its slot and its cell
        at: list[deque[Future]] = [deque() for _ in range(self.workers)]  # each slot's, in order
        streamed: dict[str, set[int]] = {}

        def drain() -> None:
            while True:
                try:
                    cell_id, session, records = self._stream.get_nowait()
                except Empty:
                    return
                streamed.setdefault(cell_id, set()).add(session)
                if on_session is not None:
                    on_session(cell_id, session, records)

        def submit(slot: int) -> None:
            cell = queue.popleft()
            todo = sessions.get(cell.id)
            if on_session is not None and cell.id in streamed:  # kept: not again
                left = range(cell.experiment.sessions) if todo is None else todo
                todo = tuple(s for s in left if s not in streamed[cell.id])
            future = self._executor(slot).submit(_run_streamed, cell, the_map, todo)
            running[future] = (slot, cell)
            at[slot].append(future)

        while queue or running:
            # A worker never waits for this process between two cells: its next one is
            # already in its pipe. Near the end (fewer cells left than workers), a cell
            # goes only to a worker that is free, so none is left idle behind another.
            for depth in range(1, QUEUED + 2):
                for slot in range(self.workers):
                    enough = depth == 1 or len(queue) >= self.workers
                    if queue and enough and len(at[slot]) < depth:
                        submit(slot)
            finished, _ = wait(running, timeout=STREAM_SECONDS, return_when=FIRST_COMPLETED)
            drain()
            for future in finished:
                if future not in running:  # requeued with a broken worker's other cells
                    continue
                slot, _ = running[future]
                try:
                    result = future.result()
                except BrokenProcessPool:
                    self._requeue(slot, at[slot], running, queue, attempts)
                    continue
                del running[future]
                if future in at[slot]:  # not if its worker has died since
                    at[slot].remove(future)
                drain()  # its sessions, before the cell
                yield result

    def _requeue(self, slot: int, lost: deque[Future], running: dict[Future, tuple[int, Cell]],
                 queue: deque[Cell], attempts: dict[str, int]) -> None:  # fmt: skip
        """The worker of `slot` died: its cells go back to the front of the queue (one
        it had finished stays, to be handed out). The first of them was the one it was
        running (a worker runs its cells in order): it alone is charged with the death."""
        self._discard(slot)
        # A broken executor fails each of its cells at once (exception() waits for that).
        cells = [running.pop(f)[1] for f in lost if isinstance(f.exception(), BrokenProcessPool)]
        lost.clear()
        culprit = cells[0]
        attempts[culprit.id] = attempts.get(culprit.id, 0) + 1
        if attempts[culprit.id] >= MAX_ATTEMPTS:
            raise CellFailed(f"{culprit.label()}: its worker process died "
                             f"{MAX_ATTEMPTS} times") from None  # fmt: skip
        queue.extendleft(reversed(cells))

    def warm_up(self, the_map: Map) -> None:
        """Start every worker and load its compiled code before the first cell."""
        futures = [self._executor(slot).submit(warm_up, the_map) for slot in range(self.workers)]
        for future in futures:
            future.result()

    def pids(self) -> list[int]:
        """The process ids of the workers now alive."""
        out = []
        for executor in self._slots:
            for process in list(getattr(executor, "_processes", {}).values()):
                if process.is_alive():
                    out.append(process.pid)
        return out

    def close(self) -> None:
        executors, self._slots = self._slots, [None] * self.workers
        _stop(executors)  # all at once: the sweep ends as soon as its slowest worker

    def __enter__(self) -> LocalPool:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _start_server() -> multiprocessing.context.BaseContext:
    """The context the pool's workers start in: forked from the fork server, started
    now (it warms up while the sweep still plans), or spawned where there is none."""
    if "forkserver" not in multiprocessing.get_all_start_methods():
        return multiprocessing.get_context("spawn")
    import multiprocessing.forkserver as forkserver

    context = multiprocessing.get_context("forkserver")
    # The main module too, so that a forked worker does not import it again.
    context.set_forkserver_preload(["__main__", "hfdlab.core.pool_server"])
    sweep = lifeline.parent()
    os.environ[PARENT] = f"{sweep.pid},{int(sweep.lasting_thread)}"
    try:
        forkserver.ensure_running()  # a no-op once this process has one
    finally:
        del os.environ[PARENT]  # for the server alone, not for what this process starts
    return context


def _stop(executors: list[ProcessPoolExecutor | None]) -> None:
    """Stop executors now: a cell under way is abandoned, not waited for."""
    processes = []
    for executor in filter(None, executors):
        processes += getattr(executor, "_processes", {}).values()
        executor.shutdown(wait=False, cancel_futures=True)
    for process in processes:
        if process.is_alive():
            process.terminate()
    for process in processes:
        process.join(timeout=5)


def _scheduler_address(address: str) -> tuple[str, int]:
    """(host, port) of ``tcp://HOST:PORT``; SweepError if it is not one."""
    rest = address.removeprefix("tcp://")
    host, sep, port = rest.rpartition(":")
    host = host.strip("[]")
    if "://" in rest or not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise SweepError(f"--scheduler {address}: not tcp://HOST:PORT")
    return host, int(port)


class DaskCluster:
    """The workers of a running Dask scheduler at `address` (``tcp://HOST:PORT``)."""

    name = "dask"

    def __init__(self, address: str, timeout: float = 10.0):
        self.address = address
        host, port = _scheduler_address(address)
        # Refused or unroutable is known at once; the client would wait out its timeout.
        try:
            socket.create_connection((host, port), timeout=timeout).close()
        except OSError as exc:
            raise SweepError(f"--scheduler {address}: cannot reach the Dask scheduler "
                             f"({exc.strerror or exc})") from None  # fmt: skip
        from distributed import Client

        try:
            self.client = Client(address, timeout=timeout, set_as_default=False)
        except (OSError, TimeoutError) as exc:
            reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            raise SweepError(f"--scheduler {address}: no Dask scheduler answers there "
                             f"({reason})") from None  # fmt: skip

    def describe(self) -> str:
        workers = len(self.client.scheduler_info().get("workers", {}))
        return f"the Dask cluster at {self.address} ({workers} worker{'s' * (workers != 1)})"

    def warm_up(self, the_map: Map) -> None:
        """Load every worker's compiled code before the first cell."""
        self.client.run(warm_up, the_map)

    def pids(self) -> list[int]:
        """The process ids of the cluster's workers (on their own machines)."""
        return list(self.client.run(os.getpid).values())

    def run(self, cells: Iterable[Cell], the_map: Map,
            sessions: dict[str, tuple[int, ...]] | None = None,
            on_session: OnSession | None = None) -> Iterator[CellResult]:  # fmt: skip
        """Each cell's result as it finishes (of a cell named in `sessions`, only those).
        A cell's sessions come back with it (`on_session` is not called). The
        scheduler reruns the cell of a lost worker; one that loses several workers
        fails the sweep (KilledWorker)."""
        sessions = sessions or {}
        from distributed import as_completed

        cells = list(cells)
        map_future = self.client.scatter(the_map, broadcast=True)
        futures = [
            self.client.submit(run_cell, cell, map_future, sessions.get(cell.id),
                               key=f"hfdlab-cell-{cell.id}", pure=False, priority=-n)
            for n, cell in enumerate(cells)
        ]  # fmt: skip
        by_key = {f.key: c for f, c in zip(futures, cells, strict=True)}
        try:
            # Results gathered in batches as they come, not fetched one round trip each.
            finished = as_completed(futures, loop=self.client.loop, with_results=True,
                                    raise_errors=False)  # fmt: skip
            for future, result in finished:
                if future.status == "error":  # a cell that failed on its worker
                    cell = by_key[future.key]
                    raise CellFailed(f"{cell.label()}: {type(result).__name__}: "
                                     f"{result}")  # fmt: skip
                future.release()
                yield result
        finally:
            self.client.cancel(futures)

    def close(self) -> None:
        self.client.close()

    def __enter__(self) -> DaskCluster:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
