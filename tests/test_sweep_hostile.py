"""A sweep store received from someone else, or met in a bad state: links that lead out
of it, FIFOs and devices in it, damaged cells and sessions, a definition built to
hurt the parser, two sweeps writing at once, a full disk, a name the system refuses.
Each is one line and exit 2, and nothing outside the store (nor in it) is touched."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from hfdlab.core.sweep_store import Store
from hfdlab.tui.cli import main

from .hostile import hfdlab_many, one_line, snapshot

# Two sessions of six episodes, four cells: Q-learning, HAQL and HfDAQL at two τ.
FLAGS = ["--episodes", "6", "--sessions", "2", "--grid", "max_steps=3000", "tau=0.25,0.5",
         "--quiet", "--no-plots"]  # fmt: skip


def run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture(scope="module")
def finished(tmp_path_factory) -> Path:
    store = tmp_path_factory.mktemp("finished") / "store"
    assert main(["sweep", *FLAGS, "--store", str(store)]) == 0
    return store


@pytest.fixture
def store(finished, tmp_path) -> Path:
    """A copy of the finished store, to damage."""
    return Path(shutil.copytree(finished, tmp_path / "store"))


def cell_file(store: Path, algorithm: str = "hfdaql") -> Path:
    return sorted(store.glob(f"cells/{algorithm}-*.parquet"))[0]


def under_way(store: Path, algorithm: str = "hfdaql") -> tuple[Path, np.ndarray]:
    """Make one cell a cell under way: its file gone, its session 0 in partial/. The
    partial folder and that session's records (episodes, 5)."""
    path = cell_file(store, algorithm)
    records = Store.read(store).records(path.stem)[0]
    path.unlink()
    folder = store / "partial" / path.stem
    folder.mkdir(parents=True)
    np.save(folder / "s0.npy", records)
    return folder, records


def refused(capsys, store: Path, *words: str, argvs=None) -> None:
    """--resume and --report of `store` are each one line naming the store (and
    `words`), exit 2, and leave the store as it was."""
    before = snapshot(store)
    for argv in argvs or (["--resume", "--store", str(store)], ["--report", str(store)]):
        code, out, err = run(capsys, "sweep", *argv, "--quiet", "--no-plots")
        line = one_line(err)
        assert code == 2, out + err
        assert str(store) in line and all(w in line for w in words), line
    assert snapshot(store) == before


# -- 26.2: nothing below the store is followed out of it --------------------------------


def test_a_partial_cell_that_links_out_deletes_nothing_there(capsys, store, tmp_path):
    """A finished cell's partial folder is deleted on resume; a link in its place named
    another folder, whose files went."""
    victim = tmp_path / "victim"
    victim.mkdir()
    (victim / "thesis.tex").write_text("years of work")
    (victim / "s0.npy").write_bytes(b"not mine to delete")
    (store / "partial").mkdir(exist_ok=True)
    os.symlink(victim, store / "partial" / cell_file(store).stem)
    refused(capsys, store, f"partial/{cell_file(store).stem}", "symbolic link")
    assert sorted(p.name for p in victim.iterdir()) == ["s0.npy", "thesis.tex"]


def test_cells_that_link_out_get_no_parquet_written_there(capsys, store, tmp_path):
    outside = tmp_path / "outside"
    shutil.move(store / "cells", outside)
    os.symlink(outside, store / "cells")
    next(outside.glob("hfdaql-*.parquet")).unlink()  # one cell left to run
    before = snapshot(outside)
    refused(capsys, store, "cells is a symbolic link")
    assert snapshot(outside) == before


