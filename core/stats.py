"""Statistics of an experiment (SPEC §7): scipy.stats' methods, computed without
importing scipy.stats (it costs a start half a second or more) — numpy, and
``scipy.special``'s Student t distribution; tests/test_stats_light.py holds every
number to scipy.stats' own.

The design is paired: in a session every algorithm meets the same start poses, so the
per-episode tests default to the paired t (as ``scipy.stats.ttest_rel``) over the runs
(sessions of every demonstration set); Welch's t (``ttest_ind(equal_var=False)``: the
variances differ by an order of magnitude) and the paper's Student's t (pooled
variance) are options. A t is positive when HfDAQL needs fewer steps. Over the
episodes of a comparison the false discovery rate is controlled by Benjamini–Hochberg
(``scipy.stats.false_discovery_control``), and both counts are given.

Aggregates follow rliable (Agarwal et al., 2021): each run (a session of a
demonstration set) gives one score, e.g. its mean steps over the first 10 episodes;
the IQM is the 25 % trimmed mean of all runs' scores (``scipy.stats.trim_mean``),
beside the mean, and their 95 % confidence intervals are percentile intervals of a
bootstrap. With more than one demonstration set the set is the unit that varies
(HfDAQL's results cluster strongly by set), so by default (``resample="sets"``) the
bootstrap has two stages: it draws demonstration sets with replacement, then sessions
with replacement within each drawn set (a two-stage cluster bootstrap), and the
per-episode and early tests run on set means, paired across algorithms within a set.
``resample="sessions"`` keeps the sets fixed: sessions are resampled within their set
(a stratified bootstrap, drawn as ``scipy.stats.bootstrap`` draws) and the tests run
over the sessions; such an interval is conditional on the sets drawn, as is every interval of
one set (see :func:`conditional`).
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from scipy import special

from .experiment import Results
from .params import ALGORITHMS, RECORD_FIELDS

SIGNIFICANCE = 0.05
EARLY_EPISODES = 10
LATE_EPISODES = 50
TESTS = {"paired": "paired t", "welch": "Welch's t", "student": "Student's t"}
DEFAULT_TEST = "paired"
RESAMPLING = ("sessions", "sets")
DEFAULT_RESAMPLE = "sets"
CONFIDENCE = 0.95
RESAMPLES = 9_999  # scipy's default; a percentile interval needs thousands
BOOTSTRAP_SEED = 20_110_401  # fixed: the same results give the same intervals
# What one run's score can be: steps of episode 1, the mean over the first 10, over
# every episode, over the last 50; the robot seconds of episode 1.
MEASURES = {
    "first": "steps of episode 1",
    "early": f"mean steps of episodes 1-{EARLY_EPISODES}",
    "middle": "mean steps of episodes 51-100",
    "all": "mean steps over all episodes",
    "late": f"mean steps of the last {LATE_EPISODES} episodes",
    "first_seconds": "robot time of episode 1",
}


def _check_test(test: str) -> None:
    if test not in TESTS:
        raise ValueError(f"unknown test {test!r} (choose from {', '.join(TESTS)})")


def mean_curve(results: Results, field: str = "steps") -> np.ndarray:
    """(algorithms, episodes): the mean over runs, the paper's Figure 3."""
    return results.field(field).mean(axis=1)


class TTest(NamedTuple):
    """A t test's statistic, two-sided p-value and degrees of freedom (arrays)."""

    statistic: np.ndarray
    pvalue: np.ndarray
    df: np.ndarray


def _var(x: np.ndarray) -> np.ndarray:
    """The sample variance along the last axis, computed as scipy.stats' t tests do."""
    centred = x - x.mean(axis=-1, keepdims=True)
    n = float(x.shape[-1])
    return (centred**2).mean(axis=-1) * (n / (n - 1.0))


