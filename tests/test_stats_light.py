"""core.stats computes scipy.stats' methods without importing scipy.stats (`train`'s
summary would pay half a second or more for it): every light function gives scipy.stats'
own numbers, bit for bit, on data of the shapes `train` produces."""

import warnings

import numpy as np
import pytest
from scipy import stats as sp

from hfdlab.core import stats
from hfdlab.core.experiment import run_experiment
from hfdlab.core.params import Experiment, Params
from hfdlab.sim.lab import Lab
from hfdlab.sim.maps import load_map
from hfdlab.tui import train_view

RUNS = range(2, 21)


def steps(rng, n: int, episodes: int = 12, scale: float = 1_000.0) -> np.ndarray:
    """(runs, episodes) of whole steps, with the degenerate columns real runs give."""
    x = np.ceil(rng.exponential(scale, (n, episodes))).astype(np.int64)
    x[:, 0] = 7  # constant
    return x


def same(ours, theirs) -> None:
    np.testing.assert_array_equal(np.asarray(ours, float), np.asarray(theirs, float))


def scipy_ttest(a, b, test, axis=0):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        if test == "paired":
            return sp.ttest_rel(a, b, axis=axis)
        return sp.ttest_ind(a, b, axis=axis, equal_var=test == "student")


@pytest.mark.parametrize("test", sorted(stats.TESTS))
@pytest.mark.parametrize("n", RUNS)
def test_the_t_tests_equal_scipys(test, n):
    rng = np.random.default_rng(1_000 + n)
    other, hfdaql = steps(rng, n), steps(rng, n, scale=100.0)  # variances 100× apart
    hfdaql[:, 1] = other[:, 1]  # the same steps in both: t = 0
    hfdaql[:, 2] = other[:, 2] - 5  # a constant difference: an infinite paired t
    ours, theirs = stats.ttest(other, hfdaql, test), scipy_ttest(other, hfdaql, test)
    for field in ("statistic", "pvalue", "df"):
        same(getattr(ours, field), getattr(theirs, field))
    assert np.isnan(ours.statistic[0]) and np.isnan(ours.pvalue[0])  # both constant, equal
    # set means (floats) and one score per run (the early test: 1-D)
    means = rng.normal(500.0, 80.0, (2, n))
    ours, theirs = stats.ttest(*means, test), scipy_ttest(*means, test)
    for field in ("statistic", "pvalue", "df"):
        same(getattr(ours, field), getattr(theirs, field))


def test_the_critical_t_equals_scipys():
    df = np.concatenate([np.arange(1.0, 40.0), np.random.default_rng(2).uniform(1, 38, 200),
                         [np.nan, 0.0, -1.0, np.inf]])  # fmt: skip
    for q in (0.975, 0.95, 0.995):
        same(stats.t_quantile(q, df), sp.t.ppf(q, df))
        same(stats.t_quantile(q, 7.5), sp.t.ppf(q, 7.5))


