"""The statistics, each held to scipy computing it directly on known data."""

import numpy as np
import pytest
from scipy import stats as sp

from hfdlab.core import stats
from hfdlab.core.demo_sets import DemoSet
from hfdlab.core.experiment import Results
from hfdlab.core.params import RECORD_FIELDS, Experiment
from hfdlab.core.study import partial_spearman

STEPS = RECORD_FIELDS.index("steps")


def known(sets=3, sessions=6, episodes=40, seed=0) -> Results:
    """Q-learning, HAQL and HfDAQL with log-normal steps: Q-learning about 4×
    HfDAQL's early, HAQL a little more than HfDAQL, sessions correlated across
    algorithms (the same starts), demonstration sets of different difficulty."""
    rng = np.random.default_rng(seed)
    exp = Experiment(episodes=episodes, sessions=sessions, demo_sets=sets)
    runs = exp.runs
    start = rng.normal(0, 0.5, (1, runs, episodes))  # shared by the algorithms of a run
    by_set = np.repeat(rng.normal(0, 0.3, sets), sessions)[None, :, None]
    level = np.array([6.0, 4.8, 4.5])[:, None, None]
    decay = np.array([1.5, 0.4, 0.3])[:, None, None] * np.exp(-np.arange(episodes) / 8)
    steps = np.round(np.exp(level + decay + start + by_set + rng.normal(0, 0.6, (3, runs,
                                                                                  episodes))))
    records = np.zeros((3, runs, episodes, len(RECORD_FIELDS)))
    records[..., STEPS] = steps
    records[..., RECORD_FIELDS.index("robot_seconds")] = steps * 0.6
    done = np.full((3, runs), episodes, dtype=np.int64)
    return Results(exp, records, done, {}, [DemoSet([], d) for d in range(sets)])


@pytest.fixture(scope="module")
def results():
    return known()


@pytest.mark.parametrize("test, scipy_test", [
    ("paired", lambda a, b: sp.ttest_rel(a, b)),
    ("welch", lambda a, b: sp.ttest_ind(a, b, equal_var=False)),
    ("student", lambda a, b: sp.ttest_ind(a, b, equal_var=True)),
])  # fmt: skip
def test_per_episode_tests_are_scipys(results, test, scipy_test):
    steps = results.field("steps")
    tests = stats.episode_tests(results, test, unit="sessions")
    assert set(tests) == {"q", "haql"}
    for a, other in (("q", 0), ("haql", 1)):
        for e in (0, 7, 39):
            want = scipy_test(steps[other, :, e], steps[2, :, e])
            assert tests[a].t[e] == pytest.approx(want.statistic, rel=1e-12)
            assert tests[a].p[e] == pytest.approx(want.pvalue, rel=1e-9)
            assert tests[a].critical[e] == pytest.approx(sp.t.ppf(0.975, want.df), rel=1e-12)
    assert np.array_equal(stats.t_curves(results, test, "sessions")["q"], tests["q"].t)


def test_the_paired_test_is_the_default_and_differs_from_welchs(results):
    paired = stats.t_curves(results, unit="sessions")
    welch = stats.t_curves(results, "welch", "sessions")
    assert np.array_equal(paired["q"], stats.t_curves(results, "paired", "sessions")["q"])
    assert not np.allclose(paired["haql"], welch["haql"])
    # Welch's degrees of freedom change with the variances: so does its critical value.
    assert np.ptp(stats.episode_tests(results, "welch", unit="sessions")["q"].critical) > 0
    assert np.ptp(stats.episode_tests(results, "paired", unit="sessions")["q"].critical) == 0


def test_benjamini_hochberg_counts_beside_the_raw_ones(results):
    for test in stats.TESTS:
        for a, e in stats.episode_tests(results, test, unit="sessions").items():
            assert np.allclose(e.p_fdr, sp.false_discovery_control(e.p, method="bh"))
            c = stats.significant_counts(results, test, unit="sessions")[a]
            assert c.better == int(((e.p < 0.05) & (e.t > 0)).sum())
            assert c.better_fdr == int(((e.p_fdr < 0.05) & (e.t > 0)).sum())
            assert c.worse == int(((e.p < 0.05) & (e.t < 0)).sum())
            assert c.better_fdr <= c.better and c.worse_fdr <= c.worse
    # Q-learning's lead is large: every episode, raw or controlled; HAQL's is not.
    counts = stats.significant_counts(results, unit="sessions")
    assert counts["q"].better_fdr == 40
    assert counts["haql"].better_fdr < counts["haql"].better
    first = stats.significant_counts(results, first=10, unit="sessions")["haql"]
    assert first.episodes == 10 and first.better <= 10


def test_iqm_is_the_25_percent_trimmed_mean():
    x = np.array([1.0, 2, 3, 4, 5, 6, 7, 1000])
    assert stats.iqm(x, axis=None) == sp.trim_mean(x, 0.25) == 4.5


