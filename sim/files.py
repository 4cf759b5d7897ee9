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
