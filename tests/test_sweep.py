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

from hfdlab.core import stats
from hfdlab.core.demo_sets import make_set, teacher_sets
from hfdlab.core.executors import DaskCluster, LocalPool
from hfdlab.core.experiment import run_experiment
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
from hfdlab.core.sweep_plan import plan, plan_store, run_plan
from hfdlab.core.sweep_report import PointRecords, report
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


def test_the_baselines_of_a_sweep_over_hfdaqls_parameters_run_once_per_set():
    sweep = small_sweep("tau=0.25,0.5", "eta=5,10", "radius=2,4", demo_sets=3)
    cells = sweep.cells()
    assert len(sweep.points) == 8
    # each set's sessions once: the runs HfDAQL's runs of that set pair with
    assert [sum(c.algorithm == a for c in cells) for a in ("q", "haql", "hfdaql")] == [3, 3, 24]
    assert cells[0].algorithm == "q"  # the longest first
    assert len({c.id for c in cells}) == len(cells)
    # a sweep over α changes every algorithm: each point has its own baselines
    assert len(small_sweep("alpha=0.1,0.2").cells()) == 6


@pytest.mark.parametrize("algorithm", ["q", "haql", "hfdaql"])
def test_an_algorithm_ignores_the_keys_it_is_said_not_to_depend_on(lab, algorithm):
    """The sharing of cells is only sound if this holds: change every key outside an
    algorithm's inputs and its records stay the same, bit for bit."""
    exp = replace(SMALL, algorithms=(algorithm,), episodes=3, target_coverage=None)
    changed = {"xi": 3.0, "eta": 2.0, "tau": 0.9, "radius": 1, "adhoc": 40.0, "demos": 1,
               "adhoc_reading": "wide", "spread_rule": "turn_back", "spread_blocked": True,
               "coverage_rule": "strong"}  # fmt: skip
    others = {k: v for k, v in changed.items() if k not in inputs(algorithm)}
    assert set(changed) <= set(GRID_KEYS)
    base = run_experiment(lab, exp, workers=1)
    moved = point_experiment(exp, tuple(others.items()))
    again = run_experiment(lab, moved, workers=1)
    assert np.array_equal(base.records, again.records)
    # ... and a key it does depend on does change them; Q₀ changes every algorithm
    for key, value in (("q0", -10.0), *((("xi", 0.0),) if algorithm != "q" else ())):
        bumped = point_experiment(exp, ((key, value),))
        third = run_experiment(lab, bumped, workers=1)
        assert not np.array_equal(base.records, third.records), key


def test_a_cell_is_what_hfdlab_train_computes(lab):
    """The same experiment code: the records of hfdlab train --demo-sets 2, algorithm by
    algorithm and set by set, its demonstration sets at 64 ± 2 % among them; a point
    that changes τ spreads the same demonstrations with its τ."""
    sweep = small_sweep("tau=0.5,0.25", demo_sets=2)
    protocol = replace(sweep.experiment, demo_sets=2)
    trained = run_experiment(lab, protocol)
    assert [abs(s.coverage - 0.64) <= 0.02 for s in trained.sets] == [True, True]
    changed = replace(protocol, params=replace(protocol.params, tau=0.25))
    variant = run_experiment(lab, changed, sets=[
        make_set(lab, changed.params, s.demonstrations, s.index) for s in trained.sets])
    for point, expected in zip(sweep.points, (trained, variant), strict=True):
        for a, name in enumerate(sweep.experiment.algorithms):
            cells = sweep.cells_of(point)[name]
            results = [run_cell(c, sweep.map) for c in cells]
            assert np.array_equal(np.concatenate([r.records for r in results]),
                                  expected.records[a])
        assert [r.coverage for r in results] == [s.coverage for s in expected.sets]
    assert teacher_sets(lab, protocol)[1].index == trained.sets[1].index


def test_a_sweep_reports_the_numbers_hfdlab_train_prints(capsys, tmp_path, lab):
    """The sweep's IQM intervals are core.stats' on the same records: equal to the
    summary of hfdlab train --demo-sets 2 at the same values, to the last bit."""
    store = tmp_path / "store"
    code, out, err = run(capsys, "sweep", "--episodes", "12", "--sessions", "3", "--demo-sets",
                         "2", "--grid", "max_steps=3000", "tau=0.5", "--store", str(store),
                         "--quiet", "--no-plots")  # fmt: skip
    assert code == 0, err
    rep = report(Store.read(store))
    (point,) = rep.points
    exp = Experiment(episodes=12, sessions=3, demo_sets=2, params=Params(max_steps=3000))
    trained = run_experiment(lab, exp)
    stored = PointRecords(Store.read(store)).results(point.point)
    assert np.array_equal(stored.records, trained.records)
    for m, window in ((0, "early"), (1, "late")):
        aggregate = stats.aggregates(trained, window)
        for a in exp.algorithms:
            shown = point.algorithms[a][m]
            iqm = aggregate[a].iqm
            assert (shown.value, shown.low, shown.high) == (iqm.estimate, iqm.low, iqm.high)
    assert iqm.low < iqm.estimate < iqm.high  # a real interval, not a point
    assert point.coverage == pytest.approx(np.mean([s.coverage for s in trained.sets]))
    assert f"{point.early.value:,.0f} [{point.early.low:,.0f}–{point.early.high:,.0f}]" in out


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