@pytest.mark.parametrize("member", ["sweep.json", "cell", "session", "partial", "lock"])
def test_every_member_of_a_store_is_refused_as_a_link(capsys, store, tmp_path, member):
    """Each member replaced by a link to a sound copy of itself outside the store: the
    link is refused (reading through it would read whatever it names)."""
    if member in ("session", "partial"):
        folder, _ = under_way(store)
        path = folder / "s0.npy" if member == "session" else folder
    else:
        path = {"sweep.json": store / "sweep.json", "cell": cell_file(store),
                "lock": store / "sweep.lock"}[member]  # fmt: skip
    copy = tmp_path / "copy"
    shutil.move(path, copy)
    os.symlink(copy, path)
    argvs = [["--resume", "--store", str(store)]] if member == "lock" else None
    refused(capsys, store, "symbolic link", argvs=argvs)


def test_a_lock_that_links_out_writes_nothing_there(capsys, store, tmp_path):
    outside = tmp_path / "precious"
    outside.write_text("keep me")
    (store / "sweep.lock").unlink()
    os.symlink(outside, store / "sweep.lock")
    refused(capsys, store, "sweep.lock is a symbolic link",
            argvs=[["--resume", "--store", str(store)]])  # fmt: skip
    assert outside.read_text() == "keep me"


# -- 26.3: one writer at a time ---------------------------------------------------------

_HOLDER = r"""
import sys
from hfdlab.core.sweep_store import Store
store = Store.open(sys.argv[1], None, resume=True)
store.prepare()
print("locked", flush=True)
sys.stdin.read()
"""


def test_a_second_sweep_on_a_store_in_use_is_one_line_naming_the_first(capsys, store):
    folder, kept = under_way(store)
    holder = subprocess.Popen([sys.executable, "-c", _HOLDER, str(store)], text=True,
                              stdin=subprocess.PIPE, stdout=subprocess.PIPE)  # fmt: skip
    try:
        assert holder.stdout.readline() == "locked\n"
        before = snapshot(store)
        code, out, err = run(capsys, "sweep", "--resume", "--store", str(store), "--quiet")
        line = one_line(err)
        assert code == 2, out + err
        assert f"in use by another hfdlab sweep (pid {holder.pid})" in line
        assert snapshot(store) == before  # its kept session too
    finally:
        holder.communicate("", timeout=30)
    # once the first is done, the store is free, and the kept session is the cell's
    code, out, err = run(capsys, "sweep", "--resume", "--store", str(store), "--quiet",
                         "--no-plots")  # fmt: skip
    assert code == 0, err
    assert np.array_equal(Store.read(store).records(folder.name)[0], kept)


def test_a_cell_is_never_stored_with_a_session_that_went_meanwhile(store):
    """The race that stored a session of zeros: a cell run without its kept session 0,
    which another writer removed before the cell was stored."""
    from hfdlab.core.executors import LocalPool

    folder, _ = under_way(store)
    s = Store.open(store, None, resume=True)
    (cell,) = [c for c in s.sweep.cells() if c.id == folder.name]
    with LocalPool(1) as pool:
        (result,) = pool.run([cell], s.sweep.map, {cell.id: (1,)})
    shutil.rmtree(folder)
    with pytest.raises(ValueError, match="session 0 is gone"):
        s.write(cell, result, ran=(1,))
    assert not (store / "cells" / f"{cell.id}.parquet").exists()


# -- 26.4: no store file blocks or never ends --------------------------------------------


@pytest.mark.parametrize("member, kind", [
    ("sweep.json", "fifo"), ("sweep.json", "/dev/zero"), ("cell", "fifo"),
    ("cell", "/dev/zero"), ("session", "fifo"), ("lock", "fifo"),
])  # fmt: skip
def test_a_fifo_or_a_device_in_a_store_is_refused_at_once(store, member, kind):
    if member == "session":
        folder, _ = under_way(store)
        path = folder / "s0.npy"
    else:
        path = {"sweep.json": store / "sweep.json", "cell": cell_file(store),
                "lock": store / "sweep.lock"}[member]  # fmt: skip
    path.unlink()
    if kind == "fifo":
        os.mkfifo(path)
    else:
        os.symlink(kind, path)
    argvs = [["sweep", "--resume", "--store", str(store), "--quiet", "--no-plots"]]
    if member != "lock":
        argvs.append(["sweep", "--report", str(store), "--no-plots"])
    for code, err in hfdlab_many(argvs, each=20):
        assert code == 2, err
        assert str(store) in one_line(err)


