"""Tabs that start at once and share memory: ``hfdlab serve``'s pool of tab processes.

A fresh tab process spends seconds importing Textual, numba and hfdlab and loading the
compiled kernels, and then holds all of it on its own. Instead the server starts, at
launch, one *fork server*: a process that has done all of that once, single-threaded,
and forks one child per tab on request. A child shares the fork server's pages
copy-on-write; its own memory is what its app builds.

The server and the fork server talk over a unix socketpair (SOCK_SEQPACKET: one JSON
message a packet). A request to start a tab carries its command line (``python -m
hfdlab.tui.tab ...`` or ``... hfdlab.tui.class_tab ...``, only those), the environment
textual-serve gives a tab's app, and the tab's three pipes (``socket.send_fds``); the
child puts them on 0, 1 and 2, takes the environment, re-seeds what is random and runs
the tab's ``main``. The fork server answers with the child's pid, and with its exit
status when it has reaped it; it also signals its children for the server, so that no
pid it has reaped is ever signalled. On the server's side a :class:`PoolProcess` stands
for the child as asyncio's Process does for a fresh one (stdin, stdout, stderr, pid,
returncode, wait, terminate, kill).

Lifelines: the fork server ends with the server (the kernel's parent-death signal, and a
look at its parent every WATCH seconds); a child ends with the fork server, its parent
(tab.follow_the_server), so with the server too. If the fork server dies, its tabs end
with it, the server says so in one line and starts another. A tab waits for the fork
server to be ready (a few seconds; the first compile of a cold numba cache, under a
minute) for at most READY_WAIT seconds; after that, and after MAX_RESTARTS, it starts
as a fresh process.

Textual reads some settings (its driver, frame rate, colours) from the environment at
import: the fork server is started with the environment every tab gets, and a tab whose
environment differs in more than its size starts as a fresh process.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import json
import os
import select
import shlex
import signal
import socket
import subprocess
import sys
import threading
from collections.abc import Callable

from hfdlab.core import lifeline

WATCH = 0.5  # seconds between the fork server's looks at the server
MAX_RESTARTS = 5  # fork servers started again after dying, before tabs start fresh
READY_WAIT = 180.0  # seconds a tab waits for the fork server to be ready
PER_TAB = ("COLUMNS", "ROWS")  # what may differ between a tab's environment and the pool's
ENTRIES = ("hfdlab.tui.tab", "hfdlab.tui.class_tab")  # the modules a child may run
PACKET = 1 << 20  # the largest request (an environment is a few KiB)
TAIL = 4096  # bytes of the fork server's standard error kept for its one line


class PoolProcess:
    """A tab's app forked by the pool, as textual-serve and the server use a process."""

    def __init__(self, pool: TabPool, pid: int, stdin: asyncio.StreamWriter,
                 stdout: asyncio.StreamReader, stderr: asyncio.StreamReader):  # fmt: skip
        self.pool = pool
        self.pid = pid
        self.stdin, self.stdout, self.stderr = stdin, stdout, stderr
        self.returncode: int | None = None
        self.lost = False  # its fork server died before it: its status is unknown
        self._done = asyncio.Event()

    async def wait(self) -> int | None:
        await self._done.wait()
        return self.returncode

    def send_signal(self, signum: int) -> None:
        if self._done.is_set():
            return
        if self.lost:  # reparented, not reaped by the pool: signalled directly
            with contextlib.suppress(ProcessLookupError):
                os.kill(self.pid, signum)
        else:
            self.pool._signal(self.pid, signum)

    def terminate(self) -> None:
        self.send_signal(signal.SIGTERM)

    def kill(self) -> None:
        self.send_signal(signal.SIGKILL)

    def _ended(self, code: int | None) -> None:
        self.returncode = code
        self.stdin.close()
        self._done.set()

    async def _outlive(self) -> None:
        """Its fork server died (the child got SIGTERM from it): done once it is gone."""
        self.lost = True
        while not _gone(self.pid):
            await asyncio.sleep(0.1)
        self._ended(None)


