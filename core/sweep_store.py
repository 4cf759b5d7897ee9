"""A sweep's result store: a folder that a sweep fills one cell at a time.

    DIR/sweep.json                the sweep's definition, written first
    DIR/sweep.lock                held (flock) by the one sweep writing here; its pid
    DIR/cells/<cell>.parquet      one file per finished cell, tidy rows (below)
    DIR/partial/<cell>/s<k>.npy   the finished sessions of a cell under way

Each file is written whole to a temporary file and renamed into place, so a cell is
either stored completely or not at all: an interrupted sweep (ctrl-c, a killed
process, a lost worker, a full disk) leaves finished cells, and of a cell under way
the sessions that finished; resuming runs only the rest. A cell is stored once,
under its name (its partial sessions are then deleted and never read again), so no
row is ever there twice. One sweep writes at a time: a second is refused while the
first holds the lock.

A store is a folder one may receive from someone else, so it is read as such
(:mod:`hfdlab.sim.files`): nothing below it is followed if it is a link, for reading,
writing or deleting; only regular files are read, each up to a bound from the sweep's
size; and every cell and partial session is checked on reading (its shape, the
sweep's rows in order, finite records within their ranges), a damaged one refused.

The rows are tidy, one per (cell, session, episode), with the sweep's grid columns:
``cell, algorithm, <each grid key>, demo_set, session, episode, steps, return,
backoffs, robot_seconds, truncated, coverage``. A grid key that an algorithm does
not depend on is null in its rows (Q-learning's cells have no τ: they ran once for
every τ), as is coverage outside HfDAQL. demo_set is the demonstration set whose
sessions a row belongs to (a baseline's session k of set m meets the same starts as
HfDAQL's: the pairs of the paired tests). Sessions, episodes and demonstration sets
count from 1. pandas or polars read the folder ``DIR/cells``.
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import stat
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq

from hfdlab.sim.files import (
    TEMP_SUFFIX,
    FolderInUse,
    NotARegularFile,
    list_within,
    lock_within,
    open_dir_within,
    open_within,
    read_within,
    rmdir_within,
    unlink_within,
    unlock,
    write_within,
)

from .params import RECORD_FIELDS
from .sweep import (
    GRID_KEYS,
    MAX_CELLS,
    Cell,
    CellResult,
    Sweep,
    SweepError,
    parse_definition,
    uses_demonstrations,
)

DEFINITION = "sweep.json"
LOCK = "sweep.lock"
CELLS = "cells"
PARTIAL = "partial"
MAX_DEFINITION = 16 << 20  # bytes of sweep.json: a map and a few grids fit in far less
_ARROW_TYPES = {float: pa.float64(), int: pa.int64(), str: pa.string(), bool: pa.bool_()}
_RECORD_TYPES = {"steps": pa.int64(), "return": pa.float64(), "backoffs": pa.int64(),
                 "robot_seconds": pa.float64(), "truncated": pa.bool_()}  # fmt: skip
_NPY_HEADER = 4096  # bytes of a .npy file's header, at most, beside its data


class StoreError(SweepError):
    """A store that cannot be used for this sweep: one line naming it and why."""


def schema(sweep: Sweep) -> pa.Schema:
    grid = [pa.field(k, _ARROW_TYPES[GRID_KEYS[k]]) for k in sweep.keys]
    return pa.schema([
        pa.field("cell", pa.string()), pa.field("algorithm", pa.string()), *grid,
        pa.field("demo_set", pa.int32()), pa.field("session", pa.int32()),
        pa.field("episode", pa.int32()),
        *(pa.field(name, _RECORD_TYPES[name]) for name in RECORD_FIELDS),
        pa.field("coverage", pa.float64()),
    ])  # fmt: skip


def cell_table(sweep: Sweep, cell: Cell, result: CellResult) -> pa.Table:
    """A cell's tidy rows."""
    sessions, episodes, _ = result.records.shape
    n = sessions * episodes
    flat = result.records.reshape(n, len(RECORD_FIELDS))
    values = dict(cell.values)
    columns: dict[str, pa.Array] = {
        "cell": pa.array([cell.id] * n, pa.string()),
        "algorithm": pa.array([cell.algorithm] * n, pa.string()),
    }
    for key in sweep.keys:
        kind = _ARROW_TYPES[GRID_KEYS[key]]
        columns[key] = pa.array([values.get(key)] * n, kind)
    columns["demo_set"] = pa.array([_demo_set_column(cell)] * n, pa.int32())
    columns["session"] = pa.array(np.repeat(np.arange(1, sessions + 1, dtype=np.int32), episodes))
    columns["episode"] = pa.array(np.tile(np.arange(1, episodes + 1, dtype=np.int32), sessions))
    for i, name in enumerate(RECORD_FIELDS):
        column = flat[:, i]
        kind = _RECORD_TYPES[name]
        if kind == pa.int64():
            column = column.astype(np.int64)
        elif kind == pa.bool_():
            column = column != 0
        columns[name] = pa.array(column, kind)
    columns["coverage"] = pa.array([result.coverage] * n, pa.float64())
    meta = {"hfdlab.cell": cell.id, "hfdlab.demo_lengths": json.dumps(result.demo_lengths)}
    return pa.table(columns, schema=schema(sweep).with_metadata(meta))


