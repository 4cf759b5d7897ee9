"""`hfdlab reproduce`'s numbers: set-level intervals, both readings of Q₀, one time
conversion, the late episodes split by start cell, the greedy evaluation and the
default set's rank. One small report is computed once for the whole module."""

import math

import numpy as np
import pytest

from hfdlab.core.demo_sets import default_set_rank
from hfdlab.core.params import Experiment
from hfdlab.core.reproduce import (
    READINGS,
    VERDICTS,
    reproduce,
    start_cells,
)  # fmt: skip

EXP = Experiment(demo_sets=3, sessions=3, episodes=30)


@pytest.fixture(scope="module")
def report(lab):
    return reproduce(lab, EXP, choice_sets=1, study_sets=0, second_seed_sets=2)


def test_every_claim_has_a_verdict_under_both_readings_of_q0(report):
    assert report.claims
    for c in report.claims:
        assert tuple(c.readings) == READINGS, c.claim
        assert all(r.verdict in VERDICTS for r in c.readings.values())
        assert c.rule and c.how
        assert c.depends == (c.readings[0.0].verdict != c.readings[-10.0].verdict)
    # The coverage row is true by construction (the sets are selected at 64 ± 2 %);
    # beside it, what unselected teacher sets cover.
    cov = report.claim("5 suboptimal")
    assert {r.verdict for r in cov.readings.values()} == {"by construction"}
    natural = cov.readings[0.0].numbers["natural"]
    assert 0.3 < natural.estimate < 0.95 and natural.low < natural.estimate < natural.high


def test_every_ratio_has_a_set_level_interval(report):
    assert "two-stage" in report.resampling and "3 demonstration sets" in report.resampling
    for start in ("HfDAQL needs fewer steps to learn than Q", "HfDAQL needs fewer steps to "
                  "learn than HAQL"):  # fmt: skip
        for reading in report.claim(start).readings.values():
            r = reading.numbers["ratio"]
            assert math.isfinite(r.low) and r.low < r.estimate < r.high
    for numbers in report.claim("The difference is more").readings[0.0].numbers.values():
        for r in numbers.values():
            assert math.isfinite(r.low) and r.low <= r.estimate <= r.high
    for d in report.deficits.values():
        for r in (*d.ratio.values(), d.overall):
            assert math.isfinite(r.low) and r.low <= r.estimate <= r.high


def test_the_time_claims_are_judged_under_one_conversion(report):
    conv = report.conversion
    assert conv.seconds_per_action == pytest.approx(
        math.sqrt(conv.implied["q"] * conv.implied["haql"]))
    for a, paper in (("q", 3.5 * 3600), ("haql", 33 * 60), ("hfdaql", 5 * 60)):
        assert conv.implied[a] == pytest.approx(paper / conv.median_steps[a].estimate)
    for name in ("Q-learning took", "HAQL (ad hoc) took", "HfDAQL took"):
        for reading in report.claim(name).readings.values():
            minutes = reading.numbers["minutes"]
            steps = reading.numbers["median_steps"].estimate
            assert minutes == pytest.approx(steps * conv.seconds_per_action / 60)
    ratios = report.claim("Q-learning's first episode").readings[0.0].numbers
    assert ratios["q/haql"].estimate == pytest.approx(
        conv.median_steps["q"].estimate / conv.median_steps["haql"].estimate)


def test_figure_4_is_counted_in_sets_over_its_own_window(report):
    numbers = report.claim("In the first episodes").readings[0.0].numbers
    for counts in numbers.values():
        assert counts["sets"] == EXP.demo_sets
        assert 0 <= counts["fdr_sets"] <= counts["raw_sets"] <= counts["sets"]


def test_the_late_split_by_start_cell_adds_up(lab, report):
    """Covered and uncovered late episodes together are all late episodes."""
    for d in report.deficits.values():
        assert 0 < d.uncovered_share < 1 and d.reach == 44
        for a in ("q", "haql", "hfdaql"):
            whole = ((1 - d.uncovered_share) * d.steps[(a, True)]
                     + d.uncovered_share * d.steps[(a, False)])  # fmt: skip
            assert whole == pytest.approx(d.mean[a], rel=1e-9)
    starts = start_cells(lab, EXP)
    assert starts.shape == (EXP.runs, EXP.episodes)
    free = lab.free.reshape(-1)
    assert free[starts].all()


def test_the_replayed_starts_are_the_episodes_own(lab):
    """The start stream replayed gives the cell each recorded first episode began in."""
    from hfdlab.core.experiment import run_experiment

    exp = Experiment(sessions=3, episodes=2)
    results = run_experiment(lab, exp)
    starts = start_cells(lab, exp)
    for (_, g), path in results.paths.items():
        i, j = (int(v // lab.cell) for v in path[0, :2])
        assert starts[g, 0] == j * lab.nx + i


def test_greedy_evaluation_at_the_checkpoints_under_both_readings(report):
    assert report.checkpoints == (1, 10)
    for q0 in READINGS:
        rows = report.greedy[q0]
        assert {(r.checkpoint, r.algorithm) for r in rows} == {
            (c, a) for c in (1, 10) for a in EXP.algorithms}
        for r in rows:
            assert 0 <= r.success.estimate <= 1
            assert r.success.low <= r.success.estimate <= r.success.high


def test_the_default_sets_rank_and_the_second_seed(lab, report):
    assert 1 <= report.rank.early <= 3 and 1 <= report.rank.late <= 3
    assert report.second_experiment.seed == EXP.seed + 1
    assert len(report.second_seed) == 3
    # Only the default set, as `hfdlab train` draws it, gets the measured rank.
    from hfdlab.core.demo_sets import default_set

    default = Experiment()
    first = default_set(lab, default.params, default.seed)
    assert default_set_rank(lab, default, [first]) is not None
    assert default_set_rank(lab, Experiment(seed=3), [first]) is None


def test_the_markdown_has_every_part(report):
    from hfdlab.tui.commands.reproduce import to_markdown

    text = to_markdown(report)
    for part in ("verdict, Q₀ = 0", "verdict, Q₀ = −10", "How each verdict is decided",
                 "One time conversion", "by start cell", "Greedy evaluation",
                 "The default demonstration set", "second seed", "two-stage",
                 "episodes 1-10"):  # fmt: skip
        assert part in text, part
    assert "66 actions" not in text and "never fades" not in text
    assert np.isfinite(report.seconds)