def _gone(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    try:
        with open(f"/proc/{pid}/stat", "rb") as stat:  # a zombie, not reaped by us
            return stat.read().rsplit(b")", 1)[1].split()[0] == b"Z"
    except (OSError, IndexError):
        return True


class _WritePipe(asyncio.streams.FlowControlMixin, asyncio.Protocol):
    """A tab's stdin: writes with flow control (StreamWriter.drain)."""


class TabPool:
    """The server's side of the pool: starts the fork server (again, if it dies), and
    forks tabs from it. `say` prints one line on the server's console."""

    def __init__(self, say: Callable[[str], None], environment: dict[str, str]):
        self.say = say
        self.environment = environment
        self.restarts = 0
        self.forked = 0  # tabs forked so far
        self.process: asyncio.subprocess.Process | None = None
        self._sock: socket.socket | None = None
        self._ready: asyncio.Future | None = None
        self._reader: asyncio.Task | None = None
        self._starting: dict[int, asyncio.Future] = {}
        self._children: dict[int, PoolProcess] = {}
        self._next = 0
        self._closing = False
        self._errors = bytearray()
        self._ended_early: dict[int, int] = {}  # pid: status, reaped before its reply

    async def start(self) -> None:
        """Start the fork server; it is ready once its imports and kernels are loaded
        (tabs asked for meanwhile wait for it)."""
        loop = asyncio.get_running_loop()
        ours, its = socket.socketpair(socket.AF_UNIX, socket.SOCK_SEQPACKET)
        ours.setblocking(False)
        # One thread of BLAS: the fork server must fork with no thread but its own.
        env = {**self.environment, "OPENBLAS_NUM_THREADS": "1"}
        try:
            self.process = await asyncio.create_subprocess_exec(
                sys.executable, "-m", "hfdlab.tui.forkserver", f"--server-pid={os.getpid()}",
                f"--socket-fd={its.fileno()}", pass_fds=(its.fileno(),), env=env,
                stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                stderr=subprocess.PIPE)  # fmt: skip
        finally:
            its.close()
        self._sock = ours
        self._errors = bytearray()
        self._ready = loop.create_future()
        self._reader = loop.create_task(self._read())

    async def spawn(self, argv: list[str], environment: dict[str, str]) -> PoolProcess | None:
        """A tab forked from the pool, running `argv` (``python -m MODULE ARGS``) in
        `environment`; None if the pool cannot start it (the caller starts a fresh
        process): it is gone for good, died meanwhile, or the tab is not one of its."""
        if (self._ready is None or len(argv) < 3 or argv[1] != "-m" or argv[2] not in ENTRIES
                or not self._same(environment)):  # fmt: skip
            return None
        try:
            if not await asyncio.wait_for(asyncio.shield(self._ready), READY_WAIT):
                return None
        except TimeoutError:
            return None
        loop = asyncio.get_running_loop()
        (in_r, in_w), (out_r, out_w), (err_r, err_w) = os.pipe(), os.pipe(), os.pipe()
        self._next += 1
        ident = self._next
        answer = loop.create_future()
        self._starting[ident] = answer
        request = {"id": ident, "argv": argv, "env": environment, "cwd": os.getcwd()}
        try:
            await self._send(json.dumps(request).encode(), [in_r, out_w, err_w])
        except OSError:
            self._starting.pop(ident, None)
            for fd in (in_w, out_r, err_r):
                os.close(fd)
            return None
        finally:
            for fd in (in_r, out_w, err_w):
                os.close(fd)
        try:
            reply = await answer
        except asyncio.CancelledError:  # the page left: the child's stdin ends, so does it
            reply = None
            raise
        finally:
            if reply is None or "pid" not in reply:
                for fd in (in_w, out_r, err_r):
                    os.close(fd)
        if reply is None or "pid" not in reply:
            if reply is not None:
                self.say(f"the tab pool could not start a tab ({reply.get('error')}): "
                         "it starts as a fresh process")  # fmt: skip
            return None
        try:
            stdout, stderr = asyncio.StreamReader(), asyncio.StreamReader()
            await loop.connect_read_pipe(lambda: asyncio.StreamReaderProtocol(stdout),
                                         os.fdopen(out_r, "rb", 0))  # fmt: skip
            await loop.connect_read_pipe(lambda: asyncio.StreamReaderProtocol(stderr),
                                         os.fdopen(err_r, "rb", 0))  # fmt: skip
            pipe = os.fdopen(in_w, "wb", 0)
            transport, protocol = await loop.connect_write_pipe(_WritePipe, pipe)
        except BaseException:  # cancelled (the page left): no one would end that tab
            self._signal(reply["pid"], signal.SIGKILL)
            raise
        stdin = asyncio.StreamWriter(transport, protocol, None, loop)
        process = PoolProcess(self, reply["pid"], stdin, stdout, stderr)
        self.forked += 1
        if reply["pid"] in self._ended_early:
            process._ended(self._ended_early.pop(reply["pid"]))
        else:
            self._children[reply["pid"]] = process
        return process

    def _same(self, environment: dict[str, str]) -> bool:
        mine = {k: v for k, v in self.environment.items() if k not in PER_TAB}
        return mine == {k: v for k, v in environment.items() if k not in PER_TAB}

    async def _send(self, data: bytes, fds: list[int]) -> None:
        loop = asyncio.get_running_loop()
        while True:
            try:
                socket.send_fds(self._sock, [data], fds)
                return
            except BlockingIOError:
                writable = loop.create_future()
                loop.add_writer(self._sock, writable.set_result, None)
                try:
                    await writable
                finally:
                    loop.remove_writer(self._sock)

    def _signal(self, pid: int, signum: int) -> None:
        with contextlib.suppress(OSError):
            self._sock.send(json.dumps({"signal": signum, "pid": pid}).encode())

    async def _read(self) -> None:
        """The fork server's answers, until it ends; then what it leaves is settled."""
        loop = asyncio.get_running_loop()
        errors = loop.create_task(self._keep_errors(self.process.stderr))
        try:
            while data := await loop.sock_recv(self._sock, PACKET):
                message = json.loads(data)
                if "ready" in message:
                    self._ready.set_result(True)
                elif "id" in message:
                    answer = self._starting.pop(message["id"], None)
                    if answer is not None and not answer.done():
                        answer.set_result(message)
                elif "exited" in message:
                    pid, code = message["exited"], message["status"]
                    child = self._children.pop(pid, None)
                    if child is not None:
                        child._ended(code)
                    else:  # reaped before its spawn reply was handled
                        self._ended_early[pid] = code
        except (OSError, ValueError):
            pass
        await self._lost(errors)

    async def _keep_errors(self, stream: asyncio.StreamReader) -> None:
        while chunk := await stream.read(65536):
            self._errors += chunk
            del self._errors[:-TAIL]

    async def _lost(self, errors: asyncio.Task) -> None:
        """The fork server ended: tabs waiting for it start fresh, its tabs end (it was
        their parent), and unless the server is stopping another is started."""
        if not self._ready.done():
            self._ready.set_result(False)
        for answer in self._starting.values():
            if not answer.done():
                answer.set_result(None)
        self._starting.clear()
        children, self._children = list(self._children.values()), {}
        for child in children:
            asyncio.get_running_loop().create_task(child._outlive())
        self._sock.close()
        with contextlib.suppress(TimeoutError):
            await asyncio.wait_for(self.process.wait(), 5.0)
        with contextlib.suppress(TimeoutError):
            await asyncio.wait_for(errors, 1.0)
        if self._closing:
            return
        code = self.process.returncode
        text = self._errors.decode("utf-8", "replace").strip().splitlines()
        why = f"exit status {code}" if code is None or code >= 0 else \
            f"ended by {signal.Signals(-code).name}"  # fmt: skip
        if text:
            from .safe_text import printable

            why += f": {printable(text[-1])[:200]}"
        line = f"the tab pool ended ({why})"
        if children:
            line += f"; the tabs it started end with it ({len(children)})"
        if self.restarts < MAX_RESTARTS:
            self.restarts += 1
            self.say(line + "; starting another")
            try:
                await self.start()
            except OSError as exc:
                self._ready = None
                self.say(f"the tab pool cannot start ({exc}): tabs start as fresh processes")
        else:
            self._ready = None
            self.say(line + "; tabs start as fresh processes from now on")

    async def close(self) -> None:
        """End the fork server (the server is stopping: its tabs have ended)."""
        self._closing = True
        if self.process is not None and self.process.returncode is None:
            with contextlib.suppress(ProcessLookupError):
                self.process.terminate()
            try:
                await asyncio.wait_for(self.process.wait(), 5.0)
            except TimeoutError:
                with contextlib.suppress(ProcessLookupError):
                    self.process.kill()
                await self.process.wait()
        if self._reader is not None:
            with contextlib.suppress(Exception):
                await asyncio.wait_for(self._reader, 5.0)


# -- the fork server ------------------------------------------------------------------


def _preload() -> dict[str, Callable[[list[str]], int]]:
    """Everything a tab imports, and the compiled kernels in memory, once for all tabs."""
    import gc
    import importlib
    import pkgutil

    import setproctitle
    import textual.drivers.web_driver  # noqa: F401 (the driver every tab runs)

    from hfdlab.core import warm

    from . import class_tab, screens, tab, widgets

    for package in (screens, widgets):
        for module in pkgutil.iter_modules(package.__path__):
            importlib.import_module(f"{package.__name__}.{module.name}")
    warm.compile_everything()
    # setproctitle finds the room for a title in the environment as it was at start:
    # taken now, before a child replaces its environment.
    setproctitle.setproctitle(shlex.join(sys.orig_argv))
    # What the imports left is shared: the collector must not write to those pages (a
    # child's collection would otherwise copy every one of them).
    gc.collect()
    gc.freeze()
    return {"hfdlab.tui.tab": tab.main, "hfdlab.tui.class_tab": class_tab.main}


def _threads() -> int:
    try:
        return len(os.listdir("/proc/self/task"))
    except OSError:
        return threading.active_count()


def _serve(sock: socket.socket, server_pid: int) -> tuple[dict, list[int]] | None:
    """Fork a child per request until the server is gone (None). In a child, returns
    its request and its three descriptors."""
    wake_r, wake_w = os.pipe()
    os.set_blocking(wake_w, False)
    signal.set_wakeup_fd(wake_w)
    signal.signal(signal.SIGCHLD, lambda *_: None)
    children: set[int] = set()
    while os.getppid() == server_pid:
        ready, _, _ = select.select([sock, wake_r], [], [], WATCH)
        if wake_r in ready:
            os.read(wake_r, 4096)
        _reap(sock, children)
        if sock not in ready:
            continue
        try:
            data, fds, _, _ = socket.recv_fds(sock, PACKET, 3)
        except OSError:
            return None
        if not data:
            return None  # the server closed its end
        message = json.loads(data)
        if "signal" in message:
            if message["pid"] in children:  # not reaped yet: the pid is still that tab
                with contextlib.suppress(ProcessLookupError):
                    os.kill(message["pid"], message["signal"])
            continue
        if len(fds) != 3:
            for fd in fds:
                os.close(fd)
            sock.send(json.dumps({"id": message["id"], "error": "no pipes"}).encode())
            continue
        if (threads := threading.active_count()) != 1 or _threads() != 1:
            # A fork copies one thread: a lock another held would be held for ever.
            sys.exit(f"the tab pool has {max(threads, _threads())} threads and cannot "
                     "fork safely")  # fmt: skip
        sys.stdout.flush()
        sys.stderr.flush()
        pid = os.fork()
        if pid == 0:
            signal.set_wakeup_fd(-1)
            signal.signal(signal.SIGCHLD, signal.SIG_DFL)
            for fd in (wake_r, wake_w):
                os.close(fd)
            sock.close()
            return message, fds
        for fd in fds:
            os.close(fd)
        children.add(pid)
        sock.send(json.dumps({"id": message["id"], "pid": pid}).encode())
    return None


def _reap(sock: socket.socket, children: set[int]) -> None:
    while children:
        try:
            pid, status = os.waitpid(-1, os.WNOHANG)
        except ChildProcessError:
            return
        if pid == 0:
            return
        children.discard(pid)
        message = {"exited": pid, "status": os.waitstatus_to_exitcode(status)}
        with contextlib.suppress(OSError):
            sock.send(json.dumps(message).encode())


def _become(message: dict, fds: list[int], pool_pid: int, server_pid: int,
            entries: dict[str, Callable[[list[str]], int]]) -> int:  # fmt: skip
    """In a forked child: become the tab `message` asks for, and run it."""
    import numpy as np
    import setproctitle

    from . import tab

    for target, fd in enumerate(fds):
        os.dup2(fd, target)
        os.close(fd)
    os.environ.clear()
    os.environ.update(message["env"])
    os.chdir(message["cwd"])
    signal.signal(signal.SIGINT, signal.default_int_handler)
    argv = message["argv"]
    sys.argv = [argv[2], *argv[3:]]
    setproctitle.setproctitle(shlex.join(argv))  # ps and the tests see the tab's command
    # Each tab its own random state: the fork copied the pool's. Python's `random`
    # re-seeds itself in a forked child; numpy's global generator does not. (The lab
    # seeds its own generators from the tab's seed.)
    np.random.seed()
    tab.forked_by(pool_pid, server_pid)
    return entries[argv[2]](argv[3:])


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="hfdlab-forkserver", description=__doc__)
    parser.add_argument("--server-pid", type=int, required=True, metavar="PID")
    parser.add_argument("--socket-fd", type=int, required=True, metavar="FD")
    args = parser.parse_args(argv)
    # Ctrl+C in the lecturer's terminal reaches every process of its group: the server
    # ends the pool when its tabs have ended.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if not lifeline.arm(lifeline.Parent(args.server_pid, lasting_thread=True)):
        return 1
    sock = socket.socket(fileno=args.socket_fd)
    entries = _preload()
    pool_pid = os.getpid()
    sock.send(json.dumps({"ready": pool_pid}).encode())
    got = _serve(sock, args.server_pid)
    if got is None:
        return 0
    return _become(*got, pool_pid, args.server_pid, entries)


if __name__ == "__main__":
    sys.exit(main())
