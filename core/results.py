"""Tidy results (SPEC §9): one row per (algorithm, session, episode)."""

from __future__ import annotations

import csv
import errno
import io
import os
import stat
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, BinaryIO

from hfdlab.sim.files import kind_problem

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


class TargetError(OSError):
    """An output file that cannot be written as asked; the message names the file and
    the problem, in one line. (An OSError, as every failure to write a file is.)"""


def check_target(path: str | Path) -> Path:
    """Check, before any work is done for it, that `path` can take an atomic write
    (:func:`atomic_write`): nothing there yet or a regular file that may be written,
    never a directory, device, FIFO, socket or symbolic link (hfdlab replaces files;
    it neither writes into devices nor through links: name the file itself); a name
    that the file system allows (at most 255 bytes, as most do); and a folder that
    exists and takes a new file (not read-only, not /proc). It creates and removes a
    temporary file in that folder to be sure. Raise :class:`TargetError`."""
    text = os.fspath(path)
    if not text.strip():
        raise TargetError("no file name given (the path is empty)")
    target = Path(text)
    problem = _target_problem(target, text)
    if problem is None:
        try:
            _probe(_folder(target), target.name)
        except OSError as exc:
            problem = f"cannot write in {_folder(target)} ({exc.strerror or exc})"
    if problem is not None:
        raise TargetError(f"{text}: {problem}")
    return target


def same_target(a: str | Path, b: str | Path) -> bool:
    """Whether two output paths name one file (through other spellings, ``..`` or
    links in their folders too)."""
    try:
        if os.path.samefile(a, b):
            return True
    except OSError:
        pass
    return os.path.realpath(a) == os.path.realpath(b)


def _folder(path: Path) -> Path:
    return path.parent if str(path.parent) else Path(".")


def _name_max(folder: Path) -> int:
    try:
        return os.pathconf(folder, "PC_NAME_MAX")
    except (OSError, ValueError):
        return 255


def _target_problem(path: Path, text: str) -> str | None:
    if text.endswith(("/", os.sep)) or path.name in ("", ".", ".."):
        return "names a folder, not a file"
    folder = _folder(path)
    limit = _name_max(folder)
    if len(os.fsencode(path.name)) > limit:
        return f"file name too long ({len(os.fsencode(path.name)):,} bytes, at most {limit})"
    try:
        info = os.lstat(path)
    except FileNotFoundError:
        info = None
    except NotADirectoryError:
        return "a part of the path is not a folder"
    except OSError as exc:
        if exc.errno == errno.ENAMETOOLONG:
            return "the path is too long"
        return f"cannot reach it ({exc.strerror or exc})"
    if info is not None:
        if stat.S_ISLNK(info.st_mode):
            return ("is a symbolic link: hfdlab does not write through links (name the file "
                    "it points to)")  # fmt: skip
        if not stat.S_ISREG(info.st_mode):
            return kind_problem(info.st_mode)
        if not os.access(path, os.W_OK):
            return "is read-only"
    try:
        folder_info = os.stat(folder)
    except FileNotFoundError:
        return f"no such folder {folder}"
    except OSError as exc:
        return f"cannot reach the folder {folder} ({exc.strerror or exc})"
    if not stat.S_ISDIR(folder_info.st_mode):
        return f"{folder} is not a folder"
    return None


def _probe(folder: Path, name: str) -> None:
    """Do what atomic_write does up to the rename: a new file, named, then removed."""
    fd, tmp = _create_temp(folder, name, 0o600)
    try:
        if tmp is None:
            tmp = _link_temp(fd, folder, name)
    finally:
        os.close(fd)
        if tmp is not None:
            os.unlink(tmp)


def atomic_write(path: Path, write: Callable[[BinaryIO], object]) -> None:
    """Call `write` on a temporary file beside `path`, flush and sync it, then rename
    it over `path`: a crash leaves either the old file or the new one, never half of
    one. Where the system allows (Linux's O_TMPFILE), the new file has no name until
    it is whole, so even a kill leaves no temporary file behind. The new file keeps
    the old one's permissions (or the umask's). A target that :func:`check_target`
    refuses is a :class:`TargetError`, and nothing is written."""
    path = Path(path)
    problem = _target_problem(path, os.fspath(path))
    if problem is not None:
        raise TargetError(f"{path}: {problem}")
    folder = _folder(path)
    fd, tmp = _create_temp(folder, path.name, _mode_for(path))
    try:
        with os.fdopen(fd, "wb") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
            if tmp is None:  # give the finished file a name, then rename it over path
                tmp = _link_temp(f.fileno(), folder, path.name)
        problem = _target_problem(path, os.fspath(path))  # it may have changed meanwhile
        if problem is not None:
            raise TargetError(f"{path}: {problem}")
        os.replace(tmp, path)
    except BaseException:
        if tmp is not None:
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


def _temp_prefix(name: str, limit: int) -> str:
    """``.NAME.``, NAME cut so that the temporary file's whole name (8 random characters
    and ``.partial`` more) stays within `limit` bytes."""
    room = max(1, limit - len(".." + "x" * 8 + ".partial"))
    return "." + os.fsdecode(os.fsencode(name)[:room]) + "."


def _create_temp(folder: Path, name: str, mode: int) -> tuple[int, str | None]:
    """A file descriptor open for writing a new file in `folder` and its name; the name
    is None for an unnamed file (O_TMPFILE), which :func:`_link_temp` names later."""
    if _TMPFILE:
        try:
            fd = os.open(folder, _TMPFILE | os.O_WRONLY | os.O_CLOEXEC, mode)
        except OSError as exc:
            if exc.errno not in (errno.EOPNOTSUPP, errno.EISDIR, errno.EINVAL):
                raise
        else:
            os.fchmod(fd, mode)
            return fd, None
    fd, tmp = tempfile.mkstemp(dir=folder, prefix=_temp_prefix(name, _name_max(folder)),
                               suffix=".partial")  # fmt: skip
    try:
        os.fchmod(fd, mode)
    except BaseException:
        os.close(fd)
        os.unlink(tmp)
        raise
    return fd, tmp


def _link_temp(fd: int, folder: Path, name: str) -> str:
    prefix = _temp_prefix(name, _name_max(folder))
    # linkat(AT_SYMLINK_FOLLOW) on /proc/self/fd/N names an O_TMPFILE file; os.link
    # takes that road only when given a directory descriptor.
    proc = os.open("/proc/self/fd", os.O_RDONLY | os.O_DIRECTORY | os.O_CLOEXEC)
    try:
        for _ in range(100):
            tmp = os.path.join(folder, prefix + os.urandom(4).hex() + ".partial")
            try:
                os.link(str(fd), tmp, src_dir_fd=proc, follow_symlinks=True)
            except FileExistsError:
                continue
            return tmp
    finally:
        os.close(proc)
    raise FileExistsError(errno.EEXIST, "no free temporary name", str(folder))


# O_TMPFILE needs /proc/self/fd to give the finished file its name.
_TMPFILE = getattr(os, "O_TMPFILE", 0) if os.path.isdir("/proc/self/fd") else 0


def _mode_for(path: Path) -> int:
    """The old file's permissions, or those a new file gets (mkstemp makes 0600)."""
    try:
        return path.stat().st_mode & 0o777
    except OSError:
        mask = os.umask(0)
        os.umask(mask)
        return 0o666 & ~mask