# -- 27.5: damaged cells and sessions are refused ------------------------------------------


def _damage_session(records: np.ndarray, how: str) -> np.ndarray:
    damaged = records.copy()
    if how == "nan":
        damaged[:] = np.nan
    elif how == "negative steps":
        damaged[2, 0] = -5
    elif how == "huge steps":
        damaged[2, 0] = 1e18
    elif how == "inf return":
        damaged[0, 1] = np.inf
    return damaged


@pytest.mark.parametrize("how", ["nan", "negative steps", "huge steps", "inf return"])
def test_a_damaged_partial_session_is_refused_before_anything_runs(capsys, store, how):
    folder, records = under_way(store)
    np.save(folder / "s0.npy", _damage_session(records, how))
    refused(capsys, store, f"partial/{folder.name}/s0.npy")
    assert not (store / "cells" / f"{folder.name}.parquet").exists()


def _rewrite_cell(path: Path, column: str, change) -> None:
    table = pq.read_table(path)
    i = table.schema.get_field_index(column)
    values = change(table.column(column).to_numpy().copy())
    field = table.schema.field(i)
    table = table.set_column(i, field, pa.array(values, field.type))
    pq.write_table(table, path)


@pytest.mark.parametrize("column, change", [
    ("return", lambda v: np.full_like(v, np.nan)),
    ("steps", lambda v: np.where(np.arange(len(v)) == 3, -9223372036854775808, v)),
    ("steps", lambda v: v * 0),
    ("backoffs", lambda v: v + 10**6),
    ("robot_seconds", lambda v: -v),
    ("coverage", lambda v: np.full_like(v, 7.0)),
    ("session", lambda v: np.ones_like(v)),
])  # fmt: skip
def test_a_damaged_cell_is_refused_and_the_report_never_reaches_the_plots(capsys, store,
                                                                          column, change):
    _rewrite_cell(cell_file(store), column, change)
    # the cell keeps its name, schema and row count: only its values lie
    for argv in (["--report", str(store)], ["--resume", "--store", str(store)]):
        code, out, err = run(capsys, "sweep", *argv)  # with the plots
        assert code == 2, out + err
        assert cell_file(store).name in one_line(err)


# -- 27.7: a definition made to hurt the parser; cells/ a file -----------------------------


def _edit_definition(store: Path, edit) -> None:
    text = (store / "sweep.json").read_text()
    (store / "sweep.json").write_text(edit(text, json.loads(text)))


@pytest.mark.parametrize("edit, words", [
    (lambda t, d: "[" * 200_000 + "]" * 200_000, "nested too deeply"),
    (lambda t, d: t.replace('"episodes": 6', '"episodes": Infinity'), "Infinity"),
    (lambda t, d: t.replace('"coverage_tolerance": 0.02', f'"coverage_tolerance": {10**400}'),
     "401 digits"),
    (lambda t, d: t.replace('"seed": 0', f'"seed": {"7" * 5000}'), "5,000 digits"),
    (lambda t, d: t.replace('"episodes": 6', '"episodes": 1e400'), "beyond any float"),
    (lambda t, d: t.replace('"episodes": 6', '"episodes": "6"'), 'episodes = "6" is not'),
    (lambda t, d: t.replace('"sessions": 2', '"sessions": 2.5'), "sessions = 2.5 is not"),
])  # fmt: skip
def test_a_definition_built_to_hurt_is_one_line(capsys, store, edit, words):
    _edit_definition(store, edit)
    refused(capsys, store, "sweep.json", words)


def test_a_store_whose_cells_is_a_file_is_refused_before_anything_runs(capsys, store):
    shutil.rmtree(store / "cells")
    (store / "cells").write_bytes(b"")
    refused(capsys, store, "cells is not a folder")  # and nothing ran: the store is as it was