def ttest(other: np.ndarray, hfdaql: np.ndarray, test: str = DEFAULT_TEST, axis: int = 0) -> TTest:
    """The t test `test` of `other` against HfDAQL along `axis` (the runs): positive when
    HfDAQL needs fewer steps; NaN where both groups are constant and equal. The numbers
    of ``scipy.stats.ttest_rel`` and ``ttest_ind`` (its operations in its order)."""
    _check_test(test)
    # scipy moves the tested axis last before it reduces; so do we (the same sums).
    a = np.moveaxis(np.asarray(other, np.float64), axis, -1)
    b = np.moveaxis(np.asarray(hfdaql, np.float64), axis, -1)
    n1, n2 = a.shape[-1], b.shape[-1]
    with np.errstate(divide="ignore", invalid="ignore"):
        if test == "paired":
            d = a - b
            df = np.float64(n1 - 1)
            t = d.mean(axis=-1) / np.sqrt(_var(d) / n1)
        else:
            v1, v2 = _var(a), _var(b)
            if test == "student":
                v1, v2 = (np.where(n == 1, 0.0, v) for n, v in ((n1, v1), (n2, v2)))
                df = np.float64(n1 + n2 - 2.0)
                denom = np.sqrt((((n1 - 1) * v1 + (n2 - 1) * v2) / df) * (1.0 / n1 + 1.0 / n2))
            else:  # Welch: NaN df only where both variances are 0, then any df will do
                vn1, vn2 = v1 / n1, v2 / n2
                df = (vn1 + vn2) ** 2 / (vn1**2 / (n1 - 1) + vn2**2 / (n2 - 1))
                df = np.where(np.isnan(df), 1.0, df)
                denom = np.sqrt(vn1 + vn2)
            t = a.mean(axis=-1) - b.mean(axis=-1)
            t = t / denom
    p = 2 * special.stdtr(df, -np.abs(t))
    return TTest(t[()], p[()], np.broadcast_to(df, np.shape(t))[()])


def t_quantile(q: float, df) -> np.ndarray:
    """The `q` quantile of Student's t at `df` degrees of freedom (``scipy.stats.t.ppf``):
    NaN where df is not positive."""
    df = np.asarray(df, np.float64)
    with np.errstate(invalid="ignore"):
        return np.where(df > 0, special.stdtrit(df, q), np.nan)[()]


def _bh(p: np.ndarray) -> np.ndarray:
    """Benjamini–Hochberg adjusted p-values (``scipy.stats.false_discovery_control``'s
    step-up); a NaN p (no difference at all) stays NaN and counts as a hypothesis that
    was not rejected."""
    adjusted = np.full_like(p, np.nan)
    ok = np.isfinite(p)
    if ok.any():
        x = p[ok]
        order = np.argsort(x, kind="stable")
        m = len(x)
        scaled = x[order] * (m / np.arange(1, m + 1, dtype=x.dtype))
        scaled = np.minimum.accumulate(scaled[::-1])[::-1]  # reject all below the largest k
        back = np.empty_like(scaled)
        back[order] = scaled
        adjusted[ok] = np.clip(back, 0.0, 1.0)
    return adjusted


def units(results: Results, unit: str = DEFAULT_RESAMPLE) -> str:
    """What the tests and intervals of `results` treat as independent: "sets" when
    `unit` is "sets" and there is more than one demonstration set, else "sessions"."""
    if unit not in RESAMPLING:
        raise ValueError(f"unknown resampling {unit!r} (choose from {', '.join(RESAMPLING)})")
    return "sets" if unit == "sets" and results.experiment.demo_sets > 1 else "sessions"


def conditional(results: Results, resample: str = DEFAULT_RESAMPLE) -> bool:
    """Whether the intervals are conditional on the demonstration sets drawn (one set,
    or sessions resampled within fixed sets)."""
    return units(results, resample) == "sessions" and "hfdaql" in results.experiment.algorithms


def resampling_note(results: Results, resample: str = DEFAULT_RESAMPLE) -> str:
    """How the intervals and tests of `results` were had, in words for an output."""
    exp = results.experiment
    if units(results, resample) == "sets":
        return (f"the {exp.demo_sets} demonstration sets resampled, then the sessions within "
                f"each drawn set (two-stage cluster bootstrap); tests on the {exp.demo_sets} "
                f"set means")  # fmt: skip
    if exp.demo_sets > 1:
        return ("sessions resampled within their demonstration set: conditional on these "
                f"{exp.demo_sets} sets; tests over the {exp.runs} sessions")
    if "hfdaql" not in exp.algorithms:
        return f"sessions resampled; tests over the {exp.runs} sessions"
    return ("sessions resampled: conditional on this one demonstration set (another set "
            f"would give other numbers); tests over its {exp.runs} sessions")


