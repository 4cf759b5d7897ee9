"""Demonstration sets, the open choices, and the greedy evaluation apart from training."""

import numpy as np
import pytest

from hfdlab.core import heuristics
from hfdlab.core.demo_sets import (
    NoSetError,
    default_set,
    make_set,
    stream_coverages,
    teacher_set,
    teacher_sets,
)
from hfdlab.core.demonstrations import (
    goal_distances,
    teacher_demonstration,
    teacher_demonstration_reference,
)
from hfdlab.core.experiment import Experiment, run_experiment
from hfdlab.core.learning import run_greedy, run_greedy_reference
from hfdlab.core.params import RECORD_FIELDS, Params
from hfdlab.core.policy import rebuild_q
from hfdlab.core.results import EVAL_COLUMNS, to_csv
from hfdlab.sim.reference import ReferenceEngine
from hfdlab.sim.rng import SplitMix64, derive_seed, seed_state
from hfdlab.sim.robot import Action

SHORT = Params(max_steps=20_000)


def same(a, b) -> bool:
    return (np.array_equal(a.states, b.states) and np.array_equal(a.actions, b.actions)
            and np.array_equal(a.poses, b.poses))  # fmt: skip


def test_the_compiled_teacher_is_the_plain_python_teacher(lab):
    dist = goal_distances(lab)
    for n in range(40):
        seed = derive_seed(11, n)
        assert same(teacher_demonstration(lab, seed, dist),
                    teacher_demonstration_reference(lab, seed, dist))  # fmt: skip


@pytest.mark.parametrize("rule", ["same_action", "turn_back"])
@pytest.mark.parametrize("blocked", [False, True])
@pytest.mark.parametrize("tau", [0.5, 0.7])
def test_the_compiled_spreading_is_the_plain_numpy_one(lab, rule, blocked, tau):
    for m in range(3):
        pairs = [p for d in teacher_set(lab, 5, 5, m) for p in d.pairs()]
        fast = heuristics.spread(lab, pairs, 10.0, tau, 4, rule, blocked)
        assert np.array_equal(fast, heuristics.spread_reference(lab, pairs, 10.0, tau, 4, rule,
                                                                blocked))  # fmt: skip
        assert fast.max() == 10.0


def test_turn_back_gives_the_other_headings_the_turn_towards_the_demonstrated_one(lab):
    i, j, k = 10, 7, 3
    s = lab.state(i, j, k)
    h = heuristics.spread(lab, [(s, Action.FORWARD)], radius=2,
                          rule="turn_back").reshape(lab.ny, lab.nx, 16, 3)  # fmt: skip
    assert h[j, i, k, Action.FORWARD] == 10.0  # the demonstrated pair itself
    assert h[j, i, k + 2, Action.TURN_CW] == 2.5  # two bins counter-clockwise: turn back cw
    assert h[j, i, k - 1, Action.TURN_CCW] == 5.0
    assert h[j, i, k + 2, Action.FORWARD] == 0.0  # no longer the demonstrated action
    opposite = (k + 8) % 16
    assert h[j, i, opposite, Action.TURN_CW] == h[j, i, opposite, Action.TURN_CCW] > 0
    assert h[j, i + 1, k + 1, Action.TURN_CW] == 2.5  # a neighbour, one turn away
    same_action = heuristics.spread(lab, [(s, Action.FORWARD)], radius=2)
    assert (h > 0).sum() > 0 and heuristics.coverage(lab, h.reshape(-1, 3)) == \
        heuristics.coverage(lab, same_action)


