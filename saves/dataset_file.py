"""The episodes of a Minari HDF5 data file (``data/main_data.hdf5``), read with h5py
by hfdlab itself, never by Minari: Minari would build the environment a dataset names
(importing its module), and HDF5 follows what a file names (external links, raw
storage in other files, virtual datasets) when data is read.

So the file is first surveyed from its metadata alone, and refused, before one byte of
data is read, when it names anything outside itself (an external, soft or user link,
external storage, a virtual dataset), when any dataset passes the limits by its shape
(rows, bytes, chunk size; all datasets together), or when a dataset is filtered by
anything but gzip and shuffle. Only then are the observations, actions and poses read,
from the very file object that was checked; a compressed one is inflated by hfdlab,
chunk by chunk and never past the chunk's size, because HDF5's own filter inflates a
chunk whole, whatever size its dataset says (a chunk of 1 KiB can inflate to
gigabytes).
"""

from __future__ import annotations

import re
import zlib
from dataclasses import dataclass
from typing import BinaryIO

import numpy as np

MAX_DEPTH = 6  # root / episode_N / infos / key (Minari nests a dict of infos deeper)
MAX_OBJECTS_PER_EPISODE = 64  # Minari writes 11 for a lab episode
MAX_CHUNK_BYTES = 16 * 2**20  # h5py's own chunks are at most 1 MiB
MAX_COMPRESSED_CHUNKS = 100_000  # per array: each is inflated by a Python loop
_DEFLATE, _SHUFFLE = 1, 2  # HDF5's filter ids for gzip and shuffle
_INFLATED = (_DEFLATE, _SHUFFLE)  # the filters hfdlab undoes itself
_EPISODE = re.compile(r"episode_(0|[1-9][0-9]{0,8})")


class DataFileError(ValueError):
    """The data file cannot be used: the message names the object (a path inside the
    file) and the problem, without the file's name (the caller adds it)."""


@dataclass
class Episode:
    """One episode's arrays, as read (to be checked against the lab by the caller)."""

    index: int
    observations: np.ndarray
    actions: np.ndarray
    pose: np.ndarray
    source: object


def read_episodes(raw: BinaryIO, *, episodes: int, max_steps: int,
                  max_bytes: int) -> list[Episode]:  # fmt: skip
    """The `episodes` episodes (``episode_0`` …) of the HDF5 file open as `raw`, after
    the survey (see the module): at most `max_steps` actions in all and `max_bytes` of
    data in all its datasets. Raises :class:`DataFileError`; h5py's own errors on a
    damaged file are left to the caller."""
    import h5py

    with h5py.File(raw, "r") as f:
        arrays = _survey(h5py.h5g.open(f.id, b"/"), episodes, max_steps, max_bytes)

        def read(path: str) -> np.ndarray:
            shape, dtype, codes = arrays[path]
            return _inflate(f[path].id, path, shape, dtype, codes) if codes else f[path][()]

        return [Episode(i, read(f"episode_{i}/observations"), read(f"episode_{i}/actions"),
                        read(f"episode_{i}/infos/pose"), _source(f[f"episode_{i}"]))
                for i in range(episodes)]  # fmt: skip


def _inflate(dataset, where: str, shape: tuple, dtype: np.dtype, codes: tuple) -> np.ndarray:
    """A gzip-compressed (and perhaps shuffled) array, inflated by hfdlab chunk by chunk
    and never past its chunk's size: HDF5's own filter inflates a chunk whole, whatever
    size its array says (1 KiB of array can hold gigabytes of stream)."""
    plist = dataset.get_create_plist()
    chunk = plist.get_chunk()
    size = _product(chunk) * dtype.itemsize
    fill = np.zeros(1, dtype)
    plist.get_fill_value(fill)
    out = np.full(shape, fill[0], dtype)
    for i in range(dataset.get_num_chunks()):
        info = dataset.get_chunk_info(i)
        if info.size > size + size // 100 + 1024:  # zlib's worst case is smaller
            raise DataFileError(f"{where} stores a chunk larger than its data can be")
        mask, data = dataset.read_direct_chunk(info.chunk_offset)
        for index in reversed(range(len(codes))):
            if mask & (1 << index):
                continue  # the writer skipped this filter for this chunk
            if codes[index] == _DEFLATE:
                stream = zlib.decompressobj()
                data = stream.decompress(data, size + 1)
                if len(data) > size or not stream.eof:
                    raise DataFileError(f"{where} holds a compressed chunk that does not "
                                        "inflate to its size (a compression bomb, or damage)")
            else:  # shuffle: byte k of every value together, for each k
                n = len(data) // dtype.itemsize
                lanes = np.frombuffer(data, np.uint8, n * dtype.itemsize)
                data = lanes.reshape(dtype.itemsize, n).T.tobytes() + data[n * dtype.itemsize:]
        if len(data) != size:
            raise DataFileError(f"{where} holds a chunk of {len(data):,} bytes, not {size:,}")
        block = np.frombuffer(data, dtype).reshape(chunk)
        region = tuple(slice(a, min(a + c, s))
                       for a, c, s in zip(info.chunk_offset, chunk, shape, strict=True))
        out[region] = block[tuple(slice(0, r.stop - r.start) for r in region)]
    return out