def unit_scores(results: Results, values: np.ndarray, unit: str = DEFAULT_RESAMPLE) -> np.ndarray:
    """`values` (..., runs, ...) with the runs axis at 1 averaged within each
    demonstration set when the unit is the set (see :func:`units`)."""
    if units(results, unit) == "sessions":
        return values
    exp = results.experiment
    shape = values.shape
    return values.reshape(shape[0], exp.demo_sets, exp.sessions, *shape[2:]).mean(axis=2)


@dataclass(frozen=True)
class EpisodeTests:
    """Per-episode tests of one algorithm against HfDAQL over the units (sessions, or
    demonstration sets' means)."""

    algorithm: str
    test: str
    t: np.ndarray  # (episodes,)
    p: np.ndarray  # two-sided
    p_fdr: np.ndarray  # Benjamini–Hochberg adjusted over the episodes
    critical: np.ndarray  # two-sided 5 % critical value of t at each episode's df
    df: np.ndarray  # degrees of freedom at each episode (Welch's change, the others' not)
    unit: str = "sessions"  # what was tested: "sessions" or "sets" (their means)
    n: int = 0  # how many units


def _compared(results: Results) -> list[tuple[int, str]]:
    algs = results.experiment.algorithms
    if "hfdaql" not in algs or results.experiment.runs < 2:
        return []
    return [(n, a) for n, a in enumerate(algs) if a != "hfdaql"]


def episode_tests(results: Results, test: str = DEFAULT_TEST, alpha: float = SIGNIFICANCE,
                  unit: str = DEFAULT_RESAMPLE) -> dict[str, EpisodeTests]:  # fmt: skip
    """Each other algorithm against HfDAQL, episode by episode (the paper's Figure 4),
    over the sessions or, with more than one set and `unit` "sets", over the set means
    (the paired test pairs an algorithm's set mean with HfDAQL's of the same set)."""
    _check_test(test)
    compared = _compared(results)
    if not compared:
        return {}
    steps = unit_scores(results, results.field("steps"), unit)
    kind = units(results, unit)
    if steps.shape[1] < 2:
        return {}
    ref = steps[results.experiment.algorithms.index("hfdaql")]
    out = {}
    for n, a in compared:
        r = ttest(steps[n], ref, test)
        t, p = np.asarray(r.statistic, float), np.asarray(r.pvalue, float)
        df = np.broadcast_to(np.asarray(r.df, float), t.shape)
        critical = np.where(np.isfinite(df), t_quantile(1.0 - alpha / 2.0, df), np.nan)
        out[a] = EpisodeTests(a, test, t, p, _bh(p), critical, df, kind, steps.shape[1])
    return out


def t_curves(results: Results, test: str = DEFAULT_TEST,
             unit: str = DEFAULT_RESAMPLE) -> dict[str, np.ndarray]:  # fmt: skip
    """Per-episode t of each other algorithm against HfDAQL (the paper's Figure 4)."""
    return {a: e.t for a, e in episode_tests(results, test, unit=unit).items()}


def critical_values(results: Results, test: str = DEFAULT_TEST, alpha: float = SIGNIFICANCE,
                    unit: str = DEFAULT_RESAMPLE) -> dict[str, np.ndarray]:  # fmt: skip
    """The two-sided critical t of every episode (constant but for Welch's, whose
    degrees of freedom change from episode to episode)."""
    return {a: e.critical for a, e in episode_tests(results, test, alpha, unit).items()}


def critical_line(results: Results, test: str = DEFAULT_TEST, alpha: float = SIGNIFICANCE,
                  unit: str = DEFAULT_RESAMPLE) -> tuple[float, float] | None:  # fmt: skip
    """(t*, df) of Figure 4's line: the two-sided critical value of `test` over the units
    (for Welch's t, whose df change from episode to episode, at their median), or None
    when there is nothing to test."""
    tests = episode_tests(results, test, alpha, unit)
    if not tests:
        return None
    df = next(iter(tests.values())).df
    median = float(np.nanmedian(df)) if np.isfinite(df).any() else math.nan
    return float(t_quantile(1.0 - alpha / 2.0, median)), median


