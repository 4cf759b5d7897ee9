"""The local pool's fork server: one process that loads the compiled engine once, from
which every worker of the pool is forked, warm (:class:`~hfdlab.core.executors.LocalPool`).

multiprocessing's ``forkserver`` start method imports this module in the server, at its
start, before it forks any worker (``set_forkserver_preload``): here the server ties
itself to the sweep with :func:`.lifeline.arm`, which starts no thread (the sweep's pid
and whether its starting thread lasts come in :data:`PARENT`, which LocalPool sets only
while it starts the server), and loads the compiled engine on the built-in lab. A
worker forked from it then starts in milliseconds instead of paying numba's import and
the engine's loading (≈ 1.5 s of CPU each), and holds a lifeline to the server
(:func:`server`): the sweep's death ends the server, and the server's its workers.

Imported anywhere else (PARENT unset), it does nothing.
"""

from __future__ import annotations

import os
import signal

from . import lifeline

PARENT = "HFDLAB_POOL_PARENT"  # "pid,lasting": lifeline.Parent of the sweep, for the server

_SERVER: int | None = None  # in the server and in the workers forked from it: its pid


def server() -> lifeline.Parent | None:
    """In a worker forked from the server: the server, as its lifeline's parent."""
    if _SERVER is None or os.getpid() == _SERVER:
        return None
    return lifeline.Parent(_SERVER, lasting_thread=True)  # forked by its main thread


def _serve() -> None:
    global _SERVER
    pid, _, lasting = os.environ.pop(PARENT, "").partition(",")
    if not pid.isdigit():
        return
    # Ctrl-C reaches the whole process group: the sweep stops its pool itself.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    # No watching thread here: a process that forks must stay single-threaded. The
    # kernel ends it with the sweep (where it can), and multiprocessing's fork server
    # ends by itself once the sweep's end closes the pipe it listens on.
    if not lifeline.arm(lifeline.Parent(int(pid), lasting == "1")):
        os._exit(1)  # the sweep is gone already
    _SERVER = os.getpid()
    try:
        from hfdlab.sim.maps import load_map

        from .sweep import warm_up

        warm_up(load_map(None))
    except Exception:  # noqa: BLE001 — each worker warms up on its own map and says what failed
        pass


_serve()