@pytest.mark.parametrize("m", [1, 2, 3, 10, 100, 300])
def test_benjamini_hochberg_equals_scipys(m):
    rng = np.random.default_rng(m)
    p = rng.uniform(0, 1, m) ** 3
    p[: m // 3] = p[0]  # ties
    p[m // 2 :: 7] = 0.0
    same(stats._bh(p), sp.false_discovery_control(p, method="bh"))
    p[1::5] = np.nan  # no difference at all: stays NaN, the rest adjusted among themselves
    ok = np.isfinite(p)
    ours = stats._bh(p)
    assert np.isnan(ours[~ok]).all()
    same(ours[ok], sp.false_discovery_control(p[ok], method="bh"))


@pytest.mark.parametrize("n", [1, *RUNS, 57])
def test_the_iqm_equals_scipys_trimmed_mean(n):
    rng = np.random.default_rng(n)
    x = steps(rng, n).T.astype(float)  # (episodes, runs)
    same(stats.iqm(x, axis=-1), sp.trim_mean(x, 0.25, axis=-1))
    same(stats.iqm(x, axis=None), sp.trim_mean(x, 0.25, axis=None))
    whole = steps(rng, n)  # integers, along the first axis
    same(stats.iqm(whole, axis=0), sp.trim_mean(whole, 0.25, axis=0))
    idx = rng.integers(0, n, (3, 50, n))  # a bootstrap's batch: (k, b, n)
    same(stats.iqm(x[:3, None, :][..., idx[0]], axis=-1),
         sp.trim_mean(x[:3, None, :][..., idx[0]], 0.25, axis=-1))  # fmt: skip


def scipy_interval(statistic, strata):
    """main's stratified bootstrap, through scipy.stats.bootstrap."""
    groups = stats._groups(np.asarray(strata))

    def func(*chosen, axis=-1):
        return statistic(np.concatenate(chosen, axis=-1))

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ci = sp.bootstrap(tuple(groups), func, n_resamples=stats.RESAMPLES, vectorized=True,
                          method="percentile", confidence_level=stats.CONFIDENCE,
                          rng=np.random.default_rng(stats.BOOTSTRAP_SEED),
                          batch=1_000).confidence_interval  # fmt: skip
    return np.atleast_1d(ci.low), np.atleast_1d(ci.high)


@pytest.mark.parametrize("sets", [1, 3])
@pytest.mark.parametrize("n", [2, 3, 5, 10, 20])
def test_the_stratified_bootstrap_equals_scipys(n, sets):
    rng = np.random.default_rng(10 * n + sets)
    x, y = steps(rng, n * sets, 4).T, steps(rng, n * sets, 4, 100.0).T  # (episodes, runs)
    strata = np.repeat(np.arange(sets), n)

    def statistic(idx):  # what early_tests asks: ratios, effects (±inf, NaN), IQMs, means
        a, b = x[:, idx], y[:, idx]
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.concatenate([a.mean(axis=-1) / b.mean(axis=-1),
                                   stats._effect(a, b, "paired"), stats._effect(a, b, "welch"),
                                   stats.iqm(a, axis=-1), b.mean(axis=-1)])  # fmt: skip

    ours = stats.bootstrap_interval(statistic, strata, "sessions")
    theirs = scipy_interval(statistic, strata)
    same(ours[0], theirs[0])
    same(ours[1], theirs[1])
    assert not np.isfinite(ours[1]).all()  # the degenerate rows (NaN, infinite) were met


def scipy_stats(monkeypatch):
    """core.stats with main's scipy.stats calls in place of the light ones."""

    def ttest(other, hfdaql, test=stats.DEFAULT_TEST, axis=0):
        return scipy_ttest(other, hfdaql, test, axis)

    def bh(p):
        out = np.full_like(p, np.nan)
        ok = np.isfinite(p)
        if ok.any():
            out[ok] = sp.false_discovery_control(p[ok], method="bh")
        return out

    def bootstrap_interval(statistic, strata, resample=stats.DEFAULT_RESAMPLE, **kw):
        if resample == "sets" and len(np.unique(strata)) > 1:
            return light(statistic, strata, resample, **kw)
        return scipy_interval(statistic, strata)

    light = stats.bootstrap_interval
    monkeypatch.setattr(stats, "ttest", ttest)
    monkeypatch.setattr(stats, "_bh", bh)
    monkeypatch.setattr(stats, "t_quantile", lambda q, df: sp.t.ppf(q, df))
    monkeypatch.setattr(stats, "iqm", lambda v, axis=-1: sp.trim_mean(v, 0.25, axis=axis))
    monkeypatch.setattr(stats, "bootstrap_interval", bootstrap_interval)


@pytest.mark.parametrize("test", sorted(stats.TESTS))
def test_trains_summary_is_the_one_scipy_stats_gives(monkeypatch, test):
    exp = Experiment(episodes=4, sessions=3, params=Params(max_steps=3_000), eval_every=2,
                     eval_episodes=2)  # fmt: skip
    results = run_experiment(Lab.from_map(load_map()), exp)

    def printed():
        return (train_view.summary_cells(results), train_view.statistics_lines(results, test),
                stats.critical_line(results, test), stats.greedy_summary(results))  # fmt: skip

    ours = printed()
    with monkeypatch.context() as m:
        scipy_stats(m)
        theirs = printed()
    assert ours[:2] == theirs[:2]
    assert ours[2] == theirs[2]
    assert [repr(r) for r in ours[3]] == [repr(r) for r in theirs[3]]