def test_a_pair_in_a_cell_that_is_not_free_spreads_only_when_asked(lab):
    blocked = [(i, j) for j in range(lab.ny) for i in range(lab.nx) if not lab.free[j, i]
               and lab.free[max(j - 1, 0):j + 2, max(i - 1, 0):i + 2].any()]  # fmt: skip
    i, j = blocked[len(blocked) // 2]
    pair = [(lab.state(i, j, 0), 0)]
    alone = heuristics.spread(lab, pair).reshape(lab.ny, lab.nx, 16, 3)
    spread = heuristics.spread(lab, pair, blocked=True).reshape(lab.ny, lab.nx, 16, 3)
    assert alone[j, i, 0, 0] == spread[j, i, 0, 0] == 10.0
    assert alone.max(axis=(2, 3)).astype(bool).sum() == 1  # only its own cell
    reached = spread.max(axis=(2, 3)) > 0
    assert reached.sum() > 9 and (reached & ~lab.free).sum() == 1  # into free cells only


def test_coverage_rules(lab):
    demos = teacher_set(lab, 0, 5, 0)
    pairs = [p for d in demos for p in d.pairs()]
    h = heuristics.spread(lab, pairs)
    any_h = heuristics.coverage(lab, h, "any")
    strong = heuristics.coverage(lab, h, "strong")
    visited = heuristics.coverage(lab, h, "visited", pairs=pairs)
    assert 0 < visited < strong < any_h
    # ξH ≥ 1 with η = 10 and τ = 0.5: cells within 3 steps; ξ = 2 reaches one further.
    assert heuristics.coverage(lab, h, "strong", xi=2.0) > strong
    cells = {lab.decode(s)[:2] for s, _ in pairs}
    assert visited == sum(lab.free[j, i] for i, j in cells) / lab.free.sum()


def test_the_ad_hoc_readings(lab):
    for reading, bins in (("arc", [14, 15, 0]), ("points", [14, 0]), ("wide", [13, 14, 15, 0,
                                                                              1])):
        h = heuristics.ad_hoc(lab, 5.0, Params(adhoc_reading=reading).adhoc_headings)
        h = h.reshape(lab.ny, lab.nx, 16, 3)
        assert sorted(np.flatnonzero(h[5, 5, :, Action.FORWARD])) == sorted(bins)


def test_sets_of_one_size_are_independent_and_sizes_share_nothing(lab):
    a, b = teacher_set(lab, 0, 5, 0), teacher_set(lab, 0, 5, 1)
    assert not any(same(x, y) for x in a for y in b)
    three, four = teacher_set(lab, 0, 3, 0), teacher_set(lab, 0, 4, 0)
    assert not any(same(x, y) for x in three for y in four)  # not the first 3 of 4
    assert all(same(x, y) for x, y in zip(a, teacher_set(lab, 0, 5, 0), strict=True))


def test_the_default_set_is_the_first_of_the_stream_at_64_percent(lab):
    chosen = default_set(lab, Params(), 0)
    assert abs(chosen.coverage - 0.64) <= 0.02
    skipped = stream_coverages(lab, Params(), 0, 5, chosen.index)
    assert all(abs(c - 0.64) > 0.02 for c in skipped)  # every earlier set lies outside
    # hfdlab train --seed 0 (the experiment's default) learns from the same set.
    r = run_experiment(lab, Experiment(algorithms=("hfdaql",), episodes=1, sessions=1,
                                       params=SHORT))  # fmt: skip
    (used,) = r.sets
    assert used.index == chosen.index and np.array_equal(used.heuristic, chosen.heuristic)
    assert all(same(x, y) for x, y in zip(used.demonstrations, chosen.demonstrations,
                                          strict=True))  # fmt: skip


def test_several_sets_are_the_first_ones_at_the_target(lab):
    exp = Experiment(demo_sets=4)
    sets = teacher_sets(lab, exp)
    assert [s.index for s in sets] == sorted({s.index for s in sets})
    assert all(abs(s.coverage - 0.64) <= 0.02 for s in sets)
    anything = teacher_sets(lab, Experiment(demo_sets=4, target_coverage=None))
    assert [s.index for s in anything] == [0, 1, 2, 3]
    with pytest.raises(NoSetError, match="of the first 2,000 teacher sets of 1"):
        teacher_sets(lab, Experiment(demos=1, target_coverage=0.99, coverage_tolerance=0.0))


def test_a_run_over_several_sets(lab):
    exp = Experiment(episodes=4, sessions=2, demo_sets=2, params=SHORT)
    r = run_experiment(lab, exp)
    assert r.records.shape[:3] == (3, 4, 4) and list(r.demo_set()) == [0, 0, 1, 1]
    one = run_experiment(lab, Experiment(episodes=4, sessions=2, params=SHORT))
    # The first set's sessions are those of a run with one set; the second's are new.
    assert np.array_equal(r.records[:, :2], one.records)
    assert not np.array_equal(r.records[:, 2:], r.records[:, :2])
    assert sorted(r.paths) == [(a, s) for a in range(3) for s in range(2)]
    assert r.sets[0].index != r.sets[1].index
    rows = to_csv(r).splitlines()[1:]
    assert {row.split(",")[1] for row in rows} == {"1", "2"}
    assert {row.split(",")[2] for row in rows} == {"1", "2"}
    with pytest.raises(ValueError, match="one set"):
        run_experiment(lab, exp, demonstrations=r.sets[0].demonstrations)


def test_q0_starts_every_q_there(lab):
    exp = Experiment(algorithms=("q",), episodes=5, sessions=1, params=Params(max_steps=20_000,
                                                                             q0=-10.0))
    r = run_experiment(lab, exp)
    zero = run_experiment(lab, Experiment(**{**exp.__dict__, "params": SHORT}))
    assert not np.array_equal(r.records, zero.records)
    learned = rebuild_q(lab, r, 0, 0)
    assert learned.reproduced and learned.q.min() < -1.0


def test_greedy_evaluation_learns_nothing_and_changes_nothing(lab):
    exp = Experiment(episodes=6, sessions=2, params=SHORT, eval_every=3, eval_episodes=4,
                     eval_max_steps=300)  # fmt: skip
    r = run_experiment(lab, exp)
    plain = run_experiment(lab, Experiment(episodes=6, sessions=2, params=SHORT))
    assert np.array_equal(r.records, plain.records)  # training is untouched
    assert exp.checkpoints == (3, 6) and r.evaluation.shape == (3, 2, 2, 4, 5)
    steps = r.evaluation[..., RECORD_FIELDS.index("steps")]
    truncated = r.evaluation[..., RECORD_FIELDS.index("truncated")]
    assert (steps <= 300).all() and ((steps == 300) == (truncated == 1)).all()
    assert (truncated == 0).any()  # some greedy robot reached the goal
    lines = to_csv(r, evaluation=True).splitlines()
    assert lines[0] == ",".join(EVAL_COLUMNS) and len(lines) == 1 + 3 * 2 * 2 * 4


def test_the_greedy_loop_is_the_same_compiled_and_in_python(lab):
    q = np.random.default_rng(0).normal(size=(lab.n_states, 3))
    h = heuristics.ad_hoc(lab)
    outs = []
    for fast in (True, False):
        records = np.zeros((4, 5))
        if fast:
            run_greedy(lab.world, q, h, 1.0, 200, 4, seed_state(3), seed_state(4), records)
        else:
            run_greedy_reference(ReferenceEngine(lab), q, h, 1.0, 200, 4, SplitMix64(3),
                                 SplitMix64(4), records)  # fmt: skip
        outs.append(records)
    assert np.array_equal(outs[0][:, [0, 1, 2, 4]], outs[1][:, [0, 1, 2, 4]])
    np.testing.assert_allclose(outs[0][:, 3], outs[1][:, 3], rtol=1e-9)


def test_a_set_made_from_given_demonstrations(lab):
    demos = teacher_set(lab, 2, 3, 0)
    made = make_set(lab, Params(spread_rule="turn_back"), demos, None, "the lab's")
    assert made.index is None and "the lab's: 3 demonstrations" in made.describe()
    pairs = [p for d in demos for p in d.pairs()]
    assert np.array_equal(made.heuristic, heuristics.spread(lab, pairs, rule="turn_back"))
