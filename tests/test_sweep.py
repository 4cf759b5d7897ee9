"""Sweeps as a researcher meets them: a grid of protocols, stored cell by cell, resumed
after a kill, the same from the local pool and from a Dask cluster, and one line and
exit 2 for every mistake, the store untouched."""

import contextlib
import io
import os
import shutil
import signal
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from hfdlab.core.executors import DaskCluster, LocalPool
from hfdlab.core.experiment import demonstration_set, run_experiment
from hfdlab.core.params import Experiment, Params
from hfdlab.core.sweep import (
    GRID_KEYS,
    Sweep,
    SweepError,
    inputs,
    parse_grid,
    point_experiment,
    run_cell,
)
from hfdlab.core.sweep_store import Store
from hfdlab.sim.maps import load_map
from hfdlab.tui.cli import main

SMALL = Experiment(episodes=6, sessions=2, params=Params(max_steps=3000))
SMALL_FLAGS = ["--episodes", "6", "--sessions", "2", "--grid", "max_steps=3000"]
HFDLAB = [sys.executable, "-m", "hfdlab.tui.cli"]


def small_sweep(*axes: str, demo_sets: int = 1, exp: Experiment = SMALL) -> Sweep:
    sweep = Sweep((parse_grid(list(axes)),), exp, demo_sets, load_map(None))
    sweep.check()
    return sweep


def snapshot(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*"))
            if p.is_file()}  # fmt: skip


def run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


# -- the grid and its cells --------------------------------------------------------------


@pytest.mark.parametrize("words, problem", [
    (["tua=0.5"], "unknown grid key 'tua' (choose from alpha"),
    (["tau="], "grid key 'tau' has no values"),
    (["tau=,,"], "grid key 'tau' has no values"),
    (["tau"], "'tau' is not KEY=V1,V2,..."),
    (["radius=2.5"], "radius='2.5' is not a whole number"),
    (["tau=0.5", "tau=0.25"], "grid key 'tau' is given twice"),
    (["eta=5,5"], "grid key 'eta' has a value twice"),
])  # fmt: skip
def test_a_bad_grid_names_its_problem(words, problem):
    with pytest.raises(SweepError) as info:
        parse_grid(words)
    assert problem in str(info.value)


def test_a_grid_point_out_of_range_is_refused_before_anything_runs():
    with pytest.raises(SweepError, match=r"at tau=1.5: tau = 1.5 is outside \[0, 1\]"):
        small_sweep("tau=0.5,1.5")


def test_the_baselines_of_a_sweep_over_hfdaqls_parameters_run_once():
    sweep = small_sweep("tau=0.25,0.5", "eta=5,10", "radius=2,4", demo_sets=3)
    cells = sweep.cells()
    assert len(sweep.points) == 8
    assert [sum(c.algorithm == a for c in cells) for a in ("q", "haql", "hfdaql")] == [1, 1, 24]
    assert cells[0].algorithm == "q"  # the longest first
    assert len({c.id for c in cells}) == len(cells)
    # a sweep over α changes every algorithm: each point has its own baselines
    assert len(small_sweep("alpha=0.1,0.2").cells()) == 6


@pytest.mark.parametrize("algorithm", ["q", "haql", "hfdaql"])
def test_an_algorithm_ignores_the_keys_it_is_said_not_to_depend_on(lab, algorithm):
    """The sharing of cells is only sound if this holds: change every key outside an
    algorithm's inputs and its records stay the same, bit for bit."""
    exp = replace(SMALL, algorithms=(algorithm,), episodes=3)
    changed = {"xi": 3.0, "eta": 2.0, "tau": 0.9, "radius": 1, "adhoc": 40.0, "demos": 1}
    others = {k: v for k, v in changed.items() if k not in inputs(algorithm)}
    assert set(changed) <= set(GRID_KEYS)
    base = run_experiment(lab, exp, demonstration_set(lab, exp), workers=1)
    moved = point_experiment(exp, tuple(others.items()))
    again = run_experiment(lab, moved, demonstration_set(lab, moved), workers=1)
    assert np.array_equal(base.records, again.records)
    # ... and a key it does depend on does change them
    if algorithm != "q":
        key = "xi"
        bumped = point_experiment(exp, ((key, 3.0),))
        third = run_experiment(lab, bumped, demonstration_set(lab, bumped), workers=1)
        assert not np.array_equal(base.records, third.records)