def _demo_set_column(cell: Cell) -> int | None:
    return None if cell.demo_set is None else cell.demo_set + 1


def records_problem(records: np.ndarray, max_steps: int) -> str | None:
    """What is wrong with (..., 5) records of episodes cut at `max_steps` actions, or
    None: an episode takes 1 to max_steps actions, backs off at most once an action,
    is truncated (1) only at the cut, and its return and robot seconds are finite."""
    if not np.isfinite(records).all():
        return "holds a value that is not a finite number"
    steps, _, backoffs, seconds, truncated = np.moveaxis(records, -1, 0)
    if ((steps < 1) | (steps > max_steps) | (steps != np.round(steps))).any():
        return f"holds an episode's steps outside 1 … {max_steps:,}"
    if ((backoffs < 0) | (backoffs > steps) | (backoffs != np.round(backoffs))).any():
        return "holds back-offs outside 0 … the episode's steps"
    if (seconds < 0).any():
        return "holds negative robot seconds"
    if (((truncated != 0) & (truncated != 1)) | ((truncated == 1) & (steps != max_steps))).any():
        return "holds a truncation flag that is not 0, or 1 at the step limit"
    return None


@dataclass(frozen=True)
class StoredCell:
    """What a stored cell holds, checked: its records as run_experiment gave them."""

    records: np.ndarray  # (sessions, episodes, 5) float64
    coverage: float | None


