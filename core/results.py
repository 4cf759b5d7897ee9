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

COLUMNS = ("algorithm", "demo_set", "session", "episode", "steps", "return", "backoffs",
           "robot_seconds", "truncated")  # fmt: skip
# The greedy evaluation's episodes: one row per (algorithm, demo_set, session,
# checkpoint, start); checkpoint is the training episode after which it ran.
EVAL_COLUMNS = ("algorithm", "demo_set", "session", "checkpoint", "start", "steps", "return",
                "backoffs", "robot_seconds", "truncated")  # fmt: skip


def _fields(record) -> tuple:
    steps, ret, backoffs, seconds, truncated = record
    return (int(steps), f"{ret:g}", int(backoffs), repr(float(seconds)),
            "true" if truncated else "false")  # fmt: skip


def rows(results: Results):
    """Demonstration sets, sessions (within their set) and episodes count from 1, as
    the paper's "1st episode" does; only the episodes that ran are listed."""
    rec = results.records
    per_set = results.experiment.sessions
    for a, name in enumerate(results.experiment.algorithms):
        for g in range(rec.shape[1]):
            for e in range(int(results.done[a, g])):
                yield (name, g // per_set + 1, g % per_set + 1, e + 1, *_fields(rec[a, g, e]))


def evaluation_rows(results: Results):
    """The greedy evaluation's episodes, at the checkpoints every run reached."""
    exp = results.experiment
    if results.evaluation is None:
        return
    for a, name in enumerate(exp.algorithms):
        for g in range(exp.runs):
            for c, checkpoint in enumerate(exp.checkpoints):
                if results.done[a, g] < checkpoint:
                    break
                for n in range(exp.eval_episodes):
                    yield (name, g // exp.sessions + 1, g % exp.sessions + 1, checkpoint, n + 1,
                           *_fields(results.evaluation[a, g, c, n]))  # fmt: skip


def to_csv(results: Results, evaluation: bool = False) -> str:
    """The tidy per-episode results (with `evaluation`: the greedy evaluation's)."""
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow(EVAL_COLUMNS if evaluation else COLUMNS)
    writer.writerows(evaluation_rows(results) if evaluation else rows(results))
    return out.getvalue()


def write_csv(results: Results, path: str | Path, evaluation: bool = False) -> None:
    """Write atomically: a temporary file beside the target, renamed over it."""
    data = to_csv(results, evaluation).encode()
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