def test_a_cell_is_what_hfdlab_train_computes(lab):
    """The same experiment code: the protocol's records, algorithm by algorithm."""
    sweep = small_sweep("tau=0.5")
    trained = run_experiment(lab, sweep.experiment)
    point = sweep.points[0]
    for a, name in enumerate(sweep.experiment.algorithms):
        (cell,) = sweep.cells_of(point)[name]
        result = run_cell(cell, sweep.map)
        assert np.array_equal(result.records, trained.records[a])
    assert result.coverage == trained.coverage


def test_run_experiment_hands_out_every_chunk_as_it_finishes(lab):
    exp = Experiment(episodes=60, sessions=2, params=Params(max_steps=3000))
    seen = {}

    def on_chunk(a, session, first, records):
        assert not records.flags.writeable
        seen[(a, session, first)] = records.copy()

    results = run_experiment(lab, exp, on_chunk=on_chunk, workers=2)
    assert sorted(k[2] for k in seen if k[:2] == (0, 0)) == [0, 1, 26, 51]
    for a in range(3):
        for s in range(2):
            parts = [seen[(a, s, first)] for first in (0, 1, 26, 51)]
            assert np.array_equal(np.concatenate(parts), results.records[a, s])


# -- the store ---------------------------------------------------------------------------


def test_local_pool_and_dask_give_identical_stores_even_when_a_dask_worker_dies(tmp_path):
    from distributed import LocalCluster

    exp = replace(SMALL, episodes=30, sessions=3, params=Params(max_steps=50_000))
    sweep = small_sweep("tau=0.25,0.5", demo_sets=2, exp=exp)
    stores = {}
    with LocalPool(2) as pool:
        stores["local"] = _fill(tmp_path / "local", sweep, pool)
    cluster = LocalCluster(n_workers=2, threads_per_worker=1, host="127.0.0.1",
                           dashboard_address=None, processes=True)  # fmt: skip
    with cluster, DaskCluster(cluster.scheduler_address, timeout=30) as dask:
        assert "2 workers" in dask.describe()
        victim = dask.pids()[0]
        stores["dask"] = _fill(tmp_path / "dask", sweep, dask,
                               after_first=lambda: os.kill(victim, signal.SIGKILL))
        assert victim not in dask.pids()  # it died; its nanny started another
    assert len(stores["local"]) == 1 + len(sweep.cells())
    assert stores["local"] == stores["dask"]  # the same files, byte for byte


def _fill(folder: Path, sweep: Sweep, executor, after_first=None) -> dict[str, bytes]:
    store = Store.open(folder, sweep, resume=False)
    store.prepare()
    cells = {c.id: c for c in sweep.cells()}
    for n, result in enumerate(executor.run(list(cells.values()), sweep.map)):
        assert not store.path(result.cell_id).exists()  # each cell once
        store.write(cells[result.cell_id], result)
        if n == 0 and after_first is not None:
            after_first()
    return snapshot(folder)


def test_a_worker_that_dies_mid_cell_costs_only_that_cell(tmp_path):
    exp = replace(SMALL, episodes=40, sessions=4, params=Params(max_steps=100_000))
    sweep = small_sweep("alpha=0.1,0.2", exp=exp)
    cells = sweep.cells()
    with LocalPool(2) as pool:
        results = pool.run(cells, sweep.map)
        first = next(results)
        victim = pool.pids()[0]
        os.kill(victim, signal.SIGKILL)
        rest = list(results)
        assert victim not in pool.pids()
    ids = [first.cell_id, *(r.cell_id for r in rest)]
    assert sorted(ids) == sorted(c.id for c in cells)  # each cell once
    with LocalPool(1) as pool:
        again = {r.cell_id: r for r in pool.run(cells, sweep.map)}
    for r in (first, *rest):
        assert np.array_equal(r.records, again[r.cell_id].records)


