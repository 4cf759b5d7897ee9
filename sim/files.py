"""Opening a file that a user named (a map, a session): only a regular file, and only
up to a documented size.

A FIFO would block the reader for ever, a device (``/dev/zero``, ``/dev/urandom``)
never ends, and a directory is no file: each is refused from its ``stat``, before
it is opened, and once more from the open file itself (with ``O_NONBLOCK``, so that
a FIFO swapped in meanwhile cannot block), so nothing but a regular file is read.
A symbolic link is followed: what counts is the file it names.
"""

from __future__ import annotations

import contextlib
import errno
import os
import stat
from collections.abc import Callable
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


# --- Writing inside a received folder (a sweep store) ---
#
# The same rule for writing and deleting: every component below the folder is reached
# with O_NOFOLLOW from the one above it, and the last step (create, rename, unlink)
# is made relative to that folder's descriptor, so nothing lands or vanishes outside.

TEMP_SUFFIX = ".partial"  # of the temporary files write_within may leave after a kill
# O_TMPFILE needs /proc/self/fd to give the finished file its name.
_TMPFILE = getattr(os, "O_TMPFILE", 0) if os.path.isdir("/proc/self/fd") else 0


def _parent_within(root: str | Path, parts: list[str], create: bool) -> int:
    return open_dir_within(root, Path(*parts[:-1]), create=create) if len(parts) > 1 \
        else open_dir_within(root)


def list_within(root: str | Path, relative: str | Path = ".", *,
                max_entries: int = 1_000_000) -> dict[str, int]:
    """The entries of the folder `root`/`relative` (reached as :func:`open_dir_within`
    does), each with the file type bits of its own ``st_mode`` (a link is a link, not
    what it names); :class:`NotARegularFile` past `max_entries` entries."""
    fd = open_dir_within(root, relative)
    try:
        out: dict[str, int] = {}
        with os.scandir(fd) as entries:
            for entry in entries:
                if len(out) >= max_entries:
                    raise NotARegularFile(f"{Path(relative)} holds more than "
                                          f"{max_entries:,} entries")
                try:
                    out[entry.name] = _type_bits(entry)
                except FileNotFoundError:  # removed meanwhile
                    continue
        return out
    finally:
        os.close(fd)


def _type_bits(entry: os.DirEntry) -> int:
    # The directory's own record of the type answers without a stat for each entry.
    if entry.is_symlink():
        return stat.S_IFLNK
    if entry.is_dir(follow_symlinks=False):
        return stat.S_IFDIR
    if entry.is_file(follow_symlinks=False):
        return stat.S_IFREG
    return stat.S_IFMT(entry.stat(follow_symlinks=False).st_mode)


def write_within(root: str | Path, relative: str | Path,
                 write: Callable[[BinaryIO], object], *, create: bool = False) -> None:
    """Write `root`/`relative` whole or not at all: `write` fills a new file in the same
    folder (unnamed until whole where Linux's O_TMPFILE allows, else a hidden
    ``.NAME.XXXXXXXX.partial``), which is synced and renamed over the target. No link
    below `root` is followed (:class:`OutsideTheFolder`); a link at the target itself
    is replaced, never written through. With `create`, missing folders are made. On
    any error (a full disk too) the target is as it was and no temporary file stays."""
    parts = _parts(relative)
    parent = _parent_within(root, parts, create)
    name = parts[-1]
    try:
        fd, temp = _temp_within(parent, name)
        try:
            with os.fdopen(fd, "wb") as f:
                write(f)
                f.flush()
                os.fsync(f.fileno())
                if temp is None:
                    temp = _name_temp_within(f.fileno(), parent, name)
            os.rename(temp, name, src_dir_fd=parent, dst_dir_fd=parent)
        except BaseException:
            if temp is not None:
                with contextlib.suppress(OSError):
                    os.unlink(temp, dir_fd=parent)
            raise
        with contextlib.suppress(OSError):  # make the rename itself durable
            os.fsync(parent)
    finally:
        os.close(parent)


def unlink_within(root: str | Path, relative: str | Path) -> None:
    """Remove the file (or link: never what it names) `root`/`relative`, reached
    without following a link below `root`; nothing if it is not there."""
    parts = _parts(relative)
    try:
        parent = _parent_within(root, parts, False)
    except FileNotFoundError:
        return
    try:
        os.unlink(parts[-1], dir_fd=parent)
    except FileNotFoundError:
        pass
    finally:
        os.close(parent)


