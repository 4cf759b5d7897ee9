"""Where numba keeps the compiled kernels: a folder named by the sources they were
compiled from. Light: it imports no numba (``make``'s warm-up check runs it).

numba's own cache (``cache=True``) is keyed by the stamp of the one file that defines
a function; a change to a function or a constant it uses from another file goes
unnoticed, and the old machine code keeps running (numba's documented limitation).
So the cache lives in a folder named after a hash of every file the kernels are built
from (all of ``sim/``, and the modules of ``core/`` that compile code, with what they
import from ``core/``): a ``git pull`` that leaves them alone keeps the cache warm,
one that changes any of them compiles afresh, never stale. :mod:`hfdlab.sim.compiled`
sets ``NUMBA_CACHE_DIR`` from here (unless the user has set it) before numba is first
imported; child processes inherit it.
"""

from __future__ import annotations

import hashlib
import os
import re
from pathlib import Path

_SIM = Path(__file__).resolve().parent
_CORE = _SIM.parent / "core"
_COMPILES = re.compile(rb"\bnjit\b|\bhot_loop\b")
_CORE_IMPORT = re.compile(rb"^from (?:\.|hfdlab\.core\.)(\w+) import", re.MULTILINE)
KEEP = 3  # cache folders of other sources kept (a branch switched back and forth)


def kernel_sources() -> list[Path]:
    """The files the compiled code is built from, in a fixed order."""
    files = set(_SIM.rglob("*.py"))
    for path in _CORE.glob("*.py"):
        text = path.read_bytes()
        if _COMPILES.search(text):
            files.add(path)
            files.update(p for name in _CORE_IMPORT.findall(text)
                         if (p := _CORE / f"{name.decode()}.py").exists())
    return sorted(files)


def sources_hash() -> str:
    digest = hashlib.blake2b(digest_size=8)
    for path in kernel_sources():
        digest.update(path.relative_to(_SIM.parent).as_posix().encode() + b"\0")
        digest.update(path.read_bytes())
    return digest.hexdigest()


def _base() -> Path:
    """In the package's own ``__pycache__`` where that is writable (as numba's default
    is), else in the user's cache folder."""
    here = _SIM / "__pycache__"
    try:
        here.mkdir(exist_ok=True)
        if os.access(here, os.W_OK):
            return here
    except OSError:
        pass
    home = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(home, "hfdlab")


def cache_dir() -> Path:
    return _base() / f"numba-{sources_hash()}"


def configure() -> None:
    """Point numba at the cache of these sources (before numba is imported)."""
    if not os.environ.get("NUMBA_CACHE_DIR"):
        os.environ["NUMBA_CACHE_DIR"] = str(cache_dir())


def prune() -> None:
    """Remove the caches of other sources but the `KEEP` most recently used."""
    import shutil

    current = Path(os.environ.get("NUMBA_CACHE_DIR") or cache_dir())
    others = sorted((p for p in current.parent.glob("numba-*") if p != current),
                    key=lambda p: p.stat().st_mtime, reverse=True)
    for old in others[KEEP:]:
        shutil.rmtree(old, ignore_errors=True)