def test_a_sweep_killed_halfway_resumes_with_each_cell_once(tmp_path):
    store = tmp_path / "store"
    argv = [*HFDLAB, "sweep", "--episodes", "30", "--sessions", "3", "--demo-sets", "4",
            "--grid", "tau=0.25,0.5,0.75", "radius=2,4", "--store", str(store), "--quiet",
            "--no-plots", "--workers", "2"]  # fmt: skip
    sweep_cells = 2 + 3 * 2 * 4
    proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and len(list(store.glob("cells/*.parquet"))) < 5:
        assert proc.poll() is None, proc.communicate()
        time.sleep(0.05)
    proc.kill()  # SIGKILL: no chance to tidy up
    proc.communicate(timeout=30)
    stored_before = {p.name: p.read_bytes() for p in store.glob("cells/*.parquet")}
    assert 5 <= len(stored_before) < sweep_cells
    done = subprocess.run([*argv, "--resume"], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    said = " ".join(done.stdout.split())
    assert f"{len(stored_before)} stored, {sweep_cells - len(stored_before)} to run" in said
    files = list(store.glob("cells/*"))
    assert len(files) == sweep_cells and all(p.suffix == ".parquet" for p in files)
    for name, data in stored_before.items():  # finished cells were not computed again
        assert (store / "cells" / name).read_bytes() == data
    table = pq.read_table(store / "cells")
    keys = list(zip(*(table.column(c).to_pylist() for c in ("cell", "session", "episode")),
                    strict=True))  # fmt: skip
    assert len(keys) == len(set(keys)) == sweep_cells * 3 * 30


def test_a_cell_killed_mid_way_keeps_its_finished_sessions(tmp_path):
    """The sessions a cell finished before its sweep was killed are stored as they
    finish (streamed from the worker), and resuming runs only the others: the cell
    then holds exactly what an uninterrupted run gives."""
    store = tmp_path / "store"
    argv = [*HFDLAB, "sweep", "--algorithms", "q", "--episodes", "1000", "--sessions", "12",
            "--grid", "alpha=0.25", "--store", str(store), "--quiet", "--no-plots",
            "--workers", "1"]  # fmt: skip
    proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 300
    while time.monotonic() < deadline and len(list(store.glob("partial/*/s*.npy"))) < 2:
        assert proc.poll() is None, proc.communicate()
        time.sleep(0.01)
    proc.kill()
    proc.communicate(timeout=30)
    kept = sorted(p.name for p in store.glob("partial/*/s*.npy"))
    assert not list(store.glob("cells/*.parquet")), "the cell finished before the kill"
    assert 2 <= len(kept) < 12
    done = subprocess.run([*argv, "--resume"], capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    assert "0 stored, 1 to run (1 of them partly stored)" in " ".join(done.stdout.split())
    assert not store.joinpath("partial").exists() or not any(store.joinpath("partial").iterdir())
    (cell,) = Store.read(store).sweep.cells()
    with LocalPool(1) as pool:
        (whole,) = pool.run([cell], load_map(None))
    table = pq.read_table(store / "cells" / f"{cell.id}.parquet")
    steps = table.column("steps").to_numpy().reshape(12, 1000)
    assert np.array_equal(steps, whole.records[:, :, 0])


def test_ctrl_c_stops_a_sweep_and_says_how_to_resume(tmp_path):
    store = tmp_path / "store"
    argv = [*HFDLAB, "sweep", "--episodes", "200", "--sessions", "4", "--grid",
            "alpha=0.1,0.15,0.2,0.25", "--store", str(store), "--quiet", "--no-plots"]
    proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)  # fmt: skip
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and not list(store.glob("cells/*.parquet")):
        assert proc.poll() is None, proc.communicate()
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGINT)  # what the terminal sends to the whole group
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "cells stored; hfdlab sweep --resume --store" in err
    assert "Traceback" not in err
    assert not list(store.glob("cells/.*"))


