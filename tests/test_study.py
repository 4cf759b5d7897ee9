"""What core/study.py adds for a class (issue 23): how far a small study is from an
interval, and the same rows however many threads compute them."""

from __future__ import annotations

import math

import numpy as np

from hfdlab.core.study import Study, StudyRow, demonstration_study


def _study(sets: int, seed: int = 1) -> Study:
    """`sets` sets of 1..10 demonstrations, coverage growing with the count but not in
    step, ten sessions each: early steps fall with coverage."""
    rng = np.random.default_rng(seed)
    rows = []
    for m in range(sets):
        n = int(rng.integers(1, 11))
        coverage = float(np.clip(0.08 * n + rng.normal(0, 0.15), 0.01, 1))
        rows += [StudyRow(n, m, s, coverage, 1000 - 600 * coverage + rng.normal(0, 100))
                 for s in range(10)]  # fmt: skip
    return Study(rows, 10, 10, 1)


def test_a_small_study_says_how_far_it_is_from_an_interval():
    small, big = _study(4), _study(60)
    # Four sets: a draw of one set four times comes once in 64, and has no correlation.
    assert small.undefined_share() >= 1 / 64 / 2
    verdict = small.verdict()
    assert math.isfinite(verdict.quality.estimate) and not math.isfinite(verdict.quality.low)
    assert big.undefined_share() == 0
    verdict = big.verdict()
    assert verdict.quality.low <= verdict.quality.estimate <= verdict.quality.high
    assert small.undefined_share() == small.undefined_share()  # seeded


def test_the_study_is_the_same_on_one_thread_as_on_many(lab):
    one = demonstration_study(lab, range(1, 3), sets=2, sessions=2, episodes=2, threads=1)
    many = demonstration_study(lab, range(1, 3), sets=2, sessions=2, episodes=2, threads=3)
    assert one.rows == many.rows
