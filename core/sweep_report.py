"""What a sweep found, from its store alone: per point, the early and late steps of
the algorithm under study (HfDAQL, when it ran) as an interquartile mean over its
runs (sessions × demonstration sets) with a bootstrap confidence interval, and the
ratio of that mean to each baseline's at the same point."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .sweep import Point, Sweep
from .sweep_store import Store

EARLY_EPISODES = 10
LATE_EPISODES = 50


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


def run_means(steps: np.ndarray, early: int, late: int) -> tuple[np.ndarray, np.ndarray]:
    """Per run (session): mean steps over the first `early` and the last `late` episodes."""
    return steps[:, :early].mean(axis=1), steps[:, steps.shape[1] - late:].mean(axis=1)


def iqm_estimate(x: np.ndarray, seed: int = 0, ci: bool = True) -> Estimate:
    """The interquartile mean of `x` and a seeded 95 % percentile-bootstrap interval."""
    from scipy import stats

    value = float(stats.trim_mean(x, 0.25))
    if not ci or len(x) < 2 or np.all(x == x[0]):
        return Estimate(value, value, value)
    res = stats.bootstrap((x,), lambda s, axis: stats.trim_mean(s, 0.25, axis=axis),
                          n_resamples=2000, method="percentile", vectorized=True,
                          random_state=np.random.default_rng(seed))  # fmt: skip
    return Estimate(value, float(res.confidence_interval.low),
                    float(res.confidence_interval.high))


def report(store: Store, seed: int = 0) -> Report:
    sweep = store.sweep
    done = store.done()
    early_n, late_n = _windows(sweep)
    main = subject(sweep)
    cache: dict[str, tuple[np.ndarray, np.ndarray]] = {}

    def means(cell_id: str) -> tuple[np.ndarray, np.ndarray]:
        if cell_id not in cache:
            cache[cell_id] = run_means(store.steps(cell_id), early_n, late_n)
        return cache[cell_id]

    out = []
    for point in sweep.points:
        cells = sweep.cells_of(point)
        if not all(c.id in done for group in cells.values() for c in group):
            continue
        early = np.concatenate([means(c.id)[0] for c in cells[main]])
        late = np.concatenate([means(c.id)[1] for c in cells[main]])
        e, l_ = iqm_estimate(early, seed), iqm_estimate(late, seed)
        ratios = {}
        for baseline, group in cells.items():
            if baseline != main:
                b_early = np.concatenate([means(c.id)[0] for c in group])
                b_late = np.concatenate([means(c.id)[1] for c in group])
                ratios[baseline] = (e.value / iqm_estimate(b_early, seed, ci=False).value,
                                    l_.value / iqm_estimate(b_late, seed, ci=False).value)
        covs = [store.coverage(c.id) for c in cells[main]]
        coverage = None if None in covs else float(np.mean(covs))
        out.append(PointSummary(point, main, len(early), e, l_, ratios, coverage))
    return Report(sweep, out, len(done & {c.id for c in sweep.cells()}), len(sweep.cells()),
                  early_n, late_n)  # fmt: skip