@dataclass(frozen=True)
class SignificantCounts:
    """Episodes where HfDAQL needs significantly fewer (better) or more (worse) steps,
    raw (p < α) and with the false discovery rate controlled (BH-adjusted p < α)."""

    algorithm: str
    test: str
    episodes: int  # how many episodes were counted
    better: int
    better_fdr: int
    worse: int
    worse_fdr: int
    unit: str = "sessions"  # what was tested (see EpisodeTests)
    family: int = 0  # how many episodes Benjamini–Hochberg adjusted over
    n: int = 0  # how many units were tested


def significant_counts(results: Results, test: str = DEFAULT_TEST, alpha: float = SIGNIFICANCE,
                       first: int | None = None, unit: str = DEFAULT_RESAMPLE,
                       fdr_over_first: bool = False) -> dict[str, SignificantCounts]:  # fmt: skip
    """Counts over all episodes, or the `first` ones; Benjamini–Hochberg adjusts over
    all episodes, or with `fdr_over_first` over the counted ones only (the claim's own
    family of hypotheses)."""
    out = {}
    for a, e in episode_tests(results, test, alpha, unit).items():
        n = len(e.t) if first is None else min(first, len(e.t))
        t, p = e.t[:n], e.p[:n]
        q = _bh(p) if fdr_over_first else e.p_fdr[:n]
        with np.errstate(invalid="ignore"):
            out[a] = SignificantCounts(
                a, test, n, int(((p < alpha) & (t > 0)).sum()), int(((q < alpha) & (t > 0)).sum()),
                int(((p < alpha) & (t < 0)).sum()), int(((q < alpha) & (t < 0)).sum()),
                e.unit, n if fdr_over_first else len(e.t), e.n,
            )  # fmt: skip
    return out


# -- one score per run, and intervals over runs ------------------------------------------------


def run_scores(results: Results, measure: str = "early") -> np.ndarray:
    """(algorithms, runs): one score per run (see MEASURES)."""
    if measure not in MEASURES:
        raise ValueError(f"unknown measure {measure!r} (choose from {', '.join(MEASURES)})")
    if measure == "first_seconds":
        return results.field("robot_seconds")[:, :, 0].copy()
    steps = results.field("steps")
    n = steps.shape[2]
    window = {"first": slice(0, 1), "early": slice(0, min(EARLY_EPISODES, n)),
              "middle": slice(min(50, n - 1), min(100, n)), "all": slice(0, n),
              "late": slice(max(0, n - LATE_EPISODES), n)}[measure]
    return steps[:, :, window].mean(axis=2)


def iqm(values: np.ndarray, axis: int | None = -1) -> np.ndarray:
    """The interquartile mean: the mean of the middle 50 % (rliable's IQM), as
    ``scipy.stats.trim_mean(values, 0.25, axis)`` computes it."""
    a = np.asarray(values)
    if a.size == 0:
        return np.float64(np.nan)
    if axis is None:
        a, axis = a.ravel(), 0
    n = a.shape[axis]
    low = int(0.25 * n)
    middle = np.partition(a, (low, n - low - 1), axis)  # the same partition: the same sum
    kept = [slice(None)] * a.ndim
    kept[axis] = slice(low, n - low)
    return np.asarray(middle[tuple(kept)], np.float64).mean(axis=axis)


STATISTICS: dict[str, Callable] = {"iqm": iqm, "mean": np.mean, "median": np.median}


@dataclass(frozen=True)
class Interval:
    """An estimate and its confidence interval (NaN where it cannot be had)."""

    estimate: float
    low: float
    high: float

    def format(self, spec: str = ",.0f", unit: str = "") -> str:
        """E.g. "1,234 [1,100, 1,400]"."""
        if not math.isfinite(self.low):
            return f"{self.estimate:{spec}}{unit}"
        return f"{self.estimate:{spec}}{unit} [{self.low:{spec}}, {self.high:{spec}}]"

    def __contains__(self, value: float) -> bool:
        return self.low <= value <= self.high