def test_intervals_are_scipys_stratified_percentile_bootstrap(results):
    scores = stats.run_scores(results, "early")
    v, strata = scores[2], results.demo_set()
    groups = tuple(v[strata == d] for d in range(3))

    def concatenated(stat):
        return lambda *s, axis=-1: stat(np.concatenate(s, axis=-1), axis=-1)

    for name, func in (("iqm", lambda x, axis: sp.trim_mean(x, 0.25, axis=axis)),
                       ("mean", np.mean)):  # fmt: skip
        want = sp.bootstrap(groups, concatenated(func), n_resamples=stats.RESAMPLES,
                            vectorized=True, method="percentile", batch=1_000,
                            rng=np.random.default_rng(stats.BOOTSTRAP_SEED)).confidence_interval
        got = stats.interval(v, strata, name, "sessions")
        assert got.low == pytest.approx(want.low, rel=1e-12)
        assert got.high == pytest.approx(want.high, rel=1e-12)
        assert got.low < got.estimate < got.high
    agg = stats.aggregates(results, "early", "sessions")["hfdaql"]
    assert agg.iqm.estimate == pytest.approx(sp.trim_mean(v, 0.25))
    assert agg.mean.estimate == pytest.approx(v.mean())
    assert (agg.median, agg.least, agg.most) == (np.median(v), v.min(), v.max())
    assert agg.iqm.low == pytest.approx(stats.interval(v, strata, "iqm", "sessions").low,
                                        rel=1e-12)  # fmt: skip
    # By default the demonstration sets are resampled, then the sessions within them.
    two_stage = stats.aggregates(results, "early")["hfdaql"].iqm
    assert two_stage.low == pytest.approx(stats.interval(v, strata, "iqm").low, rel=1e-12)
    assert two_stage.low < agg.iqm.low and two_stage.high > agg.iqm.high


def test_stratified_resampling_holds_the_sets_fixed_and_set_resampling_does_not():
    """Sets that differ but whose sessions agree: resampling sessions within their set
    changes nothing, resampling the sets changes the mean."""
    v = np.repeat([100.0, 200.0, 400.0, 800.0], 5)
    strata = np.repeat(np.arange(4), 5)
    within = stats.interval(v, strata, "mean", "sessions")
    across = stats.interval(v, strata, "mean", "sets")
    assert within.low == within.high == pytest.approx(375.0)
    assert across.low < 300 and across.high > 450
    assert np.isnan(stats.interval(v[:1], strata[:1], "mean").low)  # one run: no interval


def test_the_early_test_with_its_ratio_and_effect_size(results):
    means = results.field("steps")[:, :, :10].mean(axis=2)
    (q, haql) = stats.early_tests(results, resample="sessions")
    want = sp.ttest_rel(means[0], means[2])
    assert (q.t, q.p) == (pytest.approx(want.statistic), pytest.approx(want.pvalue))
    assert q.ratio.estimate == pytest.approx(means[0].mean() / means[2].mean())
    diff = means[0] - means[2]
    assert q.effect.estimate == pytest.approx(diff.mean() / diff.std(ddof=1))
    assert q.ratio.low < q.ratio.estimate < q.ratio.high and q.ratio.low > 2
    assert q.significant and q.effect_name == "d_z"
    (welch, _) = stats.early_tests(results, test="welch", resample="sessions")
    sd = np.sqrt((means[0].var(ddof=1) + means[2].var(ddof=1)) / 2)
    assert welch.effect.estimate == pytest.approx(diff.mean() / sd)
    assert welch.t == pytest.approx(sp.ttest_ind(means[0], means[2], equal_var=False).statistic)
    assert haql.ratio.estimate < q.ratio.estimate


def test_the_summary_gives_medians_ranges_and_intervals(results):
    rows = stats.summary(results)
    first = results.field("steps")[:, :, 0]
    for a, row in enumerate(rows):
        assert row.first.median == np.median(first[a])
        assert (row.first.least, row.first.most) == (first[a].min(), first[a].max())
        assert row.early.iqm.low <= row.early.iqm.estimate <= row.early.iqm.high
        assert row.late.mean.estimate == pytest.approx(results.field("steps")[a, :, -50:].mean())
        assert row.seconds.median == pytest.approx(0.6 * np.median(first[a]))


def test_a_test_nobody_asked_for_is_refused(results):
    with pytest.raises(ValueError, match="unknown test 'sign'"):
        stats.t_curves(results, "sign")


def test_partial_spearman_separates_a_cause_from_its_companion():
    """y follows z; x goes with z but adds nothing: the marginal ρ(y, x) is large, the
    partial given z is near 0, and the partial of y with z given x stays large."""
    rng = np.random.default_rng(3)
    z = rng.normal(size=2000)
    x = z + rng.normal(0, 0.5, 2000)
    y = -z + rng.normal(0, 0.5, 2000)
    assert sp.spearmanr(y, x).statistic < -0.6
    assert abs(partial_spearman(y, x, z)) < 0.05
    assert partial_spearman(y, z, x) < -0.6
    # The same as correlating the residuals of the ranks regressed on the ranks of z.
    ry, rx, rz = (sp.rankdata(v) for v in (y, x, z))
    design = np.column_stack([np.ones_like(rz), rz])

    def residual(v):
        return v - design @ np.linalg.lstsq(design, v, rcond=None)[0]

    want = sp.pearsonr(residual(ry), residual(rx)).statistic
    assert partial_spearman(y, x, z) == pytest.approx(want, abs=1e-12)
