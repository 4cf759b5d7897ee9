"""Tidy results (SPEC §9): one row per (algorithm, session, episode)."""

from __future__ import annotations

import csv
import io
import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, BinaryIO

if TYPE_CHECKING:
    from .experiment import Results

COLUMNS = ("algorithm", "session", "episode", "steps", "return", "backoffs", "robot_seconds",
           "truncated")  # fmt: skip


def rows(results: Results):
    """Sessions and episodes count from 1, as the paper's "1st episode" does; only
    the episodes that ran are listed."""
    rec = results.records
    for a, name in enumerate(results.experiment.algorithms):
        for s in range(rec.shape[1]):
            for e in range(int(results.done[a, s])):
                steps, ret, backoffs, seconds, truncated = rec[a, s, e]
                yield (name, s + 1, e + 1, int(steps), f"{ret:g}", int(backoffs),
                       repr(float(seconds)), "true" if truncated else "false")  # fmt: skip


def to_csv(results: Results) -> str:
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow(COLUMNS)
    writer.writerows(rows(results))
    return out.getvalue()


def write_csv(results: Results, path: str | Path) -> None:
    """Write atomically: a temporary file beside the target, renamed over it."""
    data = to_csv(results).encode()
    atomic_write(Path(path), lambda f: f.write(data))


def atomic_write(path: Path, write: Callable[[BinaryIO], object]) -> None:
    """Call `write` on a temporary file beside `path`, flush and sync it, then rename
    it over `path`: a crash leaves either the old file or the new one, never half of
    one. The new file keeps the old one's permissions (or the umask's)."""
    folder = path.parent if str(path.parent) else Path(".")
    fd, tmp = tempfile.mkstemp(dir=folder, prefix=f".{path.name}.", suffix=".partial")
    try:
        os.chmod(tmp, _mode_for(path))
        with os.fdopen(fd, "wb") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    try:  # make the rename itself durable
        dir_fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(dir_fd)
    except OSError:
        pass
    finally:
        os.close(dir_fd)


def _mode_for(path: Path) -> int:
    """The old file's permissions, or those a new file gets (mkstemp makes 0600)."""
    try:
        return path.stat().st_mode & 0o777
    except OSError:
        mask = os.umask(0)
        os.umask(mask)
        return 0o666 & ~mask