class _Survey:
    """What is left of the budget of objects and bytes while the file is walked, and
    the arrays found (their path in the file: shape and type)."""

    def __init__(self, objects: int, data_bytes: int, max_steps: int):
        self.objects, self.bytes, self.max_steps = objects, data_bytes, max_steps
        self.arrays: dict[str, tuple[tuple[int, ...], np.dtype, tuple[int, ...]]] = {}


def _survey(root, episodes: int, max_steps: int, max_bytes: int) -> dict:
    """Refuse what the module says is refused, reading no data (h5py's low-level
    interface: the file's metadata only, and quickly for a thousand episodes); return
    every array's path, shape, type and filters."""
    from h5py import h5g, h5o

    names = _members(root, "", episodes * MAX_OBJECTS_PER_EPISODE)
    wanted = {f"episode_{i}" for i in range(episodes)}
    for name in names:
        if not _EPISODE.fullmatch(name) or name not in wanted:
            raise DataFileError(f"holds {name!r}, which is not one of its {episodes:,} "
                                "episodes (episode_0 …)")  # fmt: skip
    if len(names) != episodes:
        raise DataFileError(f"holds {len(names):,} episodes where metadata.json says "
                            f"{episodes:,}")  # fmt: skip
    survey = _Survey(episodes * MAX_OBJECTS_PER_EPISODE, max_bytes, max_steps)
    steps = 0
    for index in range(episodes):
        name = f"episode_{index}"
        group = h5o.open(root, name.encode())
        if not isinstance(group, h5g.GroupID):
            raise DataFileError(f"{name} is not a group")
        _walk(group, name, 1, survey)
        rows = {}
        for key, kinds, what in (("observations", "iu", "whole numbers"),
                                 ("actions", "iu", "whole numbers"),
                                 ("infos/pose", "f", "real numbers")):  # fmt: skip
            shape, dtype, _ = survey.arrays.get(f"{name}/{key}", (None, None, None))
            if not shape:
                raise DataFileError(f"{name} has no {key} array")
            if dtype.kind not in kinds:  # a variable-length type would read its heap
                raise DataFileError(f"{name}/{key} holds {dtype}, not {what}")
            rows[key] = shape
        n = rows["actions"][0]
        if len(rows["actions"]) != 1 or rows["observations"] != (n + 1,) \
                or rows["infos/pose"] != (n + 1, 3):  # fmt: skip
            raise DataFileError(f"{name} has {rows['observations']} observations and "
                                f"{rows['infos/pose']} poses for {rows['actions']} actions")
        steps += n
        if steps > max_steps:
            raise DataFileError(f"holds more than {max_steps:,} steps (by the shapes of "
                                f"its actions, up to {name})")  # fmt: skip
    return survey.arrays


def _members(group, path: str, most: int) -> list[str]:
    """The names in `group` (a GroupID) that are hard links (the object is in this
    file); any other link is refused, and so is a group of more than `most` members
    (counted before they are listed)."""
    from h5py import h5l

    count = group.get_num_objs()
    if count > most:
        raise DataFileError(f"{path or 'its root'} holds {count:,} members, more than a "
                            "dataset's episodes need")  # fmt: skip
    names = []
    for raw in group:
        name = raw.decode("utf-8", "replace")
        where = f"{path}/{name}" if path else name
        kind = group.links.get_info(raw).type
        if kind == h5l.TYPE_EXTERNAL:
            target = group.links.get_val(raw)[0].decode("utf-8", "replace")
            raise DataFileError(f"{where} is an external link (to {target!r}); a "
                                "dataset's data must be in its own file")  # fmt: skip
        if kind == h5l.TYPE_SOFT:
            target = group.links.get_val(raw).decode("utf-8", "replace")
            raise DataFileError(f"{where} is a soft link (to {target!r}); links in a "
                                "dataset are not followed")  # fmt: skip
        if kind != h5l.TYPE_HARD:
            raise DataFileError(f"{where} is a user-defined link; links in a dataset are "
                                "not followed")  # fmt: skip
        names.append(name)
    return names


