"""The demonstration study (SPEC §7): quantity (how many demonstrations) against
quality (the share of the free area their heuristic covers), and what each does to
HfDAQL's early episodes. The paper: "the influence of the demonstrations is more
related to the quality and less to the quantity".

Count and set are varied independently: for every number of demonstrations n, many
sets of n teacher demonstrations are drawn from the teacher stream (sets of n share
nothing with sets of another size: no set is the first n of a larger one), and HfDAQL
trains on each set in sessions of its own. One row per session: its mean steps over
the first episodes, with its set's count and coverage.

Count and coverage go together (more demonstrations cover more), so two marginal
correlations cannot separate them. Partial rank correlations can: Spearman's ρ of
early steps with coverage given the count, and with the count given the coverage.
Their confidence intervals come from a cluster bootstrap (``scipy.stats.bootstrap``
over the demonstration sets, each drawn with all its sessions), since the sessions of
one set share its heuristic.
"""

from __future__ import annotations

import os
import warnings
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np

from hfdlab.sim.lab import Lab
from hfdlab.sim.rng import derive_seed

from .demo_sets import make_set, teacher_set
from .demonstrations import goal_distances
from .experiment import Experiment, run_experiment
from .params import Params
from .stats import BOOTSTRAP_SEED, CONFIDENCE, Interval

STREAM_STUDY = 6  # derive_seed(seed, STREAM_STUDY, n, set): the sessions of one study set
RESAMPLES = 1_999  # each resample ranks every row again


@dataclass(frozen=True)
class StudyRow:
    demos: int
    demo_set: int  # its number among the sets of `demos` demonstrations in the stream
    session: int
    coverage: float
    early_steps: float  # mean steps per episode over the first episodes of the session


