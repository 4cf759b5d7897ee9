"""Autosaves: the app's session kept on disk as it changes, so that a crash, a killed
process or a lost SSH connection loses no demonstration.

Each running app writes its own file, ``autosave-<time>-<pid>.hfd`` in one folder (the
user's data folder, ``~/.local/share/hfdlab/autosave`` on Linux, or
``$HFDLAB_AUTOSAVE``), with :func:`hfdlab.saves.session.save_session` (atomic: a kill
mid-write leaves the previous autosave), and holds an exclusive lock on its
``.lock`` beside it while it runs. The kernel drops the lock when the process ends,
however it ends, so an autosave whose lock can be taken is an orphan: its app is
gone, and the next app offers to restore it (:func:`orphans`), holding the lock
meanwhile so that no other app offers it too. Two apps at once never write the same
file.
"""

from __future__ import annotations

import fcntl
import os
import threading
import time
from dataclasses import dataclass
from pathlib import Path

from .session import Session, save_session

ENV = "HFDLAB_AUTOSAVE"  # a folder, or "off"
PREFIX = "autosave-"
STALE_LOCK = 60.0  # seconds: a lock without its autosave, older than this, is left over


def default_folder() -> Path | None:
    """Where the app autosaves: $HFDLAB_AUTOSAVE, or the user's data folder; None when
    $HFDLAB_AUTOSAVE is "off"."""
    chosen = os.environ.get(ENV, "")
    if chosen.lower() in ("off", "no", "0", "false"):
        return None
    if chosen:
        return Path(chosen).expanduser()
    from platformdirs import user_data_dir

    return Path(user_data_dir("hfdlab", appauthor=False)) / "autosave"


def _lock(path: Path) -> int | None:
    """An open descriptor holding an exclusive lock on `path` (created if missing), or
    None if another process holds it."""
    fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o600)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        os.close(fd)
        return None
    except BaseException:
        os.close(fd)
        raise
    return fd


def _unlink(path: Path) -> None:
    path.unlink(missing_ok=True)


class Autosave:
    """This process's autosave: a file of its own and the lock that says it is alive.

    `write(session, generation)` saves a snapshot unless a newer one (a higher
    generation) is already on disk: a worker and a last write at exit may race."""

    def __init__(self, folder: Path):
        folder.mkdir(parents=True, exist_ok=True, mode=0o700)
        stamp = time.strftime("%Y%m%d-%H%M%S")
        for n in range(100):
            stem = f"{PREFIX}{stamp}-{os.getpid()}" + (f"-{n}" if n else "")
            if not (folder / f"{stem}.hfd").exists() and not (folder / f"{stem}.lock").exists():
                break
        self.folder = folder
        self.path = folder / f"{stem}.hfd"
        self.lock_path = folder / f"{stem}.lock"
        fd = _lock(self.lock_path)
        if fd is None:
            raise OSError(f"{self.lock_path}: locked by another process")
        self._fd: int | None = fd
        self._write_lock = threading.Lock()
        self.written = 0  # the generation on disk (0: none)

    @property
    def exists(self) -> bool:
        return self.path.exists()

    def write(self, session: Session, generation: int) -> bool:
        """Save `session` (of this `generation`) unless a newer one is on disk; True if
        it was written. OSError (a SessionError too) if it cannot be."""
        with self._write_lock:
            if generation <= self.written:
                return False
            save_session(self.path, session)
            self.written = generation
            return True

    def remove(self, generation: int) -> None:
        """Nothing is unsaved as of `generation`: the file goes (a later write brings it
        back)."""
        with self._write_lock:
            if generation >= self.written:
                _unlink(self.path)
                self.written = generation

    def close(self, keep: bool) -> None:
        """The app ends: keep the file (for the next start to offer) or remove it; the
        lock goes either way."""
        if not keep:
            _unlink(self.path)
        if self._fd is not None:
            if not keep or not self.exists:
                _unlink(self.lock_path)
            os.close(self._fd)
            self._fd = None


@dataclass
class Orphan:
    """An autosave whose app is gone; this process holds its lock until `release` or
    `discard`."""

    path: Path
    modified: float  # seconds since the epoch
    _fd: int | None

    def release(self) -> None:
        """Leave it for a later start."""
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None

    def discard(self) -> None:
        """Delete it (and its lock)."""
        _unlink(self.path)
        _unlink(self.path.with_suffix(".lock"))
        self.release()


def orphans(folder: Path | None) -> list[Orphan]:
    """The autosaves in `folder` whose app has ended, newest first, each locked for this
    process; a lock left without its autosave is removed."""
    if folder is None or not folder.is_dir():
        return []
    found = []
    for lock in sorted(folder.glob(f"{PREFIX}*.lock")):
        path = lock.with_suffix(".hfd")
        try:
            stale = time.time() - lock.stat().st_mtime > STALE_LOCK
        except OSError:
            continue
        if path.exists() or not stale:
            continue  # seen below, with its file; or an app just starting
        fd = _lock(lock)
        if fd is not None:  # an app that ended before its first autosave
            _unlink(lock)
            os.close(fd)
    for path in folder.glob(f"{PREFIX}*.hfd"):
        try:
            fd = _lock(path.with_suffix(".lock"))
        except OSError:
            continue
        if fd is None:
            continue  # its app is running
        try:
            modified = path.stat().st_mtime
        except OSError:
            os.close(fd)
            continue
        found.append(Orphan(path, modified, fd))
    return sorted(found, key=lambda o: o.modified, reverse=True)