@pytest.fixture(scope="module")
def finished(tmp_path_factory):
    """A small finished sweep: its store and what the run printed."""
    store = tmp_path_factory.mktemp("finished") / "store"
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        code = main(["sweep", *SMALL_FLAGS, "tau=0.25,0.5", "eta=5,10", "--store", str(store),
                     "--quiet"])  # fmt: skip
    assert code == 0
    return store, out.getvalue()


@pytest.fixture
def store(finished, tmp_path) -> Path:
    """A copy of the finished sweep's store, to damage."""
    return Path(shutil.copytree(finished[0], tmp_path / "store"))


def test_report_prints_what_the_run_printed(capsys, finished):
    store, out = finished
    assert "6 cells (1 Q-learning, 1 HAQL (ad hoc), 4" in out
    assert "eta \\ tau" in out  # the heat map
    code, report, err = run(capsys, "sweep", "--report", str(store))
    assert code == 0, err
    assert report in out and "early" in report and "×Q" in report


# -- mistakes ----------------------------------------------------------------------------


@pytest.mark.parametrize("argv, words", [
    (["--grid", "tua=0.5"], "unknown grid key 'tua'"),
    (["--grid", "tau="], "grid key 'tau' has no values"),
    (["--grid", "tau=2"], "tau = 2.0 is outside"),
    (["--scheduler", "tcp://127.0.0.1:9", "--grid", "tau=0.5"], "cannot reach the Dask"),
    (["--scheduler", "localhost", "--grid", "tau=0.5"], "not tcp://HOST:PORT"),
    (["--grid", "tau=0.5", "--preset", "demonstration-study"], "not allowed with argument"),
    (["--demo-sets", "0", "--grid", "tau=0.5"], "demo sets = 0 must be between"),
])  # fmt: skip
def test_sweep_mistakes_are_one_line_exit_2_and_touch_no_store(capsys, tmp_path, argv, words):
    store = tmp_path / "store"
    code, out, err = run(capsys, "sweep", "--store", str(store), *argv)
    assert code == 2, out + err
    assert words in err and len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert not store.exists()


def test_a_store_of_another_sweep_is_refused_untouched(capsys, store):
    before = snapshot(store)
    for extra in ([], ["--resume"]):
        code, out, err = run(capsys, "sweep", *SMALL_FLAGS, "tau=0.25", "--store", str(store),
                             *extra)  # fmt: skip
        assert code == 2
        assert "holds a different sweep (grid: max_steps, tau, eta; 4 points" in err
        assert len(err.strip().splitlines()) == 1
    code, _, err = run(capsys, "sweep", *SMALL_FLAGS, "tau=0.25,0.5", "eta=5,10", "--store",
                       str(store))  # fmt: skip
    assert code == 2 and "holds this sweep already; --resume completes it" in err
    code, out, err = run(capsys, "sweep", "--resume", "--store", str(store), "--quiet")
    assert code == 0 and "6 stored, 0 to run" in out
    assert snapshot(store) == before


@pytest.mark.parametrize("damage", ["definition", "cell", "stray"])
def test_a_damaged_store_is_one_line_and_stays_as_it_was(capsys, store, damage):
    if damage == "definition":
        (store / "sweep.json").write_text('{"version": 1, "designs": "x"')
    elif damage == "cell":
        cell = next(store.glob("cells/hfdaql-*.parquet"))
        cell.write_bytes(cell.read_bytes()[:100])
    else:
        (store / "cells" / "q-0000000000000000.parquet").write_bytes(b"PAR1")
    before = snapshot(store)
    for argv in (["--resume", "--store", str(store)], ["--report", str(store)]):
        code, _, err = run(capsys, "sweep", *argv)
        assert code == 2 and len(err.strip().splitlines()) == 1, err
        assert str(store) in err and "Traceback" not in err
    assert snapshot(store) == before
