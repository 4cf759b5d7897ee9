"""What a sweep found, from its store alone: per point, the early and late steps of
every algorithm as an interquartile mean over its runs (sessions × demonstration
sets) with a 95 % stratified bootstrap confidence interval, and the ratio of the
studied algorithm's (HfDAQL, when it ran) to each baseline's at the same point.

The numbers are :mod:`.stats`' (scipy), computed on the point's records put back
together as the :class:`~hfdlab.core.experiment.Results` of ``hfdlab train
--demo-sets N`` at the point's values: the same records give the same intervals,
bit for bit, whichever command printed them."""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np

from .sweep import Point, Sweep, point_experiment
from .sweep_store import Store, StoredCell

if TYPE_CHECKING:
    from .experiment import Results

EARLY_EPISODES = 10  # stats.EARLY_EPISODES, without importing scipy
LATE_EPISODES = 50  # stats.LATE_EPISODES


@dataclass(frozen=True)
class Estimate:
    """An interquartile mean and its 95 % bootstrap confidence interval."""

    value: float
    low: float
    high: float


@dataclass(frozen=True)
class PointSummary:
    point: Point
    algorithm: str  # the algorithm under study
    runs: int  # its sessions × demonstration sets
    early: Estimate  # steps per episode over the first episodes
    late: Estimate  # over the last episodes
    # baseline -> (early ratio, late ratio): the study's IQM over the baseline's
    ratios: dict[str, tuple[float, float]]
    coverage: float | None  # mean over demonstration sets (HfDAQL)
    # every algorithm -> (early, late): IQM and interval
    algorithms: dict[str, tuple[Estimate, Estimate]] | None = None


@dataclass(frozen=True)
class Report:
    sweep: Sweep
    points: list[PointSummary]  # the points whose cells are all stored
    cells_done: int
    cells_total: int
    early_episodes: int
    late_episodes: int

    @property
    def complete(self) -> bool:
        return self.cells_done == self.cells_total


def subject(sweep: Sweep) -> str:
    """The algorithm a sweep studies: HfDAQL if it ran, else the last named."""
    algs = sweep.experiment.algorithms
    return "hfdaql" if "hfdaql" in algs else algs[-1]


def _windows(sweep: Sweep) -> tuple[int, int]:
    n = sweep.experiment.episodes
    return min(EARLY_EPISODES, n), min(LATE_EPISODES, n)


class PointRecords:
    """The records of a store's points as Results, each cell read (and checked) once."""

    def __init__(self, store: Store):
        self.store = store
        self._cells: dict[str, StoredCell] = {}

    def cell(self, cell_id: str) -> StoredCell:
        if cell_id not in self._cells:
            self._cells[cell_id] = self.store.cell(cell_id)
        return self._cells[cell_id]

    def records(self, cell_id: str) -> np.ndarray:
        return self.cell(cell_id).records

    def results(self, point: Point) -> Results:
        """The point's records as ``hfdlab train --demo-sets N`` at its values gives
        them (run g = session g % sessions of set g // sessions); paths and the
        heuristics are not stored."""
        from .demo_sets import DemoSet
        from .experiment import Results

        sweep = self.store.sweep
        cells = sweep.cells_of(point)
        exp = replace(point_experiment(sweep.experiment, point), demo_sets=sweep.demo_sets)
        records = np.stack([np.concatenate([self.records(c.id) for c in cells[a]])
                            for a in exp.algorithms])  # fmt: skip
        done = np.full(records.shape[:2], exp.episodes, dtype=np.int64)
        main = subject(sweep)
        sets = [DemoSet([], c.demo_set, None, self.cell(c.id).coverage) for c in cells[main]]
        return Results(exp, records, done, {}, sets)


def _estimate(interval) -> Estimate:
    return Estimate(interval.estimate, interval.low, interval.high)