def _walk(group, path: str, depth: int, survey: _Survey) -> None:
    """Check every object below `group` (see :func:`_check_dataset`), within the
    survey's budget of objects and bytes."""
    from h5py import h5d, h5g, h5o

    if depth > MAX_DEPTH:
        raise DataFileError(f"{path} is nested more than {MAX_DEPTH} deep")
    for name in _members(group, path, survey.objects):
        survey.objects -= 1
        if survey.objects < 0:
            raise DataFileError("holds more groups and arrays than its episodes need")
        item = h5o.open(group, name.encode())
        where = f"{path}/{name}"
        if isinstance(item, h5g.GroupID):
            _walk(item, where, depth + 1, survey)
        elif isinstance(item, h5d.DatasetID):
            survey.bytes -= _check_dataset(item, where, survey)
            if survey.bytes < 0:
                raise DataFileError("its arrays together hold more than a dataset of "
                                    f"{survey.max_steps:,} steps may")  # fmt: skip


def _check_dataset(item, where: str, survey: _Survey) -> int:
    """Refuse an array (a DatasetID) stored outside the file, of too many rows or
    bytes, with too large chunks, or filtered; else its size in bytes (as read,
    uncompressed)."""
    from h5py import h5d

    plist = item.get_create_plist()
    layout = plist.get_layout()
    if layout == h5d.VIRTUAL:
        raise DataFileError(f"{where} is a virtual dataset (its data lies in other files)")
    if plist.get_external_count() > 0:
        name = plist.get_external(0)[0].decode("utf-8", "replace")
        raise DataFileError(f"{where} stores its data in another file ({name!r}); a "
                            "dataset's data must be in its own file")  # fmt: skip
    shape, dtype = tuple(item.shape or ()), item.dtype
    if shape and shape[0] > survey.max_steps + 1:
        raise DataFileError(f"{where} has {shape[0]:,} rows, more than the "
                            f"{survey.max_steps:,} steps a dataset may hold")  # fmt: skip
    if layout == h5d.CHUNKED and _product(plist.get_chunk()) * dtype.itemsize \
            > MAX_CHUNK_BYTES:  # fmt: skip
        raise DataFileError(f"{where} is stored in chunks larger than "
                            f"{MAX_CHUNK_BYTES // 2**20} MiB")  # fmt: skip
    filters = [plist.get_filter(i) for i in range(plist.get_nfilters())]
    codes = tuple(f[0] for f in filters)
    if any(code not in _INFLATED for code in codes):
        names = ", ".join(f[3].decode("ascii", "replace") or str(f[0]) for f in filters)
        raise DataFileError(f"{where} is filtered ({names}): hfdlab reads arrays "
                            "stored plain, or compressed with gzip (and shuffle)")  # fmt: skip
    if codes and _product(-(-s // c) for s, c in zip(shape, plist.get_chunk(), strict=True)) \
            > MAX_COMPRESSED_CHUNKS:  # fmt: skip
        raise DataFileError(f"{where} is compressed in more than "
                            f"{MAX_COMPRESSED_CHUNKS:,} chunks")  # fmt: skip
    survey.arrays[where] = (shape, dtype, codes)
    return _product(shape) * dtype.itemsize


def _product(values) -> int:
    out = 1
    for v in values:
        out *= int(v)
    return out


def _source(group) -> object:
    """An episode's ``source`` attribute when it is a short string, else None."""
    import h5py

    if "source" not in group.attrs:
        return None
    attr = h5py.h5a.open(group.id, b"source")
    if attr.shape != () or h5py.check_string_dtype(attr.dtype) is None \
            or attr.get_storage_size() > 1024:  # fmt: skip
        return None
    value = group.attrs["source"]
    return value.decode("utf-8", "replace") if isinstance(value, bytes) else value
