"""The set is the unit: with a demonstration-set effect in the data (HfDAQL's runs
cluster by set, as they do in the paper's protocol), the default intervals cover a
known truth at their nominal rate and the per-episode tests hold their false
discovery rate; resampling sessions within fixed sets does neither."""

import numpy as np
import pytest

from hfdlab.core import stats
from hfdlab.core.demo_sets import DemoSet
from hfdlab.core.experiment import Results
from hfdlab.core.params import RECORD_FIELDS, Experiment

SETS, SESSIONS = 20, 10
SET_SD, RUN_SD, NOISE_SD = 0.3, 0.3, 0.5  # log-sd of the set, the run (shared starts), the rest
REPLICATIONS = 300


def simulated(rng, episodes: int, ratio: float) -> Results:
    """HAQL and HfDAQL over SETS × SESSIONS runs, log-normal steps: the set moves only
    HfDAQL's (H comes from the set), the run moves both (the same starts). The
    population mean of HAQL's steps is `ratio` × HfDAQL's at every episode."""
    exp = Experiment(algorithms=("haql", "hfdaql"), episodes=episodes, sessions=SESSIONS,
                     demo_sets=SETS)  # fmt: skip
    runs = exp.runs
    by_set = np.repeat(rng.normal(0, SET_SD, SETS), SESSIONS)[:, None]
    by_run = rng.normal(0, RUN_SD, (runs, 1))
    # Centred so that each algorithm's mean is exactly its level: E exp(N(0, s²)) = e^(s²/2).
    haql = np.exp(np.log(100 * ratio) + by_run + rng.normal(0, NOISE_SD, (runs, episodes))
                  - (RUN_SD**2 + NOISE_SD**2) / 2)  # fmt: skip
    hfdaql = np.exp(np.log(100.0) + by_set + by_run + rng.normal(0, NOISE_SD, (runs, episodes))
                    - (SET_SD**2 + RUN_SD**2 + NOISE_SD**2) / 2)  # fmt: skip
    records = np.zeros((2, runs, episodes, len(RECORD_FIELDS)))
    records[..., RECORD_FIELDS.index("steps")] = np.stack([haql, hfdaql])
    done = np.full((2, runs), episodes, dtype=np.int64)
    return Results(exp, records, done, {}, [DemoSet([], d) for d in range(SETS)])


def test_the_default_interval_of_a_ratio_covers_the_truth_at_its_nominal_rate():
    rng = np.random.default_rng(11)
    truth = 2.0
    sims = [simulated(rng, 1, truth) for _ in range(REPLICATIONS)]
    x, y = (np.stack([stats.run_scores(r, "all")[a] for r in sims]) for a in (0, 1))
    strata = sims[0].demo_set()
    covered = {}
    for resample in ("sets", "sessions"):
        hits = 0
        # Fifty replications at a time: each resample's run indices serve all of them
        # (the draws do not depend on the data, so each replication's interval is as
        # it would be alone, only with shared draws).
        for part in range(0, REPLICATIONS, 50):
            xs, ys = x[part:part + 50], y[part:part + 50]

            def ratio(idx, xs=xs, ys=ys):
                return xs[:, idx].mean(axis=-1) / ys[:, idx].mean(axis=-1)

            low, high = stats.bootstrap_interval(ratio, strata, resample, resamples=499)
            hits += int(((low <= truth) & (truth <= high)).sum())
        covered[resample] = hits / REPLICATIONS
    se = np.sqrt(0.95 * 0.05 / REPLICATIONS)
    # The default (two-stage: sets, then sessions) within three standard errors of 95 %.
    assert covered["sets"] >= 0.95 - 3 * se, covered
    # Holding the sets fixed ignores how much the result depends on them.
    assert covered["sessions"] < 0.85, covered
    # And stats.ratio, the function every report calls, resamples the sets by default.
    assert stats.ratio(sims[0], "haql") == stats.ratio(sims[0], "haql", resample="sets")
    assert stats.ratio(sims[0], "haql") != stats.ratio(sims[0], "haql", resample="sessions")


def test_per_episode_tests_hold_the_false_discovery_rate_under_a_null_with_a_set_effect():
    rng = np.random.default_rng(5)
    any_rejection = {"sets": 0, "sessions": 0}
    for _ in range(REPLICATIONS):
        results = simulated(rng, 30, 1.0)  # the null: the same mean at every episode
        for unit in any_rejection:
            c = stats.significant_counts(results, unit=unit)["haql"]
            any_rejection[unit] += bool(c.better_fdr or c.worse_fdr)
    se = np.sqrt(0.05 * 0.95 / REPLICATIONS)
    rate = {k: v / REPLICATIONS for k, v in any_rejection.items()}
    # On set means (the default with many sets): at most 5 %, within simulation error.
    assert rate["sets"] <= 0.05 + 2.5 * se, rate
    # Over the 200 sessions as if independent, far more.
    assert rate["sessions"] > 0.15, rate


def test_set_level_tests_pair_the_set_means_and_say_so():
    results = simulated(np.random.default_rng(2), 12, 1.5)
    steps = results.field("steps").reshape(2, SETS, SESSIONS, 12).mean(axis=2)
    tests = stats.episode_tests(results)["haql"]
    assert (tests.unit, tests.n) == ("sets", SETS)
    from scipy import stats as sp

    want = sp.ttest_rel(steps[0], steps[1], axis=0)
    assert np.allclose(tests.t, want.statistic) and np.allclose(tests.p, want.pvalue)
    assert stats.critical_line(results)[1] == SETS - 1
    by_session = stats.episode_tests(results, unit="sessions")["haql"]
    assert (by_session.unit, by_session.n) == ("sessions", SETS * SESSIONS)
    # One set: session-level, and the words say the interval is conditional on it.
    one = Results(Experiment(algorithms=("haql", "hfdaql"), episodes=12, sessions=SESSIONS),
                  results.records[:, :SESSIONS], results.done[:, :SESSIONS], {},
                  results.sets[:1])  # fmt: skip
    assert stats.episode_tests(one)["haql"].unit == "sessions"
    assert stats.conditional(one) and not stats.conditional(results)
    assert "conditional on this one demonstration set" in stats.resampling_note(one)
    assert "two-stage" in stats.resampling_note(results)


def test_the_two_stage_bootstrap_is_seeded_and_draws_whole_sets():
    """Sets that differ but whose sessions agree: the sets' spread is in the interval;
    the same call gives the same interval bit for bit."""
    v = np.repeat([100.0, 200.0, 400.0, 800.0], 5)
    strata = np.repeat(np.arange(4), 5)
    a, b = stats.interval(v, strata, "mean"), stats.interval(v, strata, "mean")
    assert a == b and a.low < 300 and a.high > 450
    assert stats.interval(v, strata, "mean", "sessions").low == pytest.approx(375.0)
