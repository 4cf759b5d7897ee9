"""Opening a file that a user named (a map, a session): only a regular file, and only
up to a documented size.

A FIFO would block the reader for ever, a device (``/dev/zero``, ``/dev/urandom``)
never ends, and a directory is no file: each is refused from its ``stat``, before
it is opened, and once more from the open file itself (with ``O_NONBLOCK``, so that
a FIFO swapped in meanwhile cannot block), so nothing but a regular file is read.
A symbolic link is followed: what counts is the file it names.
"""

from __future__ import annotations

import os
import stat
from pathlib import Path
from typing import BinaryIO

_KINDS = (
    (stat.S_ISDIR, "is a directory"),
    (stat.S_ISFIFO, "is a FIFO (named pipe)"),
    (stat.S_ISCHR, "is a character device"),
    (stat.S_ISBLK, "is a block device"),
    (stat.S_ISSOCK, "is a socket"),
)


class NotARegularFile(ValueError):
    """The path names something that is not a regular file, or one too large: the
    message says what (without the path; the caller names it)."""


def kind_problem(mode: int) -> str | None:
    """What is wrong with a file of this ``st_mode`` as an input or output file, or None
    for a regular file."""
    if stat.S_ISREG(mode):
        return None
    for test, problem in _KINDS:
        if test(mode):
            return f"{problem}, not a file"
    return "is not a regular file"


def size_text(size: int) -> str:
    """A byte count as a person reads it in a limit: 8 MiB, 1.5 GiB, 640 bytes."""
    for unit, scale in (("GiB", 2**30), ("MiB", 2**20), ("KiB", 2**10)):
        if size >= scale:
            return f"{size / scale:g} {unit}"
    return f"{size} bytes"


def too_large(size: int, limit: int) -> str:
    """Why a file of `size` bytes is refused; in bytes when the rounded sizes look alike
    (1 MiB and a byte is "1 MiB" too)."""
    big, most = size_text(size), size_text(limit)
    if big == most:
        big, most = f"{size:,} bytes", f"{limit:,} bytes"
    return f"is {big}, larger than the {most} such a file may be"


def open_regular(path: str | Path, limit: int) -> BinaryIO:
    """Open `path` for reading in binary if it is a regular file of at most `limit`
    bytes; otherwise raise :class:`NotARegularFile`. Errors of the system (no such
    file, permission denied) are left as :class:`OSError`."""
    problem = kind_problem(os.stat(path).st_mode)
    if problem:
        raise NotARegularFile(problem)
    fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0))
    try:
        info = os.fstat(fd)
        problem = kind_problem(info.st_mode)
        if problem:
            raise NotARegularFile(problem)
        if info.st_size > limit:
            raise NotARegularFile(too_large(info.st_size, limit))
        os.set_blocking(fd, True)
        return os.fdopen(fd, "rb")
    except BaseException:
        os.close(fd)
        raise


def read_regular(path: str | Path, limit: int) -> bytes:
    """The bytes of a regular file of at most `limit` bytes (see :func:`open_regular`);
    never more than `limit` bytes are read, even from a file that grows meanwhile."""
    with open_regular(path, limit) as f:
        data = f.read(limit + 1)
    if len(data) > limit:
        raise NotARegularFile(f"is larger than the {size_text(limit)} such a file may be")
    return data


# --- Files inside a folder one received (a sweep store, a dataset, a save folder) ---
#
# Such a folder may hold symbolic links placed to lead a reader or a writer out of it
# (``cells -> /etc``). Inside it nothing is followed: every component below the
# folder is opened with ``O_NOFOLLOW`` relative to the one above it, so a link
# anywhere on the way is refused, and a rename racing the check cannot redirect it.

_DIR_FLAGS = os.O_RDONLY | os.O_DIRECTORY | os.O_NOFOLLOW | getattr(os, "O_CLOEXEC", 0)


class OutsideTheFolder(NotARegularFile):
    """A path inside a received folder is a link, or names something out of it: the
    message says which component (relative to the folder)."""


def _parts(relative: str | Path) -> list[str]:
    parts = Path(relative).parts
    if not parts or Path(relative).is_absolute() or any(p in ("..", ".") for p in parts):
        raise OutsideTheFolder(f"{str(relative)!r} is not a path inside the folder")
    return list(parts)