def _groups(strata: np.ndarray) -> list[np.ndarray]:
    return [np.flatnonzero(strata == s) for s in np.unique(strata)]


def _two_stage(statistic: Callable[[np.ndarray], np.ndarray], groups: list[np.ndarray],
               confidence: float, resamples: int) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """The percentile interval of the two-stage cluster bootstrap: draw as many sets as
    there are, with replacement, then within each drawn set as many of its sessions,
    with replacement. Vectorised in batches; seeded. Sets of unequal size are drawn
    with the largest one's count of sessions each (each set then weighs the same)."""
    sizes = np.array([len(g) for g in groups])
    table = np.zeros((len(groups), sizes.max()), dtype=np.int64)
    for n, g in enumerate(groups):
        table[n, : len(g)] = g
    rng = np.random.default_rng(BOOTSTRAP_SEED)
    parts = []
    for first in range(0, resamples, 1_000):
        b = min(1_000, resamples - first)
        chosen = rng.integers(0, len(groups), (b, len(groups)))  # (b, sets)
        within = (rng.random((b, len(groups), table.shape[1])) *
                  sizes[chosen][..., None]).astype(np.int64)  # fmt: skip
        idx = table[chosen[..., None], within].reshape(b, -1)
        with np.errstate(invalid="ignore", divide="ignore"):
            parts.append(np.asarray(statistic(idx), dtype=np.float64).reshape(-1, b))
    draws = np.concatenate(parts, axis=1)
    tail = (1.0 - confidence) / 2.0 * 100.0
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # an all-NaN statistic stays NaN
        low, high = np.percentile(draws, [tail, 100.0 - tail], axis=1)
    return low, high


def bootstrap_interval(statistic: Callable[[np.ndarray], np.ndarray], strata: np.ndarray,
                       resample: str = DEFAULT_RESAMPLE, confidence: float = CONFIDENCE,
                       resamples: int = RESAMPLES) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """The percentile interval of `statistic` over the runs: with `resample` "sets" and
    more than one stratum (demonstration set), the two-stage cluster bootstrap (sets,
    then sessions within each drawn set); else the stratified bootstrap (sessions
    within their set, drawn as ``scipy.stats.bootstrap`` draws), conditional on the
    sets. `statistic` takes an integer array of run indices (..., n) and returns its
    statistics along the last axis, shape (k, ...); `strata` gives each run's stratum
    (its demonstration set). Returns (low, high), each of shape (k,); NaN where too few
    runs to resample."""
    if resample not in RESAMPLING:
        raise ValueError(f"unknown resampling {resample!r} (choose from {', '.join(RESAMPLING)})")
    groups = _groups(np.asarray(strata))
    k = np.atleast_1d(statistic(np.concatenate(groups)[None, :])).shape[0]
    if resample == "sets" and len(groups) > 1:
        return _two_stage(statistic, groups, confidence, resamples)
    if any(len(g) < 2 for g in groups):
        return np.full(k, np.nan), np.full(k, np.nan)

    # scipy.stats.bootstrap's draws, in its order: per batch, each set's sessions in turn.
    rng = np.random.default_rng(BOOTSTRAP_SEED)
    parts = []
    for first in range(0, resamples, 1_000):
        b = min(1_000, resamples - first)
        idx = np.concatenate([g[rng.integers(0, len(g), (b, len(g)))] for g in groups], axis=-1)
        with np.errstate(invalid="ignore", divide="ignore"):
            parts.append(statistic(idx))
    return _percentile_interval(np.concatenate(parts, axis=-1), confidence)