class Store:
    """The folder of one sweep's results. Every file is reached through
    :mod:`hfdlab.sim.files`, relative to the folder, following no link in it."""

    def __init__(self, folder: Path, sweep: Sweep):
        self.folder = folder
        self.sweep = sweep
        self.cells_folder = folder / CELLS
        self.partial_folder = folder / PARTIAL
        self.new = False
        self._lock: int | None = None
        self._planned = {c.id: c for c in sweep.cells()}
        self._sound: dict[str, tuple] = {}  # cell -> the signature of the file checked

    # -- opening ----------------------------------------------------------------------

    @classmethod
    def open(cls, folder: str | Path, sweep: Sweep | None, resume: bool) -> Store:
        """The store for `sweep` in `folder`, checked but not yet touched: a new one
        where there is none (:meth:`prepare` creates it); with `resume`, an existing
        one of the same sweep (its own definition when `sweep` is None). Anything
        else is refused with a StoreError."""
        folder = Path(folder)
        with _refusals(folder):
            kind = _kind(folder)
            if kind == "store":
                stored = read_definition(folder)
                if sweep is not None and not sweep.same_as(stored):
                    raise StoreError(f"{_shown(folder)}: holds a different sweep "
                                     f"({describe(stored)}); choose another store")  # fmt: skip
                if not resume:
                    raise StoreError(f"{_shown(folder)}: holds this sweep already; --resume "
                                     "completes it, --report shows it")  # fmt: skip
                store = cls(folder, stored)
                store.check_cells()
                return store
            if sweep is None:
                raise StoreError(f"{_shown(folder)}: no sweep to resume there (no {DEFINITION})")
            store = cls(folder, sweep)
            store.new = True
            return store

    @classmethod
    def read(cls, folder: str | Path) -> Store:
        """An existing store, to report on (no lock: what it holds is whole)."""
        folder = Path(folder)
        with _refusals(folder):
            if _kind(folder) != "store":
                raise StoreError(f"{_shown(folder)}: not a sweep store (no {DEFINITION})")
            store = cls(folder, read_definition(folder))
            store.check_cells()
            return store

    def prepare(self) -> None:
        """Take the store's lock (StoreError while another sweep holds it), then create
        a new store (its definition first), or check an old one again and clear what
        the writes of a killed sweep left in it. Held until :meth:`close`."""
        with _refusals(self.folder):
            if self.new:
                with contextlib.suppress(FileExistsError):
                    os.mkdir(self.folder)
            self._take_lock()
            try:
                self._prepare()
            except BaseException:
                self.close()
                raise

    def _prepare(self) -> None:
        # Under the lock, what was checked before may have changed (another sweep
        # finished meanwhile): the checks again, then the changes.
        kind = _kind(self.folder)
        if self.new:
            if kind != "empty":
                raise StoreError(f"{_shown(self.folder)}: filled by another sweep meanwhile; "
                                 "choose another store or --resume")  # fmt: skip
            text = json.dumps(self.sweep.to_dict(), indent=1).encode()
            with _refusals(self.folder, DEFINITION, "cannot write"):
                write_within(self.folder, DEFINITION, lambda f: f.write(text))
            with _refusals(self.folder, CELLS, "cannot create"):
                os.close(open_dir_within(self.folder, CELLS, create=True))
            self.new = False
            return
        if kind != "store" or not self.sweep.same_as(read_definition(self.folder)):
            raise StoreError(f"{_shown(self.folder)}: changed by another sweep meanwhile")
        self.check_cells()
        for folder in (CELLS, *(f"{PARTIAL}/{c}" for c in self._partial_cells())):
            for name in _entries(self.folder, folder):
                if name.startswith(".") and name.endswith(TEMP_SUFFIX):
                    unlink_within(self.folder, f"{folder}/{name}")
        for cell_id in self.done():
            self._forget_sessions(cell_id)

    def _take_lock(self) -> None:
        try:
            self._lock = lock_within(self.folder, LOCK)
        except FolderInUse as busy:
            by = f" (pid {busy.holder})" if busy.holder.isdigit() else ""
            raise StoreError(f"{_shown(self.folder)}: in use by another hfdlab sweep{by}; "
                             "wait for it to end") from None  # fmt: skip

    def close(self) -> None:
        """Release the lock (if held)."""
        if self._lock is not None:
            unlock(self._lock)
            self._lock = None

    def __enter__(self) -> Store:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # -- cells ------------------------------------------------------------------------

    def path(self, cell_id: str) -> Path:
        return self.cells_folder / f"{cell_id}.parquet"

    def done(self) -> set[str]:
        """The cells stored."""
        return {name.removesuffix(".parquet") for name in _entries(self.folder, CELLS)
                if name.endswith(".parquet") and not name.startswith(".")}  # fmt: skip

    def _stored(self, cell_id: str) -> bool:
        return self._signature(cell_id) is not None

    def _signature(self, cell_id: str) -> tuple | None:
        """The inode, size and time of a cell's file (its own: a link is not followed),
        or None if there is none."""
        with _refusals(self.folder, CELLS):
            try:
                fd = open_dir_within(self.folder, CELLS)
            except FileNotFoundError:
                return None
        try:
            info = _lstat(fd, f"{cell_id}.parquet")
            return None if info is None else _signature_of(info)
        finally:
            os.close(fd)

    def check_cells(self) -> None:
        """StoreError if a stored file is not a whole, sound cell of this sweep, or a
        partial session not a sound session of a cell of it."""
        with _refusals(self.folder):
            for cell_id in sorted(self.done()):
                # Checked once: a file this store checked and nothing has replaced since
                # (the same inode, size and time) is the same file.
                if cell_id not in self._sound or self._sound[cell_id] != self._signature(cell_id):
                    self.cell(cell_id)
            for cell_id in self._partial_cells():
                self.sessions_of(cell_id)

    def cell(self, cell_id: str) -> StoredCell:
        """A stored cell, read and checked (StoreError names what is wrong)."""
        table, signature = self._checked_table(cell_id)
        e = self.sweep.experiment
        records = np.stack([table.column(name).to_numpy().astype(np.float64)
                            for name in RECORD_FIELDS], axis=-1)  # fmt: skip
        problem = records_problem(records, self._planned[cell_id].experiment.params.max_steps)
        if problem:
            raise StoreError(f"{_shown(self.folder)}/{CELLS}/{cell_id}.parquet: {problem}")
        coverage = table.column("coverage")[0].as_py()
        self._sound[cell_id] = signature
        return StoredCell(records.reshape(e.sessions, e.episodes, len(RECORD_FIELDS)),
                          None if coverage is None else float(coverage))  # fmt: skip

    def _checked_table(self, cell_id: str) -> tuple[pa.Table, tuple]:
        """A stored cell's rows, read from a bounded regular file inside the store (never
        a path handed to pyarrow), their layout checked against the sweep's; and the
        file's signature (see :meth:`_signature`)."""
        relative = f"{CELLS}/{cell_id}.parquet"
        shown = f"{_shown(self.folder)}/{relative}"
        cell = self._planned.get(cell_id)
        if cell is None:
            raise StoreError(f"{shown}: not a cell of this sweep")
        e = self.sweep.experiment
        rows = e.sessions * e.episodes
        limit = _cell_bytes(self.sweep, rows)
        with _refusals(self.folder), open_within(self.folder, relative, limit) as f:
            signature = _signature_of(os.fstat(f.fileno()))
            data = f.read(limit + 1)
        if len(data) > limit:
            raise StoreError(f"{shown}: grew while it was read")
        try:
            file = pq.ParquetFile(pa.BufferReader(data))
            meta, file_schema = file.metadata, file.schema_arrow
            stored_id = (file_schema.metadata or {}).get(b"hfdlab.cell", b"")
            if (stored_id != cell_id.encode() or meta.num_rows != rows
                    or not file_schema.remove_metadata().equals(schema(self.sweep))):  # fmt: skip
                raise StoreError(f"{shown}: not a whole cell of this sweep")
            # What it unpacks to is bounded as the file is: a small file of huge pages
            # is no cell.
            unpacked = sum(meta.row_group(g).total_byte_size for g in range(meta.num_row_groups))
            if unpacked > limit:
                raise StoreError(f"{shown}: unpacks to more than a cell of this sweep holds")
            table = file.read()
        except (OSError, pa.ArrowException) as exc:
            raise StoreError(f"{shown}: unreadable ({_brief(exc)})") from None
        problem = _table_problem(self.sweep, cell, table)
        if problem:
            raise StoreError(f"{shown}: {problem}")
        return table, signature

    def write(self, cell: Cell, result: CellResult, ran: tuple[int, ...] | None = None) -> None:
        """Store a finished cell atomically, then forget its partial sessions. `ran`:
        the sessions the cell ran (None: all); the others come from the partial
        sessions stored before it ran, and must all be there."""
        kept = self.sessions_of(cell.id)
        missing = [] if ran is None else \
            [s for s in range(self.sweep.experiment.sessions) if s not in ran and s not in kept]
        if missing:
            raise StoreError(f"{_shown(self.folder)}/{PARTIAL}/{cell.id}: session {missing[0]} "
                             "is gone, though the cell was run without it")  # fmt: skip
        for session, records in kept.items():
            if ran is None or session not in ran:
                result.records[session] = records
        table = cell_table(self.sweep, cell, result)
        relative = f"{CELLS}/{cell.id}.parquet"
        with _refusals(self.folder, relative, "cannot write"):
            write_within(self.folder, relative, lambda f: pq.write_table(table, f))
        self._forget_sessions(cell.id)

    # -- the finished sessions of cells under way ---------------------------------------

    def write_session(self, cell_id: str, session: int, records: np.ndarray) -> None:
        """Store one finished session of a cell under way (none once the cell is)."""
        if self._stored(cell_id):
            return
        data = np.ascontiguousarray(records, dtype=np.float64)
        relative = f"{PARTIAL}/{cell_id}/s{session}.npy"
        # Through Python's file writes: numpy writing to a real file on a full disk says
        # "N requested and M written", where the system's error says the disk is full.
        npy = io.BytesIO()
        np.save(npy, data, allow_pickle=False)
        with _refusals(self.folder, relative, "cannot write"):
            write_within(self.folder, relative, lambda f: f.write(npy.getbuffer()), create=True)

    def _partial_cells(self) -> list[str]:
        """The cells with a folder under partial/ (StoreError for anything else there)."""
        out = []
        for name, mode in sorted(_entries(self.folder, PARTIAL).items()):
            if name not in self._planned or not stat.S_ISDIR(mode):
                raise StoreError(f"{_shown(self.folder)}/{PARTIAL}/{name}: not a cell of "
                                 "this sweep" + (" (a symbolic link)" if stat.S_ISLNK(mode)
                                                 else ""))  # fmt: skip
            out.append(name)
        return out

    def sessions_of(self, cell_id: str) -> dict[int, np.ndarray]:
        """The stored sessions of a cell under way, checked: session -> (episodes, 5)
        records."""
        relative = f"{PARTIAL}/{cell_id}"
        cell = self._planned.get(cell_id)
        e = self.sweep.experiment
        out = {}
        with _refusals(self.folder):
            entries = _entries(self.folder, relative)
        for name in sorted(entries):
            if name.startswith(".") and name.endswith(TEMP_SUFFIX):
                continue
            shown = f"{_shown(self.folder)}/{relative}/{name}"
            session = name.removeprefix("s").removesuffix(".npy")
            if (cell is None or not session.isdigit() or len(session) > 7
                    or name != f"s{int(session)}.npy" or not int(session) < e.sessions):
                raise StoreError(f"{shown}: not a session of this sweep")
            with _refusals(self.folder):
                data = read_within(self.folder, f"{relative}/{name}",
                                   _NPY_HEADER + e.episodes * len(RECORD_FIELDS) * 8)
            records = _session_records(data, e.episodes)
            if records is None:
                raise StoreError(f"{shown}: not a whole session of this sweep")
            problem = records_problem(records, cell.experiment.params.max_steps)
            if problem:
                raise StoreError(f"{shown}: {problem}")
            out[int(session)] = records
        return out

    def _forget_sessions(self, cell_id: str) -> None:
        relative = f"{PARTIAL}/{cell_id}"
        with _refusals(self.folder):
            for name in _entries(self.folder, relative):
                unlink_within(self.folder, f"{relative}/{name}")
            rmdir_within(self.folder, relative)

    # -- reading ----------------------------------------------------------------------

    def records(self, cell_id: str) -> np.ndarray:
        """(sessions, episodes, 5) records of a stored cell, as run_experiment gave them."""
        return self.cell(cell_id).records

    def steps(self, cell_id: str) -> np.ndarray:
        """(sessions, episodes) steps of a stored cell."""
        return self.records(cell_id)[..., 0].astype(np.int64)

    def coverage(self, cell_id: str) -> float | None:
        return self.cell(cell_id).coverage

    def table(self) -> pa.Table:
        """Every stored row, cells in the sweep's order (each checked as it is read)."""
        done = self.done()
        parts = [self._checked_table(c.id)[0] for c in self.sweep.cells() if c.id in done]
        if not parts:
            return schema(self.sweep).empty_table()
        return pa.concat_tables([p.replace_schema_metadata(None) for p in parts])


