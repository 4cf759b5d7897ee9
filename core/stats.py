"""Statistics of an experiment (SPEC §7): learning curves and Student's t tests."""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
from scipy import stats

from .experiment import Results
from .params import ALGORITHMS

SIGNIFICANCE = 0.05
EARLY_EPISODES = 10


def mean_curve(results: Results, field: str = "steps") -> np.ndarray:
    """(algorithms, episodes): the mean over sessions, the paper's Figure 3."""
    return results.field(field).mean(axis=1)


def critical_t(sessions: int, alpha: float = SIGNIFICANCE) -> float:
    """The two-sided critical value of Student's t for two groups of `sessions`."""
    return float(stats.t.ppf(1.0 - alpha / 2.0, 2 * sessions - 2))


def _ttest(other: np.ndarray, hfdaql: np.ndarray, axis: int = 0):
    """Student's t (equal variances) of `other` against HfDAQL: positive when
    HfDAQL needs fewer steps. NaN where both groups are constant and equal."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        return stats.ttest_ind(other, hfdaql, axis=axis, equal_var=True)


def t_curves(results: Results) -> dict[str, np.ndarray]:
    """Per-episode t of each other algorithm against HfDAQL (the paper's Figure 4)."""
    algs = results.experiment.algorithms
    if "hfdaql" not in algs or results.experiment.sessions < 2:
        return {}
    steps = results.field("steps")
    ref = steps[algs.index("hfdaql")]
    return {a: np.asarray(_ttest(steps[n], ref).statistic) for n, a in enumerate(algs)
            if a != "hfdaql"}  # fmt: skip


def exceedances(t: np.ndarray, critical: float, episodes: int) -> tuple[int, int]:
    """In how many of the first `episodes` episodes t lies above the critical value
    (HfDAQL significantly better), and how many episodes were counted."""
    first = np.asarray(t)[:episodes]
    return int(np.count_nonzero(first > critical)), len(first)


@dataclass(frozen=True)
class EarlyTest:
    """The early-episode claim tested once: per-session mean steps over the first
    `episodes` episodes of an algorithm against HfDAQL."""

    algorithm: str
    episodes: int
    t: float
    p: float

    @property
    def significant(self) -> bool:
        return bool(self.p < SIGNIFICANCE)


def early_tests(results: Results, episodes: int = EARLY_EPISODES) -> list[EarlyTest]:
    algs = results.experiment.algorithms
    if "hfdaql" not in algs or results.experiment.sessions < 2:
        return []
    k = min(episodes, results.experiment.episodes)
    means = results.field("steps")[:, :, :k].mean(axis=2)
    ref = means[algs.index("hfdaql")]
    out = []
    for n, a in enumerate(algs):
        if a != "hfdaql":
            test = _ttest(means[n], ref)
            out.append(EarlyTest(a, k, float(test.statistic), float(test.pvalue)))
    return out


@dataclass(frozen=True)
class SummaryRow:
    algorithm: str
    label: str
    first_steps: float  # episode 1, mean over sessions
    early_steps: float  # mean over the first 10 episodes
    late_steps: float  # mean over the last 50 episodes
    first_seconds: float  # robot time of episode 1, mean over sessions
    truncated: int  # truncated episodes, all sessions
    coverage: float | None  # HfDAQL: share of free cells its heuristic covers


def summary(results: Results) -> list[SummaryRow]:
    steps = results.field("steps")
    secs = results.field("robot_seconds")
    trunc = results.field("truncated")
    n = results.experiment.episodes
    rows = []
    for a, name in enumerate(results.experiment.algorithms):
        rows.append(SummaryRow(
            name, ALGORITHMS[name],
            float(steps[a, :, 0].mean()),
            float(steps[a, :, : min(10, n)].mean()),
            float(steps[a, :, max(0, n - 50):].mean()),
            float(secs[a, :, 0].mean()),
            int(trunc[a].sum()),
            results.coverage if name == "hfdaql" else None,
        ))  # fmt: skip
    return rows


def format_duration(seconds: float) -> str:
    """Robot time as the paper speaks of it: 3.5 h, 33 min, 4.8 min, 40 s."""
    if seconds >= 3600:
        return f"{seconds / 3600:.1f} h"
    if seconds >= 60:
        return f"{seconds / 60:.1f} min"
    return f"{seconds:.0f} s"
