"""The container of a session file: a zip archive of one JSON manifest and numpy
``.npy`` arrays, read with bounded sizes and never with pickle; written atomically.

Every bound below is derived from the limits of a run (:mod:`hfdlab.core.limits`)
and of a map (:mod:`hfdlab.sim.maps`): the largest session that a run or the app
can save is the largest one that loading accepts. A session file is read only if
it is a regular file (never a FIFO or a device, see :mod:`hfdlab.sim.files`), each
member at most once, and never past the size its header declares.
"""

from __future__ import annotations

import io
import json
import math
import struct
import zipfile
import zlib
from pathlib import Path

import numpy as np

from hfdlab.core import limits
from hfdlab.core.params import ALGORITHMS, RECORD_FIELDS
from hfdlab.core.results import atomic_write
from hfdlab.sim.files import NotARegularFile, open_regular, size_text
from hfdlab.sim.maps import MAX_CELLS
from hfdlab.sim.vocabulary import HEADINGS
from hfdlab.sim.vocabulary import N_ACTIONS as ACTIONS

MANIFEST = "manifest.json"
POSE_BYTES = 3 * 8
MAX_MANIFEST_BYTES = 16 * 2**20  # the map's TOML (1 MiB at most, 2 escaped) and the rest
_NPY_HEADER = 2**12  # an .npy header as numpy writes it, with room to spare
# Members: three per demonstration, one per first episode, and five more.
MAX_MEMBERS = 3 * limits.MAX_DEMONSTRATIONS + len(ALGORITHMS) * limits.MAX_SESSIONS + 5
# One array, uncompressed: records, heuristic, a path or a demonstration's poses.
MAX_MEMBER_BYTES = limits.MAX_ARRAY_BYTES + _NPY_HEADER
# Everything, uncompressed: the largest of each part that a session can hold.
MAX_TOTAL_BYTES = (
    MAX_MANIFEST_BYTES
    + limits.MAX_RECORD_BYTES
    + len(ALGORITHMS) * limits.MAX_SESSIONS * 8  # done
    + MAX_CELLS * HEADINGS * ACTIONS * 8  # the heuristic
    + limits.MAX_PATH_POSES * POSE_BYTES  # the first episodes
    + limits.MAX_DEMONSTRATION_ACTIONS * (8 + 8 + POSE_BYTES)  # states, actions, poses
    + limits.MAX_DEMONSTRATIONS * POSE_BYTES  # the last pose of each
    + (limits.MAX_GREEDY_POSES + 1) * POSE_BYTES
    + MAX_MEMBERS * _NPY_HEADER
)  # fmt: skip
# The file: its members (deflate never grows data by more than 0.1%) and the zip's
# own headers, a few hundred bytes a member.
MAX_FILE_BYTES = MAX_TOTAL_BYTES + MAX_TOTAL_BYTES // 512 + MAX_MEMBERS * 1024
assert limits.MAX_RECORD_BYTES <= limits.MAX_ARRAY_BYTES
assert MAX_CELLS * HEADINGS * ACTIONS * 8 <= limits.MAX_ARRAY_BYTES
assert limits.MAX_PATH_POSES * POSE_BYTES <= limits.MAX_ARRAY_BYTES
assert len(RECORD_FIELDS) == 5


class SessionError(ValueError):
    """A session file that cannot be used; the message names the file and the problem."""


def write_archive(path: Path, manifest: dict, arrays: dict[str, np.ndarray]) -> None:
    """Write the archive atomically: an interrupted save never damages the file that
    was there."""

    def write(raw) -> None:
        with zipfile.ZipFile(raw, "w", compression=zipfile.ZIP_DEFLATED) as zf:
            zf.writestr(MANIFEST, json.dumps(manifest, indent=1, allow_nan=False))
            for name, array in arrays.items():
                buffer = io.BytesIO()
                np.save(buffer, np.ascontiguousarray(array), allow_pickle=False)
                zf.writestr(name, buffer.getvalue())

    atomic_write(Path(path), write)


