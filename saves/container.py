"""The container of a session file: a zip archive of one JSON manifest and numpy
``.npy`` arrays, read with bounded sizes and never with pickle; written atomically.
"""

from __future__ import annotations

import io
import json
import struct
import zipfile
import zlib
from pathlib import Path

import numpy as np

from hfdlab.core.results import atomic_write

MANIFEST = "manifest.json"
MAX_MEMBERS = 20_000
# Bounds on what a file may unpack to: a paper protocol is a few MB, and a header
# that lies about its size is caught by never reading past what it declared.
MAX_MEMBER_BYTES = 256 * 2**20  # one array, uncompressed
MAX_TOTAL_BYTES = 1 * 2**30  # everything, uncompressed
MAX_MANIFEST_BYTES = 16 * 2**20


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
            self.zip = zipfile.ZipFile(self.path)
        except FileNotFoundError:
            raise self.error("no such file") from None
        except IsADirectoryError:
            raise self.error("is a directory") from None
        except (zipfile.BadZipFile, zipfile.LargeZipFile, ValueError, struct.error):
            raise self.error("not an hfdlab session (not a zip archive, or cut short)") from None
        except OSError as exc:
            raise self.error(f"cannot read ({exc.strerror or exc})") from None
        infos = self.zip.infolist()
        if len(infos) > MAX_MEMBERS:
            raise self.error(f"holds {len(infos):,} members, more than a session has")
        self.members = {}
        total = 0
        for info in infos:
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
        self.zip.close()

    def __enter__(self) -> Archive:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def read(self, name: str, limit: int = MAX_MEMBER_BYTES) -> bytes:
        """A member's bytes, never more than its declared size or `limit`."""
        info = self.members.get(name)
        if info is None:
            raise self.error(f"missing {name}")
        if info.file_size > limit:
            raise self.error(f"{name} is larger than {limit // 2**20} MiB")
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
        if not isinstance(manifest, dict):
            raise self.error(f"{MANIFEST} is not a JSON object")
        return manifest

    def array(self, name: str, dtype: str, shape: tuple) -> np.ndarray:
        """A member as a numpy array of exactly this dtype and shape (None in `shape`
        matches any length), with only finite numbers."""
        data = self.read(name)
        try:
            array = np.load(io.BytesIO(data), allow_pickle=False)
        except ValueError as exc:
            raise self.error(f"{name} is not a plain numpy array ({exc})") from None
        except Exception as exc:  # a damaged .npy header can raise many kinds of errors
            raise self.error(f"{name} is not a numpy array ({type(exc).__name__})") from None
        if not isinstance(array, np.ndarray):
            raise self.error(f"{name} is not a numpy array")
        if array.dtype != np.dtype(dtype):
            raise self.error(f"{name} holds {array.dtype}, expected {dtype}")
        if array.ndim != len(shape) or any(
            want is not None and have != want for have, want in zip(array.shape, shape, strict=True)
        ):
            expected = "×".join("n" if s is None else str(s) for s in shape)
            raise self.error(f"{name} has shape {array.shape}, expected {expected}")
        if array.dtype.kind == "f" and not np.isfinite(array).all():
            raise self.error(f"{name} holds a NaN or infinite number")
        return array