def open_dir_within(root: str | Path, relative: str | Path = ".", *,
                    create: bool = False) -> int:
    """A descriptor of the folder `root`/`relative`, reached without following any
    link below `root` (`root` itself may be a link: it is the folder the user named).
    With `create`, missing folders on the way are made. Raises
    :class:`OutsideTheFolder` for a link or a non-folder on the way, OSError else."""
    fd = os.open(root, os.O_RDONLY | os.O_DIRECTORY | getattr(os, "O_CLOEXEC", 0))
    if str(relative) in ("", "."):
        return fd
    done: list[str] = []
    try:
        for part in _parts(relative):
            done.append(part)
            try:
                nxt = os.open(part, _DIR_FLAGS, dir_fd=fd)
            except FileNotFoundError:
                if not create:
                    raise
                os.mkdir(part, 0o777, dir_fd=fd)
                nxt = os.open(part, _DIR_FLAGS, dir_fd=fd)
            except (NotADirectoryError, OSError) as error:
                _refuse_component(fd, part, "/".join(done), error)
                raise
            os.close(fd)
            fd = nxt
        return fd
    except BaseException:
        os.close(fd)
        raise


def _refuse_component(dir_fd: int, name: str, shown: str, error: OSError) -> None:
    """Raise OutsideTheFolder when `name` (in `dir_fd`) is a link or not a folder."""
    try:
        info = os.stat(name, dir_fd=dir_fd, follow_symlinks=False)
    except OSError:
        return
    if stat.S_ISLNK(info.st_mode):
        raise OutsideTheFolder(f"{shown} is a symbolic link; links in it are not followed") \
            from error
    if not stat.S_ISDIR(info.st_mode):
        raise OutsideTheFolder(f"{shown} is not a folder") from error


def open_within(root: str | Path, relative: str | Path, limit: int) -> BinaryIO:
    """Open `root`/`relative` for reading, as :func:`open_regular` does (a regular
    file of at most `limit` bytes, never blocking on a FIFO), but following no link
    below `root`: a link at any component is :class:`OutsideTheFolder`."""
    parts = _parts(relative)
    parent = open_dir_within(root, Path(*parts[:-1])) if len(parts) > 1 else \
        open_dir_within(root)
    try:
        try:
            fd = os.open(parts[-1], os.O_RDONLY | os.O_NONBLOCK | os.O_NOFOLLOW
                         | getattr(os, "O_CLOEXEC", 0), dir_fd=parent)
        except OSError as error:
            info = _lstat(parent, parts[-1])
            if info is not None and stat.S_ISLNK(info.st_mode):
                raise OutsideTheFolder(f"{Path(relative)} is a symbolic link; links in it "
                                       "are not followed") from error
            raise
    finally:
        os.close(parent)
    try:
        info = os.fstat(fd)
        problem = kind_problem(info.st_mode)
        if problem:
            raise NotARegularFile(f"{Path(relative)} {problem}")
        if info.st_size > limit:
            raise NotARegularFile(f"{Path(relative)} {too_large(info.st_size, limit)}")
        os.set_blocking(fd, True)
        return os.fdopen(fd, "rb")
    except BaseException:
        os.close(fd)
        raise


def read_within(root: str | Path, relative: str | Path, limit: int) -> bytes:
    """The bytes of `root`/`relative` (see :func:`open_within`), never more than
    `limit` of them even from a file that grows meanwhile."""
    with open_within(root, relative, limit) as f:
        data = f.read(limit + 1)
    if len(data) > limit:
        raise NotARegularFile(f"{Path(relative)} is larger than the {size_text(limit)} "
                              "such a file may be")
    return data


def _lstat(dir_fd: int, name: str) -> os.stat_result | None:
    try:
        return os.stat(name, dir_fd=dir_fd, follow_symlinks=False)
    except OSError:
        return None


def check_tree(root: str | Path, *, max_entries: int = 100_000) -> None:
    """Refuse a received folder that holds anything but folders and regular files
    below `root` (a link, a FIFO, a device, a socket), naming the first one found
    relative to `root`; walks at most `max_entries` entries."""
    seen = 0
    for folder, dirs, files in os.walk(root, followlinks=False):
        for name in dirs + files:
            seen += 1
            if seen > max_entries:
                raise NotARegularFile(f"holds more than {max_entries:,} files and folders")
            path = Path(folder, name)
            info = os.lstat(path)
            shown = path.relative_to(root)
            if stat.S_ISLNK(info.st_mode):
                raise OutsideTheFolder(f"{shown} is a symbolic link; links in it are not "
                                       "followed")
            if not stat.S_ISDIR(info.st_mode):
                problem = kind_problem(info.st_mode)
                if problem:
                    raise NotARegularFile(f"{shown} {problem}")