def _pearson(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    a = a - a.mean(axis=-1, keepdims=True)
    b = b - b.mean(axis=-1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        return (a * b).sum(axis=-1) / np.sqrt((a * a).sum(axis=-1) * (b * b).sum(axis=-1))


def _spearman_matrix(y: np.ndarray, x: np.ndarray, z: np.ndarray):
    """ρ_yx, ρ_yz, ρ_xz along the last axis: Pearson's of the ranks
    (``scipy.stats.rankdata``, ties averaged), as Spearman's is."""
    from scipy import stats  # here, not at import: `train` reaches this module, not this

    ry, rx, rz = (stats.rankdata(v, axis=-1) for v in (y, x, z))
    return _pearson(ry, rx), _pearson(ry, rz), _pearson(rx, rz)


def _partial(ab: np.ndarray, ac: np.ndarray, bc: np.ndarray) -> np.ndarray:
    with np.errstate(invalid="ignore", divide="ignore"):
        return (ab - ac * bc) / np.sqrt((1 - ac**2) * (1 - bc**2))


def partial_spearman(y: np.ndarray, x: np.ndarray, z: np.ndarray) -> np.ndarray:
    """Spearman's partial correlation of y and x given z, along the last axis:
    (ρ_yx − ρ_yz ρ_xz) / √((1 − ρ_yz²)(1 − ρ_xz²))."""
    yx, yz, xz = _spearman_matrix(y, x, z)
    return _partial(yx, yz, xz)


@dataclass(frozen=True)
class Verdict:
    """What the study says about "quality matters more than quantity"."""

    quality: Interval  # partial ρ of early steps with coverage, given the count
    quantity: Interval  # partial ρ of early steps with the count, given the coverage
    difference: Interval  # |quality| − |quantity|
    outcome: str  # "quality", "quantity" or "undecided"

    @property
    def words(self) -> str:
        q, n = self.quality.format("+.2f"), self.quantity.format("+.2f")
        given = (f"Given the number of demonstrations, more coverage goes with "
                 f"{'fewer' if self.quality.estimate < 0 else 'more'} early steps (partial "
                 f"Spearman ρ = {q}); given the coverage, more demonstrations go with "
                 f"{'fewer' if self.quantity.estimate < 0 else 'more'} (ρ = {n}).")  # fmt: skip
        if self.outcome == "quality":
            return (f"{given} Quality matters more than quantity: the difference of their "
                    f"sizes, {self.difference.format('+.2f')}, is above 0.")  # fmt: skip
        if self.outcome == "quantity":
            return (f"{given} Quantity matters more than quality here: the difference of "
                    f"their sizes, {self.difference.format('+.2f')}, is below 0.")
        return (f"{given} The data cannot tell which matters more: the difference of their "
                f"sizes, {self.difference.format('+.2f')}, includes 0.")  # fmt: skip


@dataclass(frozen=True)
class Study:
    rows: list[StudyRow]
    episodes: int
    sessions: int
    sets: int  # sets per number of demonstrations

    def _columns(self, rows: list[StudyRow] | None = None):
        rows = self.rows if rows is None else rows
        return (np.array([r.early_steps for r in rows]), np.array([r.coverage for r in rows]),
                np.array([r.demos for r in rows], dtype=np.float64))  # fmt: skip

    def clusters(self) -> np.ndarray:
        """(rows,) the demonstration set of each row, numbered over the whole study."""
        keys = {(r.demos, r.demo_set) for r in self.rows}
        number = {key: n for n, key in enumerate(sorted(keys))}
        return np.array([number[(r.demos, r.demo_set)] for r in self.rows])

    def correlation(self, against: str) -> tuple[float, float]:
        """The marginal Spearman ρ (and its p) of early steps against "coverage" or
        "demos", over the sets (each set's mean over its sessions)."""
        from scipy import stats

        by_set = self.by_set()
        x = [getattr(s, against) for s in by_set]
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            rho, p = stats.spearmanr(x, [s.early_steps for s in by_set])
        return float(rho), float(p)

    def by_set(self) -> list[StudyRow]:
        """One row per set: its coverage and its sessions' mean early steps."""
        out = {}
        for r in self.rows:
            out.setdefault((r.demos, r.demo_set), []).append(r)
        return [StudyRow(n, m, -1, rows[0].coverage, float(np.mean([r.early_steps for r in rows])))
                for (n, m), rows in sorted(out.items())]  # fmt: skip

    def by_count(self) -> list[tuple[int, float, float]]:
        """(demonstrations, mean coverage, mean early steps) for each count."""
        counts = sorted({r.demos for r in self.rows})
        out = []
        for n in counts:
            rows = [r for r in self.rows if r.demos == n]
            out.append((n, float(np.mean([r.coverage for r in rows])),
                        float(np.mean([r.early_steps for r in rows]))))  # fmt: skip
        return out

    def partials(self) -> tuple[float, float]:
        """(quality, quantity): the partial ρ of early steps with coverage given the
        count, and with the count given the coverage, over the session rows."""
        y, coverage, demos = self._columns()
        return (float(partial_spearman(y, coverage, demos)),
                float(partial_spearman(y, demos, coverage)))  # fmt: skip

    def undefined_share(self, resamples: int = RESAMPLES) -> float:
        """The share of `resamples` seeded draws of the sets (with replacement, as the
        cluster bootstrap of `verdict` draws them) in which a partial correlation is
        undefined: coverage and count rank alike there, or one of them, or the early
        steps, does not vary. One such draw of the bootstrap's own leaves `verdict`
        without an interval, so this says how far a study is from one."""
        y, coverage, demos = self._columns()
        clusters = self.clusters()
        members = np.stack([np.flatnonzero(clusters == c) for c in range(clusters.max() + 1)])
        draws = np.random.default_rng(BOOTSTRAP_SEED).integers(0, len(members),
                                                               (resamples, len(members)))
        rows = members[draws].reshape(resamples, -1)
        y_cov, y_demos, cov_demos = _spearman_matrix(y[rows], coverage[rows], demos[rows])
        defined = (np.isfinite(_partial(y_cov, y_demos, cov_demos))
                   & np.isfinite(_partial(y_demos, y_cov, cov_demos)))  # fmt: skip
        return float(1 - defined.mean())

    def verdict(self, resamples: int = RESAMPLES) -> Verdict:
        from scipy import stats

        y, coverage, demos = self._columns()
        clusters = self.clusters()
        # Every set has the same number of sessions: a (sets, sessions) table of rows.
        members = np.stack([np.flatnonzero(clusters == c) for c in range(clusters.max() + 1)])

        def statistic(chosen, axis=-1):
            rows = members[chosen].reshape(*np.shape(chosen)[:-1], -1)
            y_cov, y_demos, cov_demos = _spearman_matrix(y[rows], coverage[rows], demos[rows])
            quality = _partial(y_cov, y_demos, cov_demos)
            quantity = _partial(y_demos, y_cov, cov_demos)
            return np.stack([quality, quantity, np.abs(quality) - np.abs(quantity)])

        point = statistic(np.arange(len(members)))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            ci = stats.bootstrap((np.arange(len(members)),), statistic, n_resamples=resamples,
                                 vectorized=True, method="percentile", batch=100,
                                 confidence_level=CONFIDENCE,
                                 rng=np.random.default_rng(BOOTSTRAP_SEED)).confidence_interval
        quality, quantity, difference = (Interval(float(point[n]), float(ci.low[n]),
                                                  float(ci.high[n])) for n in range(3))
        if difference.low > 0 and quality.high < 0:
            outcome = "quality"
        elif difference.high < 0:
            outcome = "quantity"
        else:
            outcome = "undecided"
        return Verdict(quality, quantity, difference, outcome)


def demonstration_study(
    lab: Lab,
    counts: range = range(1, 11),
    sets: int = 20,
    sessions: int = 5,
    episodes: int = 10,
    seed: int = 0,
    params: Params | None = None,
    threads: int | None = None,
) -> Study:
    """For every count n and `sets` sets of n teacher demonstrations, HfDAQL's mean
    steps over its first `episodes` episodes in `sessions` sessions of its own, on
    `threads` threads (default: one per core; the rows are the same however many)."""
    params = params or Params()
    dist = goal_distances(lab)

    def one(n: int, m: int) -> list[StudyRow]:
        demo_set = make_set(lab, params, teacher_set(lab, seed, n, m, dist), m)
        exp = Experiment(("hfdaql",), episodes, sessions, n,
                         derive_seed(seed, STREAM_STUDY, n, m) >> 1, "fast", params)  # fmt: skip
        results = run_experiment(lab, exp, sets=[demo_set], workers=1)
        early = results.field("steps")[0].mean(axis=1)
        return [StudyRow(n, m, s, float(demo_set.coverage), float(early[s]))
                for s in range(sessions)]  # fmt: skip

    # Sets in parallel threads (the teacher, the spreading and the loop release the GIL).
    with ThreadPoolExecutor(max_workers=threads or os.cpu_count() or 1) as pool:
        futures = [pool.submit(one, n, m) for n in counts for m in range(sets)]
        rows = [row for future in futures for row in future.result()]
    return Study(rows, episodes, sessions, sets)