def report(store: Store, reader: PointRecords | None = None) -> Report:
    from . import stats  # scipy: only when a report is printed

    sweep = store.sweep
    done = store.done()
    early_n, late_n = _windows(sweep)
    main = subject(sweep)
    reader = reader or PointRecords(store)
    out = []
    for point in sweep.points:
        cells = sweep.cells_of(point)
        if not all(c.id in done for group in cells.values() for c in group):
            continue
        results = reader.results(point)
        early, late = (stats.aggregates(results, m) for m in ("early", "late"))
        by_alg = {a: (_estimate(early[a].iqm), _estimate(late[a].iqm))
                  for a in results.experiment.algorithms}  # fmt: skip
        e, l_ = by_alg[main]
        ratios = {b: (e.value / by_alg[b][0].value, l_.value / by_alg[b][1].value)
                  for b in by_alg if b != main}  # fmt: skip
        covs = [s.coverage for s in results.sets]
        coverage = None if None in covs else float(np.mean(covs))
        out.append(PointSummary(point, main, results.experiment.runs, e, l_, ratios, coverage,
                                by_alg))  # fmt: skip
    return Report(sweep, out, len(done & {c.id for c in sweep.cells()}), len(sweep.cells()),
                  early_n, late_n)  # fmt: skip


# -- the sensitivity of single changes (the open-choices preset) ----------------------------


@dataclass(frozen=True)
class Sensitivity:
    """One option of one choice, for one algorithm that depends on it: its early and late
    steps (IQM and interval over the runs) and their ratio to the default's over the
    same runs (the same seeds and demonstrations: a paired bootstrap)."""

    key: str
    value: object
    default: bool
    algorithm: str
    early: Estimate
    late: Estimate
    early_ratio: Estimate
    late_ratio: Estimate
    coverage: float | None


def single_changes(sweep: Sweep) -> bool:
    """Whether the sweep is a union of single-key designs (each choice on its own)."""
    return len(sweep.designs) > 1 and all(len(axes) == 1 for axes in sweep.designs)


def sensitivity(store: Store, reader: PointRecords | None = None) -> list[Sensitivity]:
    """For a sweep of single changes: each key's options against the protocol's value,
    algorithm by algorithm (only the algorithms that depend on the key); [] for any
    other sweep, and without the points not yet complete."""
    from . import stats
    from .sweep import inputs

    sweep = store.sweep
    if not single_changes(sweep):
        return []
    reader = reader or PointRecords(store)
    done = store.done()

    def complete(point: Point) -> bool:
        return all(c.id in done for group in sweep.cells_of(point).values() for c in group)

    base = sweep.base_point()
    if not complete(base):
        return []
    default = reader.results(base)
    strata = default.demo_set()
    scores = {w: stats.run_scores(default, w) for w in ("early", "late")}
    algs = sweep.experiment.algorithms
    rows = []
    for axes in sweep.designs:
        key, values = axes[0]
        for value in values:
            point = tuple((k, value if k == key else v) for k, v in base)
            if not complete(point):
                continue
            results = reader.results(point)
            covs = [s.coverage for s in results.sets]
            for a, name in enumerate(algs):
                if key not in inputs(name):
                    continue
                found = {}
                for window in ("early", "late"):
                    x, y = stats.run_scores(results, window)[a], scores[window][a]
                    found[window] = _estimate(stats.interval(x, strata, "iqm"))

                    def ratio(idx, x=x, y=y):
                        return (stats.iqm(x[idx], axis=-1) / stats.iqm(y[idx], axis=-1))[None]

                    low, high = stats.bootstrap_interval(ratio, strata)
                    point_ratio = float(stats.iqm(x, axis=None) / stats.iqm(y, axis=None))
                    found[f"{window}_ratio"] = Estimate(point_ratio, float(low[0]),
                                                        float(high[0]))  # fmt: skip
                rows.append(Sensitivity(
                    key, value, point == base, name, found["early"], found["late"],
                    found["early_ratio"], found["late_ratio"],
                    None if name != "hfdaql" or None in covs else float(np.mean(covs)),
                ))  # fmt: skip
    return rows