def rmdir_within(root: str | Path, relative: str | Path) -> None:
    """Remove the empty folder `root`/`relative` (see :func:`unlink_within`)."""
    parts = _parts(relative)
    try:
        parent = _parent_within(root, parts, False)
    except FileNotFoundError:
        return
    try:
        os.rmdir(parts[-1], dir_fd=parent)
    except FileNotFoundError:
        pass
    finally:
        os.close(parent)


def _temp_within(parent: int, name: str) -> tuple[int, str | None]:
    """A descriptor for writing a new file in the folder `parent` and its name (None
    for an unnamed O_TMPFILE file, named by :func:`_name_temp_within` once whole)."""
    if _TMPFILE:
        try:
            return os.open(".", _TMPFILE | os.O_WRONLY | os.O_CLOEXEC, 0o666,
                           dir_fd=parent), None  # fmt: skip
        except OSError as error:
            if error.errno not in (errno.EOPNOTSUPP, errno.EISDIR, errno.EINVAL):
                raise
    for _ in range(100):
        temp = _temp_name(parent, name)
        try:
            return os.open(temp, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_NOFOLLOW
                           | getattr(os, "O_CLOEXEC", 0), 0o666, dir_fd=parent), temp
        except FileExistsError:
            continue
    raise FileExistsError(errno.EEXIST, "no free temporary name", name)


def _name_temp_within(fd: int, parent: int, name: str) -> str:
    # linkat(AT_SYMLINK_FOLLOW) of /proc/self/fd/N names an O_TMPFILE file; os.link
    # takes that road only when given a directory descriptor.
    proc = os.open("/proc/self/fd", os.O_RDONLY | os.O_DIRECTORY | os.O_CLOEXEC)
    try:
        for _ in range(100):
            temp = _temp_name(parent, name)
            try:
                os.link(str(fd), temp, src_dir_fd=proc, dst_dir_fd=parent,
                        follow_symlinks=True)  # fmt: skip
            except FileExistsError:
                continue
            return temp
    finally:
        os.close(proc)
    raise FileExistsError(errno.EEXIST, "no free temporary name", name)


def _temp_name(parent: int, name: str) -> str:
    """``.NAME.XXXXXXXX.partial``, NAME cut to keep the whole within the folder's limit."""
    try:
        limit = os.fpathconf(parent, "PC_NAME_MAX")
    except (OSError, ValueError):
        limit = 255
    room = max(1, limit - len("..") - 8 - len(TEMP_SUFFIX))
    return "." + os.fsdecode(os.fsencode(name)[:room]) + "." + os.urandom(4).hex() + TEMP_SUFFIX


class FolderInUse(OSError):
    """Another process holds the lock of a folder: `holder` is what it wrote in the
    lock file (its pid), or "" when it wrote nothing yet."""

    def __init__(self, holder: str):
        super().__init__(errno.EWOULDBLOCK, "in use")
        self.holder = holder


def lock_within(root: str | Path, relative: str | Path) -> int:
    """Take an exclusive ``flock`` on the lock file `root`/`relative` (created if
    missing, a regular file reached without following a link) and write this
    process's pid in it; the descriptor holds the lock until :func:`unlock`. Another
    holder is :class:`FolderInUse`, at once (never waiting)."""
    import fcntl

    parts = _parts(relative)
    parent = _parent_within(root, parts, False)
    try:
        try:
            fd = os.open(parts[-1], os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW | os.O_NONBLOCK
                         | getattr(os, "O_CLOEXEC", 0), 0o666, dir_fd=parent)
        except OSError as error:
            info = _lstat(parent, parts[-1])
            if info is not None and stat.S_ISLNK(info.st_mode):
                raise OutsideTheFolder(f"{Path(relative)} is a symbolic link; links in it "
                                       "are not followed") from error
            raise
    finally:
        os.close(parent)
    try:
        problem = kind_problem(os.fstat(fd).st_mode)
        if problem:
            raise NotARegularFile(f"{Path(relative)} {problem}")
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise FolderInUse(os.pread(fd, 64, 0).decode("ascii", "replace").strip()) from None
        with contextlib.suppress(OSError):  # the pid is a courtesy: a full disk may refuse it
            os.ftruncate(fd, 0)
            os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        return fd
    except BaseException:
        os.close(fd)
        raise


def unlock(fd: int) -> None:
    """Release a lock of :func:`lock_within`, the lock file left empty (not removed:
    a process that opened it meanwhile must lock the same file as the next one)."""
    with contextlib.suppress(OSError):
        os.ftruncate(fd, 0)
    os.close(fd)