class Archive:
    """A session archive opened for checked reading."""

    def __init__(self, path: Path):
        self.path = Path(path)
        try:
            self.file = open_regular(self.path, MAX_FILE_BYTES)
        except FileNotFoundError:
            raise self.error("no such file") from None
        except NotARegularFile as exc:
            raise self.error(f"{exc} (expected an hfdlab session)") from None
        except OSError as exc:
            raise self.error(f"cannot read ({exc.strerror or exc})") from None
        try:
            self._open_zip()
        except BaseException:
            self.file.close()
            raise
        self.read_once: set[str] = set()

    def _open_zip(self) -> None:
        directory = _central_directory(self.file)
        if directory is not None:
            entries, size = directory
            if entries > MAX_MEMBERS or size > MAX_MEMBERS * 1024:
                raise self.error(f"holds {entries:,} members, more than a session has")
        try:
            self.zip = zipfile.ZipFile(self.file)
        except (zipfile.BadZipFile, zipfile.LargeZipFile, ValueError, struct.error, EOFError):
            raise self.error("not an hfdlab session (not a zip archive, or cut short)") from None
        except OSError as exc:
            raise self.error(f"cannot read ({exc.strerror or exc})") from None
        infos = self.zip.infolist()
        if len(infos) > MAX_MEMBERS:
            raise self.error(f"holds {len(infos):,} members, more than a session has")
        self.members: dict[str, zipfile.ZipInfo] = {}
        total = 0
        for info in infos:
            if info.filename in self.members:
                # Readers differ on which of the two counts (unzip takes the first).
                raise self.error(f"holds two members named {info.filename}")
            if info.flag_bits & 0x1:
                raise self.error(f"{info.filename} is encrypted")
            if info.file_size > MAX_MEMBER_BYTES:
                raise self.error(f"{info.filename} would unpack to {info.file_size:,} bytes, "
                                 f"more than a session holds (a zip bomb?)")  # fmt: skip
            total += info.file_size
            self.members[info.filename] = info
        if total > MAX_TOTAL_BYTES:
            raise self.error(f"would unpack to {total:,} bytes, more than a session holds")

    def error(self, problem: str) -> SessionError:
        return SessionError(f"{self.path}: {problem}")

    def close(self) -> None:
        zf = getattr(self, "zip", None)
        if zf is not None:
            zf.close()
        self.file.close()

    def __enter__(self) -> Archive:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def has(self, name: str) -> bool:
        return name in self.members

    def read(self, name: str, limit: int = MAX_MEMBER_BYTES) -> bytes:
        """A member's bytes, never more than its declared size or `limit`; each member
        is read once (a manifest that names one twice is refused)."""
        info = self.members.get(name)
        if info is None:
            raise self.error(f"missing {name}")
        if name in self.read_once:
            raise self.error(f"{name} is named twice")
        self.read_once.add(name)
        if info.file_size > limit:
            raise self.error(f"{name} is larger than {size_text(limit)}")
        size = info.file_size
        try:
            with self.zip.open(info) as f:
                data = f.read(size + 1)
        except (zipfile.BadZipFile, zlib.error, EOFError, OSError, ValueError,
                NotImplementedError) as exc:  # fmt: skip
            raise self.error(f"{name} is damaged ({exc})") from None
        if len(data) > size:
            raise self.error(f"{name} is larger than it says")
        return data

    def manifest(self) -> dict:
        data = self.read(MANIFEST, MAX_MANIFEST_BYTES)

        def no_constants(word: str):
            raise ValueError(f"{word} is not a number a session holds")

        try:
            manifest = json.loads(data.decode("utf-8"), parse_constant=no_constants)
        except (UnicodeDecodeError, ValueError) as exc:
            raise self.error(f"{MANIFEST} is not valid JSON ({exc})") from None
        except RecursionError:
            raise self.error(f"{MANIFEST} is nested too deep to be a session's") from None
        if not isinstance(manifest, dict):
            raise self.error(f"{MANIFEST} is not a JSON object")
        return manifest

    def array(self, name: str, dtype: str, shape: tuple) -> np.ndarray:
        """A member as a numpy array of exactly this dtype and shape (None in `shape`
        matches any length), with only finite numbers. The ``.npy`` header is read
        and checked against the member's size before any array is made."""
        data = self.read(name)
        header = io.BytesIO(data)
        try:
            version = np.lib.format.read_magic(header)
        except ValueError:
            raise self.error(f"{name} is not a numpy .npy array") from None
        read_header = {(1, 0): np.lib.format.read_array_header_1_0,
                       (2, 0): np.lib.format.read_array_header_2_0}.get(version)  # fmt: skip
        if read_header is None:
            raise self.error(f"{name} is a .npy array of version {version}, not one hfdlab "
                             f"writes")  # fmt: skip
        try:
            have_shape, fortran, have_dtype = read_header(header)
        except Exception as exc:  # a damaged header can raise many kinds of errors
            raise self.error(f"{name} has a damaged .npy header ({type(exc).__name__})") from None
        if have_dtype.hasobject or have_dtype.fields is not None or have_dtype.subdtype:
            raise self.error(f"{name} is not a plain numpy array (it holds Python objects "
                             f"or records)")  # fmt: skip
        if have_dtype != np.dtype(dtype):
            raise self.error(f"{name} holds {have_dtype}, expected {dtype}")
        if len(have_shape) != len(shape) or any(
            want is not None and have != want for have, want in zip(have_shape, shape, strict=True)
        ):
            expected = "×".join("n" if s is None else str(s) for s in shape)
            raise self.error(f"{name} has shape {have_shape}, expected {expected}")
        count = math.prod(have_shape)
        if count * have_dtype.itemsize != len(data) - header.tell():
            raise self.error(f"{name} holds {len(data) - header.tell():,} bytes of data, not "
                             f"the {count * have_dtype.itemsize:,} its shape needs")  # fmt: skip
        array = np.frombuffer(bytearray(data[header.tell():]), dtype=have_dtype, count=count)
        array = array.reshape(have_shape, order="F" if fortran else "C")
        if array.dtype.kind == "f" and not np.isfinite(array).all():
            raise self.error(f"{name} holds a NaN or infinite number")
        return np.ascontiguousarray(array)


def _central_directory(f) -> tuple[int, int] | None:
    """(entries, bytes) of a zip's central directory, as its end record says, or None
    if there is none (zipfile then refuses the file). Read before zipfile parses the
    directory, so that a small file cannot declare millions of members."""
    f.seek(0, io.SEEK_END)
    size = f.tell()
    tail_size = min(size, 22 + 65_535)
    f.seek(size - tail_size)
    tail = f.read(tail_size)
    at = tail.rfind(b"PK\x05\x06")
    if at < 0 or len(tail) - at < 22:
        return None
    entries, directory = struct.unpack("<xxxxxxxxxxHI", tail[at : at + 16])
    if (entries == 0xFFFF or directory == 0xFFFFFFFF) and at >= 20:
        locator = tail[at - 20 : at]
        if locator[:4] == b"PK\x06\x07":
            (offset,) = struct.unpack("<Q", locator[8:16])
            if offset + 56 <= size:
                f.seek(offset)
                record = f.read(56)
                if record[:4] == b"PK\x06\x06":
                    entries, directory = struct.unpack("<QQ", record[32:48])
    f.seek(0)
    return entries, directory