def _percentile_interval(draws: np.ndarray, confidence: float) -> tuple[np.ndarray, np.ndarray]:
    """The percentile interval of bootstrap `draws` (k, resamples), as
    ``scipy.stats.bootstrap`` takes it (``scipy.stats.quantile``'s "linear" method);
    NaN in a row wherever a draw is NaN."""
    draws = np.asarray(draws, np.float64)
    y = np.sort(draws, axis=-1)
    n = np.float64(y.shape[-1])
    alpha = np.float64((1 - confidence) / 2)
    ps = np.stack([alpha, 1 - alpha])
    jg = ps * n + (1 - ps)
    jp1 = jg // 1
    j = jp1 - 1
    g = np.where(j < 0, 0.0, jg % 1)
    j, jp1 = (np.clip(v, 0.0, n - 1).astype(np.int64) for v in (j, jp1))
    with np.errstate(invalid="ignore"):
        ci = (1 - g) * y[..., j] + g * y[..., jp1]  # (k, 2)
    ci[np.isnan(draws).any(axis=-1)] = np.nan
    return np.atleast_1d(ci[..., 0]), np.atleast_1d(ci[..., 1])


def _interval(estimate, low, high) -> Interval:
    return Interval(float(estimate), float(low), float(high))


def interval(values: np.ndarray, strata: np.ndarray, statistic: str = "iqm",
             resample: str = DEFAULT_RESAMPLE) -> Interval:  # fmt: skip
    """`statistic` ("iqm", "mean" or "median") of one score per run, with its interval."""
    values = np.asarray(values, dtype=np.float64)
    func = STATISTICS[statistic]
    low, high = bootstrap_interval(lambda idx: func(values[idx], axis=-1)[None], strata,
                                   resample)  # fmt: skip
    return Interval(float(func(values, axis=None)), float(low[0]), float(high[0]))


@dataclass(frozen=True)
class Aggregate:
    """One algorithm's scores over the runs: IQM and mean with their intervals, the
    median and the range."""

    algorithm: str
    measure: str
    iqm: Interval
    mean: Interval
    median: float
    least: float
    most: float


def aggregates(results: Results, measure: str = "early", resample: str = DEFAULT_RESAMPLE,
               intervals: bool = True) -> dict[str, Aggregate]:  # fmt: skip
    """Every algorithm's aggregate of `measure` over the runs; without `intervals` the
    IQM and the mean come without confidence intervals (NaN)."""
    scores = run_scores(results, measure)  # (algorithms, runs)
    n_alg = scores.shape[0]
    if intervals:
        def both(idx):
            x = scores[:, idx]  # (algorithms, ..., n)
            return np.concatenate([iqm(x, axis=-1), x.mean(axis=-1)])

        low, high = bootstrap_interval(both, results.demo_set(), resample)
    else:
        low = high = np.full(2 * n_alg, np.nan)
    out = {}
    for a, name in enumerate(results.experiment.algorithms):
        v = scores[a]
        out[name] = Aggregate(
            name, measure, _interval(iqm(v, axis=None), low[a], high[a]),
            _interval(v.mean(), low[n_alg + a], high[n_alg + a]),
            float(np.median(v)), float(v.min()), float(v.max()),
        )  # fmt: skip
    return out


def paired_ratio(x: np.ndarray, y: np.ndarray, strata: np.ndarray,
                 resample: str = DEFAULT_RESAMPLE) -> Interval:  # fmt: skip
    """mean(x) ÷ mean(y) of paired scores (run by run), with the interval of the
    bootstrap that resamples the pairs together."""

    def ratio(idx):
        with np.errstate(invalid="ignore", divide="ignore"):
            return (x[idx].mean(axis=-1) / y[idx].mean(axis=-1))[None]

    low, high = bootstrap_interval(ratio, strata, resample)
    with np.errstate(invalid="ignore", divide="ignore"):
        return _interval(x.mean() / y.mean(), low[0], high[0])


def ratio(results: Results, other: str, reference: str = "hfdaql", measure: str = "all",
          resample: str = DEFAULT_RESAMPLE) -> Interval:  # fmt: skip
    """How many times `reference`'s steps `other` needs: the ratio of their mean scores
    over the same runs (see MEASURES), with its interval."""
    algs = results.experiment.algorithms
    scores = run_scores(results, measure)
    return paired_ratio(scores[algs.index(other)], scores[algs.index(reference)],
                        results.demo_set(), resample)  # fmt: skip


# -- the early-episode claim, tested once ---------------------------------------------------------


