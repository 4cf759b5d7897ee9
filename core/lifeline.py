"""A child process of hfdlab ends with the process that started it, however that one
ended (SIGKILL included) and at whatever moment, even before the child was ready.

One helper for every kind of child (issue 28): the sweep's pool workers, ``hfdlab
serve``'s tabs, and any pool or server that starts processes of its own. The parent
passes :func:`parent` to the child; the child calls :func:`hold` first thing:

    # in the parent, in the thread that starts the child:
    ProcessPoolExecutor(n, mp_context=multiprocessing.get_context("spawn"),
                        initializer=lifeline.hold, initargs=(lifeline.parent(),))
    multiprocessing.get_context("spawn").Process(target=work, args=(lifeline.parent(), ...))
    #   ... and `work` calls lifeline.hold(its_parent) before anything else

    # a child started as a command line gets the pid as a flag, and rebuilds it
    # (lasting_thread=True when the parent starts it from its main thread):
    lifeline.hold(lifeline.Parent(args.parent_pid, lasting_thread=True), signal.SIGTERM)

The pid must be the child's own parent (a shell in between must ``exec`` it), and
:func:`hold` is called from the child's main thread (the kernel keeps the request per
thread).

How the child learns that its parent is gone, three ways at once:

- on Linux, ``prctl(PR_SET_PDEATHSIG)``: the kernel signals the child the instant its
  parent dies. The kernel's "parent" is the *thread* that started the child, so this
  is armed only when that thread lasts as long as the process (the main thread does;
  a pool started from a worker thread that ends would otherwise lose its workers);
- the race that prctl leaves open (the parent died before the child got to it: the
  child has already been handed to another process and no signal will come) is closed
  by comparing ``os.getppid()`` with the pid the parent passed, just after;
- a daemon thread keeps comparing (every WATCH seconds), for the children whose
  starting thread may end first and for systems without prctl.

The child is sent `signum` (SIGKILL by default: a worker has nothing to tidy up; a
program with something to save asks for SIGTERM and handles it), and if it is still
there `grace` seconds later it ends with ``os._exit``.

This module imports nothing heavy (a child calls it before its own imports).
"""

from __future__ import annotations

import os
import signal
import sys
import threading
import time
from typing import NamedTuple

WATCH = 0.5  # seconds between the watching thread's looks at the parent
GRACE = 5.0  # seconds a child that was signalled has to end by itself
PR_SET_PDEATHSIG = 1  # <linux/prctl.h>
KILL = getattr(signal, "SIGKILL", signal.SIGTERM)  # Windows has no SIGKILL


class Parent(NamedTuple):
    """Who a child must not outlive: the pid of the process that starts it, and whether
    the thread that starts it lasts as long as that process."""

    pid: int
    lasting_thread: bool


def parent() -> Parent:
    """This process as the parent of a child about to be started from this thread."""
    return Parent(os.getpid(), threading.current_thread() is threading.main_thread())


def hold(of: Parent, signum: int = KILL, grace: float = GRACE) -> None:
    """In a child, first thing: from now on this process ends when `of` is gone (is no
    longer its parent): it gets `signum`, then ``os._exit(1)`` after `grace` seconds.
    If the parent is gone already, that starts at once."""
    armed = of.lasting_thread and _arm(signum)
    if os.getppid() != of.pid:  # it died before prctl: no signal will ever come
        _end(signum, grace)
        return

    def watch() -> None:
        while os.getppid() == of.pid:
            time.sleep(WATCH)
        # Armed, the kernel has sent the signal already, at the moment of the death.
        _end(None if armed else signum, grace)

    threading.Thread(target=watch, name="lifeline", daemon=True).start()


def arm(of: Parent, signum: int = KILL) -> bool:
    """The kernel's part of :func:`hold` alone, with no thread: for a process that
    must stay single-threaded (a fork server), which then compares ``os.getppid()``
    with ``of.pid`` itself, now and then. False if `of` is gone already (this process
    should end), else True (armed where the system can)."""
    if of.lasting_thread:
        _arm(signum)
    return os.getppid() == of.pid


def _arm(signum: int) -> bool:
    """Ask the kernel for `signum` when the parent dies; False where it cannot."""
    if not sys.platform.startswith("linux"):
        return False
    import ctypes

    try:
        libc = ctypes.CDLL(None, use_errno=True)
        return libc.prctl(PR_SET_PDEATHSIG, signum, 0, 0, 0) == 0
    except (OSError, AttributeError):
        return False


def _end(signum: int | None, grace: float) -> None:
    if signum is not None:
        os.kill(os.getpid(), signum)  # SIGKILL, or SIGTERM unhandled: ends here
    timer = threading.Timer(grace, os._exit, args=(1,))
    timer.daemon = True
    timer.start()