def test_chunks_end_at_the_checkpoints_and_runs_run_alone(lab):
    """With a greedy evaluation every 20 episodes a chunk ends at each checkpoint; a
    subset of the runs (of both demonstration sets) gives exactly their records."""
    exp = Experiment(episodes=60, sessions=2, demo_sets=2, eval_every=20,
                     params=Params(max_steps=3000))  # fmt: skip
    firsts = {}

    def on_chunk(a, g, first, records):
        firsts.setdefault((a, g), []).append(first)

    whole = run_experiment(lab, exp, workers=2)
    some = run_experiment(lab, exp, on_chunk=on_chunk, runs=[1, 2], workers=2)
    assert set(firsts) == {(a, g) for a in range(3) for g in (1, 2)}
    assert sorted(firsts[(0, 2)]) == [0, 1, 20, 40]
    assert some.done[:, [0, 3]].sum() == 0 and (some.done[:, [1, 2]] == 60).all()
    assert np.array_equal(some.records[:, [1, 2]], whole.records[:, [1, 2]])
    assert np.array_equal(some.evaluation[:, [1, 2]], whole.evaluation[:, [1, 2]])
    with pytest.raises(ValueError, match="outside 0 … 3"):
        run_experiment(lab, exp, runs=[4])


# -- the store ---------------------------------------------------------------------------


def test_local_pool_and_dask_give_identical_stores_even_when_a_dask_worker_dies(tmp_path):
    from .dask_local import listening_beyond_loopback, loopback_cluster

    exp = replace(SMALL, episodes=30, sessions=3, params=Params(max_steps=50_000))
    sweep = small_sweep("tau=0.25,0.5", demo_sets=2, exp=exp)
    stores = {}
    with LocalPool(2) as pool:
        stores["local"] = _fill(tmp_path / "local", sweep, pool)
    with loopback_cluster(2, processes=True) as cluster, \
            DaskCluster(cluster.scheduler_address, timeout=30) as dask:
        assert "2 workers" in dask.describe()
        assert listening_beyond_loopback() == []
        victim = dask.pids()[0]
        stores["dask"] = _fill(tmp_path / "dask", sweep, dask,
                               after_first=lambda: os.kill(victim, signal.SIGKILL))
        assert victim not in dask.pids()  # it died; its nanny started another
    assert len(stores["local"]) == 2 + len(sweep.cells())  # sweep.json, sweep.lock, the cells
    assert stores["local"] == stores["dask"]  # the same files, byte for byte


def test_the_pool_runs_the_longest_cells_first_and_each_as_it_runs_alone():
    """Handed out longest first (Q-learning's cells, then the others; a cell partly
    stored counts only its sessions left), streamed two at a time to each worker,
    every cell holds what it holds run alone in this process, bit for bit."""
    sweep = small_sweep("tau=0.25,0.5")
    cells = sweep.cells()
    haql = next(c for c in cells if c.algorithm == "haql")
    sessions = {haql.id: (1,)}  # as if session 0 were stored already
    with LocalPool(1) as pool:
        order = [r.cell_id for r in pool.run(cells, sweep.map, sessions)]
    assert [i.split("-")[0] for i in order] == ["q", "hfdaql", "hfdaql", "haql"]
    with LocalPool(2) as pool:
        pooled = {r.cell_id: r for r in pool.run(cells, sweep.map, sessions)}
    assert sorted(pooled) == sorted(c.id for c in cells)
    for cell in cells:
        alone = run_cell(cell, sweep.map, sessions.get(cell.id))
        assert np.array_equal(pooled[cell.id].records, alone.records)
        assert pooled[cell.id].coverage == alone.coverage


def _fill(folder: Path, sweep: Sweep, executor, after_first=None) -> dict[str, bytes]:
    with Store.open(folder, sweep, resume=False) as store:
        store.prepare()
        cells = {c.id: c for c in sweep.cells()}
        for n, result in enumerate(executor.run(list(cells.values()), sweep.map)):
            assert not store.path(result.cell_id).exists()  # each cell once
            store.write(cells[result.cell_id], result)
            if n == 0 and after_first is not None:
                after_first()
    return snapshot(folder)


def test_a_store_plans_exactly_what_is_left_largest_first_and_resumes_bit_for_bit(tmp_path):
    """A store holding a whole cell and some sessions of two others plans every other
    cell and, of those two, every other session, the largest first; run, the plan
    leaves the store exactly as a sweep run straight through does, byte for byte."""
    sweep = small_sweep("tau=0.25,0.5", exp=replace(SMALL, sessions=3))
    q, haql, hfdaql, other = sweep.cells()
    with LocalPool(1) as pool:
        with Store.open(tmp_path / "straight", sweep, resume=False) as store:
            store.prepare()
            assert plan_store(store).todo == tuple(sweep.cells())
            list(run_plan(store, pool, plan_store(store)))
        straight = snapshot(tmp_path / "straight")
        with Store.open(tmp_path / "resumed", sweep, resume=False) as store:
            store.prepare()
            store.write(hfdaql, run_cell(hfdaql, sweep.map))
            for cell, sessions in ((q, (1,)), (haql, (0, 2))):
                part = run_cell(cell, sweep.map, sessions)
                for s in sessions:
                    store.write_session(cell.id, s, part.records[s])
        with Store.open(tmp_path / "resumed", sweep, resume=True) as store:
            store.prepare()
            todo = plan_store(store)
            # q: 2 sessions × 4 (its cost) > the other HfDAQL cell's 3 > HAQL's 1.
            assert todo.todo == (q, other, haql) and todo.stored == {hfdaql.id}
            assert todo.sessions == {q.id: (0, 2), haql.id: (1,)} and todo.cells == 4
            assert plan(sweep, {hfdaql.id}, {q.id: [1], haql.id: [0, 2]}) == todo
            assert sorted(r.cell_id for r in run_plan(store, pool, todo)) == \
                sorted(c.id for c in (q, other, haql))
            assert not plan_store(store).todo
    assert snapshot(tmp_path / "resumed") == straight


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
    sweep_cells = 2 * 4 + 3 * 2 * 4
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