def _effect(x: np.ndarray, y: np.ndarray, test: str) -> np.ndarray:
    """Standardised difference of x over y along the last axis: Cohen's d_z for the
    paired test (mean difference ÷ its standard deviation), else Cohen's d with the
    pooled (Student) or the averaged (Welch) variance."""
    with np.errstate(invalid="ignore", divide="ignore"):
        if test == "paired":
            diff = x - y
            return diff.mean(axis=-1) / diff.std(axis=-1, ddof=1)
        vx, vy = x.var(axis=-1, ddof=1), y.var(axis=-1, ddof=1)
        if test == "student":
            nx, ny = x.shape[-1], y.shape[-1]
            scale = np.sqrt(((nx - 1) * vx + (ny - 1) * vy) / (nx + ny - 2))
        else:
            scale = np.sqrt((vx + vy) / 2.0)
        return (x.mean(axis=-1) - y.mean(axis=-1)) / scale


def exceedances(t: np.ndarray, critical: float, episodes: int) -> tuple[int, int]:
    """In how many of the first `episodes` episodes t lies above the critical value
    (HfDAQL significantly better), and how many episodes were counted."""
    first = np.asarray(t)[:episodes]
    return int(np.count_nonzero(first > critical)), len(first)


@dataclass(frozen=True)
class EarlyTest:
    """The early-episode claim tested once: one score per run (the mean steps over the
    first `episodes` episodes) of an algorithm against HfDAQL's in the same runs."""

    algorithm: str
    episodes: int
    test: str
    t: float
    p: float
    ratio: Interval  # the other's mean score ÷ HfDAQL's: how many times the steps
    effect: Interval  # standardised effect size over the sessions (see _effect)
    unit: str = "sessions"  # what the t test ran over: "sessions" or "sets" (their means)
    n: int = 0  # how many units

    @property
    def significant(self) -> bool:
        return bool(self.p < SIGNIFICANCE)

    @property
    def effect_name(self) -> str:
        return "d_z" if self.test == "paired" else "d"


def early_tests(results: Results, episodes: int = EARLY_EPISODES, test: str = DEFAULT_TEST,
                resample: str = DEFAULT_RESAMPLE) -> list[EarlyTest]:  # fmt: skip
    _check_test(test)
    compared = _compared(results)
    if not compared:
        return []
    k = min(episodes, results.experiment.episodes)
    means = results.field("steps")[:, :, :k].mean(axis=2)
    ref = means[results.experiment.algorithms.index("hfdaql")]
    others = means[[n for n, _ in compared]]  # (compared, runs)

    def ratio_and_effect(idx):
        x, y = others[:, idx], ref[idx]
        return np.concatenate([x.mean(axis=-1) / y.mean(axis=-1), _effect(x, y, test)])

    low, high = bootstrap_interval(ratio_and_effect, results.demo_set(), resample)
    point = ratio_and_effect(np.arange(means.shape[1]))
    m = len(compared)
    tested = unit_scores(results, means, resample)  # set means when the set is the unit
    kind = units(results, resample)
    out = []
    for c, (n, a) in enumerate(compared):
        r = ttest(tested[n], tested[results.experiment.algorithms.index("hfdaql")], test)
        out.append(EarlyTest(a, k, test, float(r.statistic), float(r.pvalue),
                             _interval(point[c], low[c], high[c]),
                             _interval(point[m + c], low[m + c], high[m + c]),
                             kind, tested.shape[1]))  # fmt: skip
    return out


# -- the summary table --------------------------------------------------------------------------


@dataclass(frozen=True)
class SummaryRow:
    algorithm: str
    label: str
    first_steps: float  # episode 1, mean over runs
    early_steps: float  # mean over the first 10 episodes
    late_steps: float  # mean over the last 50 episodes
    first_seconds: float  # robot time of episode 1, mean over runs
    truncated: int  # truncated episodes, all runs
    coverage: float | None  # HfDAQL: share of free cells its heuristic covers (first set)
    first: Aggregate | None = None  # episode 1's steps: median and range
    early: Aggregate | None = None  # mean steps of episodes 1-10: IQM, mean and CIs
    late: Aggregate | None = None  # mean steps of the last 50 episodes
    seconds: Aggregate | None = None  # robot time of episode 1


