"""Tidy results (SPEC §9): one row per (algorithm, session, episode)."""

from __future__ import annotations

import csv
import io
import os
import tempfile
from pathlib import Path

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
    atomic_write(Path(path), to_csv(results).encode())


def atomic_write(path: Path, data: bytes) -> None:
    """Write `data` to `path` so that a crash leaves either the old file or the new one."""
    fd, tmp = tempfile.mkstemp(dir=path.parent or ".", prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
