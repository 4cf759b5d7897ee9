"""Opening a file that a user named (a map, a session): only a regular file, and only
up to a documented size; and reading TOML from one with bounded work (`parse_toml`).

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
import re
import stat
import tomllib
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


# --- TOML a user wrote or received (maps, lessons, the map inside a session) -----------
#
# tomllib's work is not linear in the text: a dotted key of n parts costs it n²/2 (the
# key is built a part at a time, and every prefix of it is flagged), so 200 KB of
# `a.a.a.….b = 1` took 22.8 GB; each table or dotted part also costs it a table of its
# own, and arrays inside arrays are read by recursion. So a linear scan bounds all
# of that first, and only then does tomllib see the text.

MAX_TOML_KEY_PARTS = 32  # parts of one dotted key or table name (a.b.c is 3)
MAX_TOML_DOTS = 10_000  # dots in all the keys and table names of one file
MAX_TOML_TABLES = 20_000  # [table] and [[array]] headers of one file
MAX_TOML_NESTING = 32  # arrays and inline tables inside one another

_TOML_WS = re.compile(r"[ \t]*")
_TOML_ARRAY_WS = re.compile(r"(?:[ \t\n]|#[^\n]*)*")  # inside an array: lines and comments too
_TOML_BARE = re.compile(r"[A-Za-z0-9_-]+")
_TOML_BASIC = re.compile(r'"(?:[^"\\\n]|\\[^\n])*')  # up to its closing quote
_TOML_LITERAL = re.compile(r"'[^'\n]*")
_TOML_BASIC_LINES = re.compile(r'"""(?:[^"\\]|\\.|"(?!""))*', re.DOTALL)
_TOML_LITERAL_LINES = re.compile(r"'''(?:[^']|'(?!''))*")
_TOML_SCALAR = re.compile(r"[A-Za-z0-9_+\-.:]+")  # numbers, dates, true and false
_TOML_DATE = re.compile(r"\d{4}-\d\d-\d\d \d")  # a date, then a time after a space
_TOML_CONTROL = re.compile(r"[\x00-\x1f\x7f-\x9f]")
# The lines most files are made of, taken whole (the scan is Python, a match is not):
# a [table] or [[table]] of one name, or name = a number, a short string or an array of
# them, then perhaps a comment. Anything else goes the long way.
_TOML_ATOM = r'(?:[A-Za-z0-9_+\-.:]+|"[^"\\\n]*")'
_TOML_PLAIN_LINE = re.compile(
    r'[ \t]*(?:(?P<table>\[\[?[ \t]*[A-Za-z0-9_-]+[ \t]*\]\]?)'
    r'|(?:[A-Za-z0-9_-]+|"[^"\\\n]*")[ \t]*=[ \t]*'
    rf'(?:{_TOML_ATOM}|\[[ \t]*(?:{_TOML_ATOM}(?:[ \t]*,[ \t]*{_TOML_ATOM})*[ \t]*,?)?[ \t]*\]))?'
    r'[ \t]*(?:#[^\n]*)?(?:\n|\Z)')


class TomlProblem(ValueError):
    """TOML that cannot be read, or that would take more work to read than such a file
    may: one line saying what (without the file's name; the caller names it)."""


def shown(value: object) -> str:
    """A value read from a file as a message quotes it: its repr, cut short."""
    try:
        text = repr(value)
    except ValueError:  # an integer too long to print
        return "a number of thousands of digits"
    return text if len(text) <= 60 else text[:57] + "..."


def parse_toml(text: str, what: str) -> dict:
    """The document in `text`, read by tomllib once a linear scan has bounded the work
    that tomllib would do on it (:data:`MAX_TOML_KEY_PARTS` and the limits beside it);
    `what` names the kind of file in the messages ("a map file", "a lesson"). Every
    problem is a :class:`TomlProblem`; so a file is refused in a time and memory
    linear in its size, whatever it holds."""
    text = text.replace("\r\n", "\n")  # as tomllib reads it
    if "\r" in text:  # a carriage return alone is TOML nowhere (tomllib would read "\r\r\n")
        line = text.count("\n", 0, text.index("\r")) + 1
        raise TomlProblem(f"not valid TOML (a carriage return without a line feed at line "
                          f"{line})")
    stop = _TomlScan(text, what).run()
    try:
        # Where the scan found the text not TOML, tomllib reads it up to there (bounded,
        # as the scan was) and says what is wrong in its own words.
        document = tomllib.loads(text if stop is None else text[:stop + 1])
    except tomllib.TOMLDecodeError as exc:
        raise TomlProblem(f"not valid TOML ({_toml_line(str(exc))})") from None
    except ValueError:  # a decimal integer of thousands of digits (Python refuses it)
        raise TomlProblem("not valid TOML (an integer too long to read)") from None
    if stop is not None:  # tomllib took what the scan did not: refuse it all the same
        line = text.count("\n", 0, stop) + 1
        raise TomlProblem(f"not valid TOML (line {line} cannot be read)")
    return document


def _toml_line(message: str) -> str:
    return _TOML_CONTROL.sub("", message.replace("\n", " "))


class _TomlScan:
    """One pass over a TOML text that counts what costs tomllib work (keys' parts,
    tables, nesting) and refuses it beyond the limits. It follows TOML's grammar far
    enough to tell keys from values; `run` returns None, or where the text stops
    being TOML (tomllib reads no further either)."""

    def __init__(self, text: str, what: str):
        self.text, self.what = text, what
        self.pos = 0
        self.dots = self.tables = 0

    class _NotToml(Exception):
        pass

    def run(self) -> int | None:
        try:
            self._document()
        except self._NotToml:
            return self.pos
        return None

    def _refuse(self, problem: str) -> TomlProblem:
        line = self.text.count("\n", 0, self.pos) + 1
        return TomlProblem(f"line {line}: {problem}")

    def _at(self, token: str) -> bool:
        return self.text.startswith(token, self.pos)

    def _skip(self, pattern: re.Pattern) -> str:
        m = pattern.match(self.text, self.pos)
        if m is None:
            return ""
        self.pos = m.end()
        return m.group()

    def _expect(self, token: str) -> None:
        if not self._at(token):
            raise self._NotToml
        self.pos += len(token)

    def _document(self) -> None:
        text = self.text
        while self.pos < len(text):
            plain = _TOML_PLAIN_LINE.match(text, self.pos)
            if plain is not None and plain.end() > self.pos:
                if plain.group("table"):
                    self._table()
                self.pos = plain.end()
                continue
            self._skip(_TOML_WS)
            if self._at("\n"):
                self.pos += 1
                continue
            if self._at("#"):
                end = text.find("\n", self.pos)
                self.pos = len(text) if end < 0 else end
                continue
            if self._at("["):
                self._table()
                close = "]]" if self._at("[[") else "]"
                self.pos += len(close)
                self._skip(_TOML_WS)
                self._key()
                self._expect(close)
            elif self.pos < len(text):
                self._key_value()
            self._skip(_TOML_WS)
            if self._at("#"):
                end = text.find("\n", self.pos)
                self.pos = len(text) if end < 0 else end
            if self.pos < len(text):
                self._expect("\n")

    def _table(self) -> None:
        self.tables += 1
        if self.tables > MAX_TOML_TABLES:
            raise self._refuse(f"more than {MAX_TOML_TABLES:,} [tables], too many for "
                               f"{self.what}")

    def _key(self) -> None:
        """A key, dotted or not, and the blanks after it."""
        parts = 0
        while True:
            parts += 1
            if parts > MAX_TOML_KEY_PARTS:
                raise self._refuse(f"a key of more than {MAX_TOML_KEY_PARTS} dotted parts, too "
                                   f"many for {self.what}")
            if self._at('"'):
                self._skip(_TOML_BASIC)
                self._expect('"')
            elif self._at("'"):
                self._skip(_TOML_LITERAL)
                self._expect("'")
            elif not self._skip(_TOML_BARE):
                raise self._NotToml
            self._skip(_TOML_WS)
            if not self._at("."):
                break
            self.pos += 1
            self._skip(_TOML_WS)
        self.dots += parts - 1
        if self.dots > MAX_TOML_DOTS:
            raise self._refuse(f"more than {MAX_TOML_DOTS:,} dots in its keys, too many for "
                               f"{self.what}")

    def _key_value(self) -> None:
        """key = value, the value's arrays and inline tables read without recursion."""
        self._key()
        self._expect("=")
        nest: list[str] = []  # "]" or "}": what closes each array or table we are in
        while True:
            # A value is due.
            self._skip(_TOML_ARRAY_WS if nest and nest[-1] == "]" else _TOML_WS)
            if self._at("[") or self._at("{"):
                if len(nest) >= MAX_TOML_NESTING:
                    raise self._refuse(f"arrays or inline tables nested too deep (more than "
                                       f"{MAX_TOML_NESTING}) for {self.what}")
                opened = self.text[self.pos]
                self.pos += 1
                nest.append("]" if opened == "[" else "}")
                if self._empty(nest):
                    self._after_value(nest)
                    if not nest:
                        return
                elif opened == "{":
                    self._key()
                    self._expect("=")
                continue
            self._scalar()
            if not self._after_value(nest):
                return

    def _empty(self, nest: list[str]) -> bool:
        """Just inside an array or a table: it closes at once (and is left)."""
        self._skip(_TOML_ARRAY_WS if nest[-1] == "]" else _TOML_WS)
        if self._at(nest[-1]):
            self.pos += 1
            nest.pop()
            return True
        return False

    def _after_value(self, nest: list[str]) -> bool:
        """After a value: close what closes; True when another value is due (after a
        comma, or a key and "=" in a table), False when the outermost one has ended."""
        while nest:
            inside_array = nest[-1] == "]"
            self._skip(_TOML_ARRAY_WS if inside_array else _TOML_WS)
            if self._at(","):
                self.pos += 1
                if inside_array:
                    if self._empty(nest):  # a trailing comma
                        continue
                    return True
                self._skip(_TOML_WS)
                self._key()
                self._expect("=")
                return True
            self._expect(nest.pop())
        return False

    def _scalar(self) -> None:
        """A string, number, date or boolean."""
        for opening, pattern in (('"""', _TOML_BASIC_LINES), ("'''", _TOML_LITERAL_LINES)):
            if self._at(opening):
                self._skip(pattern)
                self._expect(opening)
                for _ in range(2):  # up to two quotes of the text before the closing ones
                    if self._at(opening[0]):
                        self.pos += 1
                return
        if self._at('"'):
            self._skip(_TOML_BASIC)
            self._expect('"')
        elif self._at("'"):
            self._skip(_TOML_LITERAL)
            self._expect("'")
        else:
            start = self.pos
            if not self._skip(_TOML_SCALAR):
                raise self._NotToml
            if _TOML_DATE.match(self.text, start) and self.pos == start + 10:
                self.pos += 1  # 1979-05-27 07:32:00: a date and a time
                self._skip(_TOML_SCALAR)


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
            except OSError as error:  # a link (ELOOP), not a folder (ENOTDIR), …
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
        fd = _open_last(parent, parts[-1], relative, os.O_RDONLY)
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


def _open_last(parent: int, name: str, relative: str | Path, flags: int) -> int:
    """Open `name` in the folder `parent` with `flags`, never through a link (one is
    :class:`OutsideTheFolder`) and never blocking (a FIFO opens at once)."""
    try:
        return os.open(name, flags | os.O_NOFOLLOW | os.O_NONBLOCK
                       | getattr(os, "O_CLOEXEC", 0), 0o666, dir_fd=parent)
    except OSError as error:
        info = _lstat(parent, name)
        if info is not None and stat.S_ISLNK(info.st_mode):
            raise OutsideTheFolder(f"{Path(relative)} is a symbolic link; links in it "
                                   "are not followed") from error
        raise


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
    _remove_within(root, relative, os.unlink)


def rmdir_within(root: str | Path, relative: str | Path) -> None:
    """Remove the empty folder `root`/`relative` (see :func:`unlink_within`)."""
    _remove_within(root, relative, os.rmdir)


def _remove_within(root: str | Path, relative: str | Path, remove) -> None:
    parts = _parts(relative)
    try:
        parent = _parent_within(root, parts, False)
    except FileNotFoundError:
        return
    try:
        remove(parts[-1], dir_fd=parent)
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
        fd = _open_last(parent, parts[-1], relative, os.O_RDWR | os.O_CREAT)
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