def summary(results: Results, resample: str = DEFAULT_RESAMPLE) -> list[SummaryRow]:
    steps = results.field("steps")
    secs = results.field("robot_seconds")
    trunc = results.field("truncated")
    n = results.experiment.episodes
    # Intervals for the early and the late episodes; medians and ranges for episode 1.
    early, late = (aggregates(results, m, resample) for m in ("early", "late"))
    first, seconds = (aggregates(results, m, intervals=False) for m in ("first", "first_seconds"))
    rows = []
    for a, name in enumerate(results.experiment.algorithms):
        rows.append(SummaryRow(
            name, ALGORITHMS[name],
            float(steps[a, :, 0].mean()),
            float(steps[a, :, : min(EARLY_EPISODES, n)].mean()),
            float(steps[a, :, max(0, n - LATE_EPISODES):].mean()),
            float(secs[a, :, 0].mean()),
            int(trunc[a].sum()),
            results.coverage if name == "hfdaql" else None,
            first[name], early[name], late[name], seconds[name],
        ))  # fmt: skip
    return rows


# -- the greedy evaluation ----------------------------------------------------------------------


@dataclass(frozen=True)
class GreedyRow:
    """The greedy policy of one algorithm at one checkpoint, over the runs."""

    algorithm: str
    checkpoint: int  # after this many training episodes
    success: Interval  # share of the evaluation episodes that reached the goal
    steps: Interval  # IQM over runs of each run's mean greedy steps (cut ones count the cap)


def greedy_summary(results: Results, resample: str = DEFAULT_RESAMPLE,
                   checkpoints: tuple[int, ...] | None = None) -> list[GreedyRow]:  # fmt: skip
    """Per algorithm and checkpoint, over the runs that reached the checkpoint;
    `checkpoints` when the evaluation ran at others than ``eval_every``'s. When every
    run reached every checkpoint, one bootstrap serves all the rows (the same draws)."""
    exp, ev = results.experiment, results.evaluation
    if ev is None:
        return []
    strata = results.demo_set()
    marks = exp.checkpoints if checkpoints is None else checkpoints
    reached = 1.0 - ev[..., RECORD_FIELDS.index("truncated")].mean(axis=-1)  # (a, runs, c)
    steps = ev[..., RECORD_FIELDS.index("steps")].mean(axis=-1)
    if all((results.done[a] >= c).all() for c in marks for a in range(len(exp.algorithms))):
        # (a·c, runs) of each score, then their statistics along the resampled runs.
        r = reached.transpose(0, 2, 1).reshape(-1, exp.runs)
        s = steps.transpose(0, 2, 1).reshape(-1, exp.runs)

        def both(idx):
            return np.concatenate([r[:, idx].mean(axis=-1), iqm(s[:, idx], axis=-1)])

        low, high = bootstrap_interval(both, strata, resample)
        point = both(np.arange(exp.runs)[None, :])[:, 0]
        n = r.shape[0]
        rows = []
        for c, checkpoint in enumerate(marks):
            for a, name in enumerate(exp.algorithms):
                k = a * len(marks) + c
                rows.append(GreedyRow(name, checkpoint, _interval(point[k], low[k], high[k]),
                                      _interval(point[n + k], low[n + k], high[n + k])))
        return rows
    rows = []
    for c, checkpoint in enumerate(marks):
        for a, name in enumerate(exp.algorithms):
            runs = np.flatnonzero(results.done[a] >= checkpoint)
            if len(runs) == 0:
                continue
            rows.append(GreedyRow(name, checkpoint,
                                  interval(reached[a, runs, c], strata[runs], "mean", resample),
                                  interval(steps[a, runs, c], strata[runs], "iqm", resample)))
    return rows


def format_duration(seconds: float) -> str:
    """Robot time as the paper speaks of it: 3.5 h, 33 min, 4.8 min, 40 s."""
    if seconds >= 3600:
        return f"{seconds / 3600:.1f} h"
    if seconds >= 60:
        return f"{seconds / 60:.1f} min"
    return f"{seconds:.0f} s"
