"""Import heavy modules in a background thread while the main thread waits on work
that does not hold the GIL.

``hfdlab train`` spends most of its wall time waiting for the training threads, which
run compiled (numba, ``nogil``) code; the statistics of the summary (core.stats, with
scipy.special's t distribution) take about a third of a second to import on a small
machine. Imported meanwhile, they are ready when the summary asks for them: the main
thread's own ``import`` waits for the one under way (the import lock) instead of
starting again, and raises its error if it failed."""

from __future__ import annotations

import importlib
import threading


def prefetch(*modules: str) -> threading.Thread:
    """Start importing `modules`, in order, in a daemon thread; return the thread."""
    thread = threading.Thread(target=_import, args=(modules,), name="prefetch", daemon=True)
    thread.start()
    return thread


def _import(modules: tuple[str, ...]) -> None:
    for name in modules:
        try:
            importlib.import_module(name)
        except Exception:  # noqa: BLE001 — the main thread's own import raises it, where it is seen
            return
