"""Tools for the hostile-input tests: crafting session archives, running the command
line in a subprocess under a memory limit and a timeout, and seeing that nothing on
disk changed."""

from __future__ import annotations

import io
import json
import os
import resource
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np

GIB = 2**30
# What one hfdlab process may take here (numba and scipy included): far below what
# reading /dev/zero or allocating a 100,000,000-step path for every job would need.
MEMORY_LIMIT = 4 * GIB


def rewrite(src: Path, dst: Path, change=None, drop=(), add=None, duplicate=()) -> Path:
    """Copy a session archive, changing members: change(name, bytes) -> bytes; `add`
    holds new members, `duplicate` names members written a second time."""
    import warnings

    with (zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w", zipfile.ZIP_DEFLATED) as zout,
          warnings.catch_warnings()):  # fmt: skip
        warnings.simplefilter("ignore")  # zipfile warns of the duplicate names we write
        for info in zin.infolist():
            if info.filename in drop:
                continue
            data = zin.read(info)
            if change:
                data = change(info.filename, data)
            zout.writestr(info.filename, data)
            if info.filename in duplicate:
                zout.writestr(info.filename, data)
        for name, data in (add or {}).items():
            zout.writestr(name, data)
            if name in duplicate:
                zout.writestr(name, data)
    return dst


def manifest_edit(edit):
    """A `change` for :func:`rewrite` that edits the manifest as a dict."""

    def change(name, data):
        if name != "manifest.json":
            return data
        m = json.loads(data)
        edit(m)
        return json.dumps(m).encode()

    return change


def member_swap(member: str, array: np.ndarray):
    """A `change` for :func:`rewrite` that replaces one .npy member."""

    def change(name, data):
        if name != member:
            return data
        buffer = io.BytesIO()
        np.save(buffer, array, allow_pickle=False)
        return buffer.getvalue()

    return change


def snapshot(*folders: Path) -> dict:
    """Every entry under `folders` (not following links): kind, size, mtime, target."""
    seen = {}
    for folder in folders:
        for root, dirs, files in os.walk(folder):
            for name in dirs + files:
                p = os.path.join(root, name)
                st = os.lstat(p)
                link = os.readlink(p) if os.path.islink(p) else None
                seen[p] = (st.st_mode, st.st_size, st.st_mtime_ns, link)
    return seen


def _limit(memory: int):
    def apply():
        resource.setrlimit(resource.RLIMIT_AS, (memory, memory))

    return apply


def hfdlab(*argv: str, memory: int = MEMORY_LIMIT, timeout: float = 120,
           **popen) -> subprocess.CompletedProcess:  # fmt: skip
    """`hfdlab ARGV` in a subprocess with at most `memory` bytes of address space; a
    run past `timeout` seconds fails the test (subprocess.TimeoutExpired)."""
    return subprocess.run([sys.executable, "-m", "hfdlab.tui.cli", *argv], capture_output=True,
                          text=True, timeout=timeout, preexec_fn=_limit(memory), **popen)


_DRIVER = r"""
import contextlib, io, json, signal, sys
from hfdlab.tui.cli import main

class Hung(Exception):
    pass

def alarm(signum, frame):
    raise Hung()

signal.signal(signal.SIGALRM, alarm)
out = []
for argv in json.loads(sys.argv[1]):
    err = io.StringIO()
    signal.alarm(int(sys.argv[2]))
    try:
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
            code = main(argv)
    except Hung:
        code = "hung"
    except MemoryError:
        code = "out of memory"
    finally:
        signal.alarm(0)
    out.append([code, err.getvalue()])
print(json.dumps(out))
"""


def hfdlab_many(argvs: list[list[str]], memory: int = MEMORY_LIMIT, each: int = 30,
                timeout: float = 300) -> list[tuple[object, str]]:  # fmt: skip
    """Run main(argv) for each argv in one subprocess (one start-up for them all), under
    a memory limit, each one stopped as "hung" after `each` seconds: [(exit status or
    "hung" or "out of memory", stderr)]."""
    done = subprocess.run([sys.executable, "-c", _DRIVER, json.dumps(argvs), str(each)],
                          capture_output=True, text=True, timeout=timeout,
                          preexec_fn=_limit(memory))  # fmt: skip
    assert done.returncode == 0, done.stderr
    return [tuple(item) for item in json.loads(done.stdout)]


def one_line(err: str) -> str:
    """The one line of an error on stderr, checked to be one line, no traceback."""
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert "Traceback" not in err
    return lines[0]