# -- what the store's files may be ------------------------------------------------------


@contextlib.contextmanager
def _refusals(folder: Path, relative: str | None = None, doing: str | None = None):
    """A refused file or a system error inside the store as one StoreError line."""
    try:
        yield
    except StoreError:
        raise
    except NotARegularFile as exc:  # names its file relative to the store
        raise StoreError(f"{_shown(folder)}: {exc}") from None
    except OSError as exc:
        where = _shown(folder) + (f"/{relative}" if relative else "")
        reason = exc.strerror or str(exc)
        raise StoreError(f"{where}: {f'{doing} ({reason})' if doing else reason}") from None


def _shown(folder: Path) -> str:
    """The folder as a line shows it: a name longer than any system allows is cut."""
    text = str(folder)
    return text if len(text) <= 200 else f"{text[:60]}… ({len(text):,} characters)"


def _brief(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return text if len(text) <= 200 else text[:200] + "…"


def _kind(folder: Path) -> str:
    """"store" (it holds a definition), "empty" (a folder with nothing but a lock
    file) or "missing" (its parent is a folder); StoreError for anything else."""
    try:
        fd = open_dir_within(folder)
    except FileNotFoundError:
        if not folder.parent.is_dir():
            raise StoreError(f"{_shown(folder)}: no such folder {_shown(folder.parent)}") \
                from None
        return "missing"
    except NotADirectoryError:
        raise StoreError(f"{_shown(folder)}: not a folder") from None
    try:
        with os.scandir(fd) as entries:
            names = {entry.name for _, entry in zip(range(3), entries, strict=False)}
        if DEFINITION in names or _lstat(fd, DEFINITION) is not None:
            return "store"
    finally:
        os.close(fd)
    if names - {LOCK}:
        raise StoreError(f"{_shown(folder)}: not a sweep store (no {DEFINITION}) and not empty")
    return "empty"


def _signature_of(info: os.stat_result) -> tuple:
    return info.st_ino, info.st_size, info.st_mtime_ns, stat.S_IFMT(info.st_mode)


def _lstat(dir_fd: int, name: str) -> os.stat_result | None:
    try:
        return os.stat(name, dir_fd=dir_fd, follow_symlinks=False)
    except FileNotFoundError:
        return None


def _entries(folder: Path, relative: str, limit: int = MAX_CELLS + 10_000) -> dict[str, int]:
    """A folder of the store's entries and their kinds; {} if it is not there."""
    with _refusals(folder, relative):
        try:
            return list_within(folder, relative, max_entries=limit)
        except FileNotFoundError:
            return {}


def _cell_bytes(sweep: Sweep, rows: int) -> int:
    """At most how large a cell's Parquet file is (and what it unpacks to): far above
    what pyarrow writes for `rows` rows of the sweep's columns, far below a bomb."""
    return (1 << 20) + rows * (16 * len(schema(sweep)) + 256)


def _all_equal(column: pa.ChunkedArray, value) -> bool:
    if value is None:
        return column.null_count == len(column)
    if column.null_count:
        return False
    return bool(pc.all(pc.equal(column, pa.scalar(value, column.type))).as_py())


def _table_problem(sweep: Sweep, cell: Cell, table: pa.Table) -> str | None:
    """What is wrong with a cell's rows (their values checked by records_problem)."""
    e = sweep.experiment
    for name in ("session", "episode", *RECORD_FIELDS):
        if table.column(name).null_count:
            return f"has rows without {name}"
    values = dict(cell.values)
    expected = {"cell": cell.id, "algorithm": cell.algorithm,
                "demo_set": _demo_set_column(cell), **{k: values.get(k) for k in sweep.keys}}
    for name, value in expected.items():
        if not _all_equal(table.column(name), value):
            return f"holds rows of another cell (in its {name} column)"
    sessions = np.repeat(np.arange(1, e.sessions + 1), e.episodes)
    episodes = np.tile(np.arange(1, e.episodes + 1), e.sessions)
    if not (np.array_equal(table.column("session").to_numpy(), sessions)
            and np.array_equal(table.column("episode").to_numpy(), episodes)):  # fmt: skip
        return "does not hold each session's episodes once, in order"
    coverage = table.column("coverage")
    if uses_demonstrations(cell.algorithm):
        first = coverage[0].as_py()
        if first is None or not 0.0 <= first <= 1.0 or not _all_equal(coverage, first):
            return "holds a coverage that is not one share between 0 and 1"
    elif coverage.null_count != len(coverage):
        return f"holds a coverage, which {cell.algorithm} has not"
    return None


def _session_records(data: bytes, episodes: int) -> np.ndarray | None:
    """The records of a session's .npy bytes if they are (episodes, 5) float64, read
    from its header before any data (a header may claim any shape), else None."""
    from numpy.lib import format as npy

    buf = io.BytesIO(data)
    try:
        version = npy.read_magic(buf)
        if version == (1, 0):
            shape, fortran, dtype = npy.read_array_header_1_0(buf)
        elif version == (2, 0):
            shape, fortran, dtype = npy.read_array_header_2_0(buf)
        else:
            return None
    except (ValueError, SyntaxError):
        return None
    want = (episodes, len(RECORD_FIELDS))
    if shape != want or fortran or dtype not in (np.dtype("<f8"), np.dtype(">f8")):
        return None
    if len(data) - buf.tell() != episodes * len(RECORD_FIELDS) * 8:
        return None
    return np.frombuffer(data, dtype, offset=buf.tell()).reshape(want).astype(np.float64)


def read_definition(folder: Path) -> Sweep:
    """The sweep of a store's definition: a bounded regular file, parsed with bounded
    work (:func:`~hfdlab.core.sweep.parse_definition`)."""
    with _refusals(folder, DEFINITION, "cannot read"):
        raw = read_within(folder, DEFINITION, MAX_DEFINITION)
    try:
        return parse_definition(raw, f"{_shown(folder)}/{DEFINITION}")
    except SweepError as exc:
        raise StoreError(str(exc)) from None


def describe(sweep: Sweep) -> str:
    """A short line: the sweep's name, keys and size."""
    e = sweep.experiment
    keys = ", ".join(sweep.keys) or "no keys"
    return (f"{sweep.name}: {keys}; {len(sweep.points)} points × {sweep.demo_sets} demo sets, "
            f"{e.sessions} sessions × {e.episodes} episodes, seed {e.seed}")