# -- 27.8: a full disk ----------------------------------------------------------------------


@pytest.fixture
def small_disk(tmp_path):
    """A 64 KiB tmpfs (this test needs root to mount it: it fails, not skips, without)."""
    disk = tmp_path / "disk"
    disk.mkdir()
    subprocess.run(["mount", "-t", "tmpfs", "-o", "size=64k", "tmpfs", str(disk)], check=True)
    try:
        yield disk
    finally:
        subprocess.run(["umount", "-l", str(disk)], check=True)


def test_a_full_disk_is_one_line_and_leaves_a_store_that_resumes(capsys, small_disk, tmp_path):
    store = small_disk / "store"
    argv = ["sweep", "--episodes", "400", "--sessions", "2", "--grid", "max_steps=200",
            "tau=0.25,0.5,0.75", "--quiet", "--no-plots", "--workers", "1"]  # fmt: skip
    code, out, err = run(capsys, *argv, "--store", str(store))
    assert code == 2, out + err
    assert "No space left on device" in one_line(err) and str(store) in err
    # What is there is whole: the definition, whole cells, whole sessions, no temporary
    # file; moved to a disk with room, it resumes to the sweep a full run stores.
    assert not [p for p in store.rglob(".*")]
    moved = Path(shutil.copytree(store, tmp_path / "moved"))
    Store.read(moved)
    code, out, err = run(capsys, *argv, "--store", str(moved), "--resume")
    assert code == 0, err
    whole = tmp_path / "whole"
    assert main([*argv, "--store", str(whole)]) == 0
    capsys.readouterr()
    a, b = Store.read(moved), Store.read(whole)
    assert a.done() == b.done() and len(a.done()) == len(a.sweep.cells())
    for cell_id in a.done():
        assert np.array_equal(a.records(cell_id), b.records(cell_id))


def test_a_disk_too_full_for_the_definition_leaves_no_half_store(capsys, small_disk):
    filler = small_disk / "filler"
    with open(filler, "wb") as f, pytest.raises(OSError):
        f.write(b"x" * (1 << 20))
    store = small_disk / "store"
    code, out, err = run(capsys, "sweep", *FLAGS, "--store", str(store))
    assert code == 2, out + err
    assert "No space left on device" in one_line(err)
    assert not (store / "sweep.json").exists()
    filler.unlink()  # room again: the store is still new, not half made
    code, out, err = run(capsys, "sweep", *FLAGS, "--store", str(store))
    assert code == 0, err


# -- 27.9: a name longer than the system allows --------------------------------------------


@pytest.mark.parametrize("flags", [["--store"], ["--resume", "--store"], ["--report"]])
def test_a_store_name_longer_than_the_system_allows_is_one_line(capsys, tmp_path, flags):
    name = str(tmp_path / ("s" * 5000))
    argv = flags + [name] if flags[0] == "--report" else [*FLAGS, *flags, name]
    if flags == ["--resume", "--store"]:
        argv = ["--resume", "--store", name]
    code, out, err = run(capsys, "sweep", *argv)
    assert code == 2, out + err
    line = one_line(err)
    assert "File name too long" in line and len(line) < 300
    assert not any(tmp_path.iterdir())


def test_a_sound_store_still_reads_and_resumes(capsys, store):
    """The checks refuse only what is wrong: the finished store reports, and a cell
    under way resumes from its kept session."""
    folder, kept = under_way(store)
    code, out, err = run(capsys, "sweep", "--resume", "--store", str(store), "--quiet",
                         "--no-plots")  # fmt: skip
    assert code == 0, err
    assert "3 stored, 1 to run (1 of them partly stored)" in " ".join(out.split())
    assert np.array_equal(Store.read(store).records(folder.name)[0], kept)
    assert not (store / "partial" / folder.name).exists()
    code, out, err = run(capsys, "sweep", "--report", str(store))
    assert code == 0, err
