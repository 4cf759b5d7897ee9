"""A sweep's result store: a folder that a sweep fills one cell at a time.

    DIR/sweep.json                the sweep's definition, written first
    DIR/cells/<cell>.parquet      one file per finished cell, tidy rows (below)
    DIR/partial/<cell>/s<k>.npy   the finished sessions of a cell under way

Each file is written whole to a temporary name and renamed into place, so a cell is
either stored completely or not at all: an interrupted sweep (ctrl-c, a killed
process, a lost worker) leaves finished cells, and of a cell under way the sessions
that finished; resuming runs only the rest. A cell is stored once, under its name
(its partial sessions are then deleted and never read again), so no row is ever
there twice.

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

import json
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from .params import RECORD_FIELDS
from .results import atomic_write
from .sweep import GRID_KEYS, Cell, CellResult, Sweep, SweepError

DEFINITION = "sweep.json"
CELLS = "cells"
PARTIAL = "partial"
_ARROW_TYPES = {float: pa.float64(), int: pa.int64(), str: pa.string(), bool: pa.bool_()}
_RECORD_TYPES = {"steps": pa.int64(), "return": pa.float64(), "backoffs": pa.int64(),
                 "robot_seconds": pa.float64(), "truncated": pa.bool_()}  # fmt: skip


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
    demo_set = None if cell.demo_set is None else cell.demo_set + 1
    columns["demo_set"] = pa.array([demo_set] * n, pa.int32())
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


class Store:
    """The folder of one sweep's results."""

    def __init__(self, folder: Path, sweep: Sweep):
        self.folder = folder
        self.sweep = sweep
        self.cells_folder = folder / CELLS
        self.partial_folder = folder / PARTIAL
        self.new = False

    # -- opening ----------------------------------------------------------------------

    @classmethod
    def open(cls, folder: str | Path, sweep: Sweep | None, resume: bool) -> Store:
        """The store for `sweep` in `folder`, checked but not yet touched: a new one
        where there is none (:meth:`prepare` creates it); with `resume`, an existing
        one of the same sweep (its own definition when `sweep` is None). Anything
        else is refused with a StoreError."""
        folder = Path(folder)
        definition = folder / DEFINITION
        if not definition.exists():
            if folder.exists() and not folder.is_dir():
                raise StoreError(f"{folder}: not a folder")
            if folder.is_dir() and any(folder.iterdir()):
                raise StoreError(f"{folder}: not a sweep store (no {DEFINITION}) and not empty")
            if sweep is None:
                raise StoreError(f"{folder}: no sweep to resume there (no {DEFINITION})")
            if not folder.parent.is_dir():
                raise StoreError(f"{folder}: no such folder {folder.parent}")
            store = cls(folder, sweep)
            store.new = True
            return store
        stored = read_definition(folder)
        if sweep is not None and not sweep.same_as(stored):
            raise StoreError(f"{folder}: holds a different sweep ({describe(stored)}); "
                             "choose another store")  # fmt: skip
        if not resume:
            raise StoreError(f"{folder}: holds this sweep already; --resume completes it, "
                             "--report shows it")  # fmt: skip
        store = cls(folder, stored)
        store.check_cells()
        return store

    @classmethod
    def read(cls, folder: str | Path) -> Store:
        """An existing store, to report on."""
        folder = Path(folder)
        if not (folder / DEFINITION).exists():
            raise StoreError(f"{folder}: not a sweep store (no {DEFINITION})")
        store = cls(folder, read_definition(folder))
        store.check_cells()
        return store

    def prepare(self) -> None:
        """Create a new store (its definition first), or clear the temporary files
        that the writes of a killed sweep left in an old one."""
        if self.new:
            self.cells_folder.mkdir(parents=True, exist_ok=True)
            text = json.dumps(self.sweep.to_dict(), indent=1).encode()
            atomic_write(self.folder / DEFINITION, lambda f: f.write(text))
            self.new = False
        else:
            for tmp in [*self.cells_folder.glob(".*.partial"),
                        *self.partial_folder.glob("*/.*.partial")]:  # fmt: skip
                tmp.unlink(missing_ok=True)
            for cell_id in self.done():
                self._forget_sessions(cell_id)

    # -- cells ------------------------------------------------------------------------

    def path(self, cell_id: str) -> Path:
        return self.cells_folder / f"{cell_id}.parquet"

    def done(self) -> set[str]:
        """The cells stored."""
        if not self.cells_folder.is_dir():
            return set()
        return {p.stem for p in self.cells_folder.glob("*.parquet")}

    def check_cells(self) -> None:
        """StoreError if a stored file is not a whole cell of this sweep."""
        planned = {c.id: c for c in self.sweep.cells()}
        expected = schema(self.sweep)
        rows = self.sweep.experiment.sessions * self.sweep.experiment.episodes
        for cell_id in sorted(self.done()):
            path = self.path(cell_id)
            if cell_id not in planned:
                raise StoreError(f"{path}: not a cell of this sweep")
            try:
                meta = pq.read_metadata(path)
                file_schema = pq.read_schema(path)
            except (OSError, pa.ArrowException) as exc:
                raise StoreError(f"{path}: unreadable ({exc})") from None
            stored_id = (file_schema.metadata or {}).get(b"hfdlab.cell", b"").decode()
            if (stored_id != cell_id or meta.num_rows != rows
                    or not file_schema.remove_metadata().equals(expected)):  # fmt: skip
                raise StoreError(f"{path}: not a whole cell of this sweep")
        if self.partial_folder.is_dir():
            for folder in sorted(self.partial_folder.iterdir()):
                if folder.name not in planned or not folder.is_dir():
                    raise StoreError(f"{folder}: not a cell of this sweep")
                self.sessions_of(folder.name)

    def write(self, cell: Cell, result: CellResult) -> None:
        """Store a finished cell atomically (the sessions stored before it ran filled
        in), then forget its partial sessions."""
        for session, records in self.sessions_of(cell.id).items():
            result.records[session] = records
        table = cell_table(self.sweep, cell, result)
        atomic_write(self.path(cell.id), lambda f: pq.write_table(table, f))
        self._forget_sessions(cell.id)

    # -- the finished sessions of cells under way ---------------------------------------

    def write_session(self, cell_id: str, session: int, records: np.ndarray) -> None:
        """Store one finished session of a cell under way (none once the cell is)."""
        if self.path(cell_id).exists():
            return
        folder = self.partial_folder / cell_id
        folder.mkdir(parents=True, exist_ok=True)
        data = np.ascontiguousarray(records, dtype=np.float64)
        atomic_write(folder / f"s{session}.npy", lambda f: np.save(f, data))

    def sessions_of(self, cell_id: str) -> dict[int, np.ndarray]:
        """The stored sessions of a cell under way: session -> (episodes, 5) records."""
        folder = self.partial_folder / cell_id
        if not folder.is_dir():
            return {}
        e = self.sweep.experiment
        out = {}
        for path in sorted(folder.glob("s*.npy")):
            session = path.stem[1:]
            if not session.isdigit() or not 0 <= int(session) < e.sessions:
                raise StoreError(f"{path}: not a session of this sweep")
            try:
                records = np.load(path, allow_pickle=False)
            except (OSError, ValueError) as exc:
                raise StoreError(f"{path}: unreadable ({exc})") from None
            if records.shape != (e.episodes, len(RECORD_FIELDS)) or records.dtype != np.float64:
                raise StoreError(f"{path}: not a whole session of this sweep")
            out[int(session)] = records
        return out

    def _forget_sessions(self, cell_id: str) -> None:
        folder = self.partial_folder / cell_id
        if folder.is_dir():
            for path in folder.iterdir():
                path.unlink(missing_ok=True)
            folder.rmdir()

    # -- reading ----------------------------------------------------------------------

    def steps(self, cell_id: str) -> np.ndarray:
        """(sessions, episodes) steps of a stored cell."""
        e = self.sweep.experiment
        column = pq.read_table(self.path(cell_id), columns=["steps"]).column(0)
        return column.to_numpy().reshape(e.sessions, e.episodes)

    def records(self, cell_id: str) -> np.ndarray:
        """(sessions, episodes, 5) records of a stored cell, as run_experiment gave them."""
        e = self.sweep.experiment
        table = pq.read_table(self.path(cell_id), columns=list(RECORD_FIELDS))
        columns = [table.column(name).to_numpy().astype(np.float64) for name in RECORD_FIELDS]
        return np.stack(columns, axis=-1).reshape(e.sessions, e.episodes, len(RECORD_FIELDS))

    def coverage(self, cell_id: str) -> float | None:
        value = pq.read_table(self.path(cell_id), columns=["coverage"]).column(0)[0].as_py()
        return None if value is None else float(value)

    def table(self) -> pa.Table:
        """Every stored row, cells in the sweep's order."""
        done = self.done()
        parts = [pq.read_table(self.path(c.id)) for c in self.sweep.cells() if c.id in done]
        if not parts:
            return schema(self.sweep).empty_table()
        return pa.concat_tables([p.replace_schema_metadata(None) for p in parts])


def read_definition(folder: Path) -> Sweep:
    path = folder / DEFINITION
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise StoreError(f"{path}: {exc.strerror}") from None
    if len(raw) > 16 << 20:
        raise StoreError(f"{path}: too large to be a sweep definition")
    try:
        data = json.loads(raw)
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise StoreError(f"{path}: not JSON ({exc})") from None
    try:
        return Sweep.from_dict(data, str(path))
    except SweepError as exc:
        raise StoreError(str(exc)) from None


def describe(sweep: Sweep) -> str:
    """A short line: the sweep's name, keys and size."""
    e = sweep.experiment
    keys = ", ".join(sweep.keys) or "no keys"
    return (f"{sweep.name}: {keys}; {len(sweep.points)} points × {sweep.demo_sets} demo sets, "
            f"{e.sessions} sessions × {e.episodes} episodes, seed {e.seed}")
