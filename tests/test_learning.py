"""Learning: the three algorithms, the heuristics, the teacher and the experiment."""

import numpy as np
import pytest

from hfdlab.core import heuristics, stats
from hfdlab.core.demonstrations import goal_distances, teacher_demonstrations
from hfdlab.core.experiment import Experiment, run_experiment
from hfdlab.core.learning import run_episodes, run_episodes_reference
from hfdlab.core.params import RECORD_FIELDS, Params
from hfdlab.core.results import COLUMNS, to_csv
from hfdlab.sim.reference import ReferenceEngine
from hfdlab.sim.rng import SplitMix64, seed_state
from hfdlab.sim.robot import Action

from .conftest import ROOM, make_lab

SMALL = Experiment(episodes=8, sessions=3, demos=3, seed=4, params=Params(max_steps=20_000))


def test_hfdaql_with_eta_zero_is_exactly_q_learning(lab):
    exp = Experiment(algorithms=("q", "hfdaql"), episodes=10, sessions=2,
                     params=Params(eta=0.0, max_steps=20_000))  # fmt: skip
    r = run_experiment(lab, exp)
    assert np.array_equal(r.records[0], r.records[1])
    assert r.coverage == 0.0


def test_the_heuristic_never_enters_the_q_update(lab):
    """With ε = 1 the choice ignores Q + ξH, so whatever H is, Q must come out the same."""
    p = Params(epsilon=1.0)
    tables = []
    for h in (heuristics.zero(lab), np.random.default_rng(0).uniform(0, 50, (lab.n_states, 3))):
        q = np.zeros((lab.n_states, 3))
        records = np.zeros((3, len(RECORD_FIELDS)))
        run_episodes(lab.world, q, h, 1.0, p.alpha, p.gamma, p.epsilon, 5_000, 3,
                     seed_state(1), seed_state(2), records, np.zeros((0, 3)),
                     np.zeros(1, dtype=np.int64))  # fmt: skip
        tables.append(q)
    assert np.array_equal(tables[0], tables[1])
    assert np.abs(tables[0]).sum() > 0


def test_heuristics_change_what_haql_does(lab):
    r = run_experiment(lab, Experiment(algorithms=("q", "haql"), episodes=5, sessions=2,
                                       params=Params(max_steps=20_000)))  # fmt: skip
    assert not np.array_equal(r.records[0], r.records[1])


def test_ad_hoc_heuristic_is_forward_towards_east_and_south_east(lab):
    h = heuristics.ad_hoc(lab).reshape(lab.ny, lab.nx, 16, 3)
    assert (h[:, :, [14, 15, 0], Action.FORWARD] == 5.0).all()
    h[:, :, [14, 15, 0], Action.FORWARD] = 0.0
    assert not h.any()


def test_spreading_follows_tau_to_the_n_plus_d(lab):
    i, j, k = 10, 7, 3
    assert lab.free[j - 1 : j + 2, i - 1 : i + 5].all()
    s = lab.state(i, j, k)
    h = heuristics.spread(lab, [(s, Action.FORWARD)], eta=10.0, tau=0.5, radius=3)
    h4 = h.reshape(lab.ny, lab.nx, 16, 3)
    assert h4[j, i, k, Action.FORWARD] == 10.0
    assert h4[j, i, k + 1, Action.FORWARD] == 5.0  # one turn away
    assert h4[j, i, k - 2, Action.FORWARD] == 2.5
    assert h4[j, i, (k + 8) % 16, Action.FORWARD] == 10.0 * 0.5**8
    assert h4[j, i + 1, k, Action.FORWARD] == 5.0  # a neighbour cell
    assert h4[j + 1, i + 1, k + 1, Action.FORWARD] == 2.5  # diagonal neighbour, one turn
    assert h4[j, i + 3, k, Action.FORWARD] == 10.0 * 0.5**3
    assert h4[j, i + 4, :, :].max() == 0.0  # beyond the radius
    assert h4[:, :, :, Action.TURN_CW].max() == 0.0  # other actions get nothing
    # A pair keeps the largest value it ever received.
    both = heuristics.spread(lab, [(s, Action.FORWARD), (lab.state(i + 1, j, k), 0)],
                             eta=10.0, tau=0.5, radius=3)  # fmt: skip
    assert both.reshape(h4.shape)[j, i + 1, k, 0] == 10.0
    assert both.reshape(h4.shape)[j, i, k, 0] == 10.0


def test_no_heuristic_leaks_through_a_wall():
    # A thin wall down the middle of a room with a gap far to the north.
    room = ROOM.replace("height = 4.0", "height = 6.0") + (
        '[[obstacle]]\nkind = "wall"\nx = [2.4, 2.6]\ny = [0.0, 4.5]\n'
    )
    lab = make_lab(room)
    west = (6, 6)  # x = 1.625, 0.78 m from the wall's west face
    east = (13, 6)  # x = 3.375, 0.78 m east of it: 7 cells apart in a straight line
    assert lab.free[west[1], west[0]] and lab.free[east[1], east[0]]
    h = heuristics.spread(lab, [(lab.state(*west, 0), 0)], radius=8)
    covered = heuristics.covered_cells(lab, h)
    assert covered[west[1], west[0]]
    assert not covered[east[1], east[0]]
    assert not covered[:, 10:].any()  # nothing east of the wall within 8 steps around it


def test_coverage_is_the_share_of_free_cells_covered(lab):
    assert heuristics.coverage(lab, heuristics.zero(lab)) == 0.0
    assert heuristics.coverage(lab, heuristics.ad_hoc(lab)) == 1.0
    assert lab.free[6:9, 9:12].all()
    h = heuristics.spread(lab, [(lab.state(10, 7, 0), 0)], radius=1)
    assert heuristics.coverage(lab, h) == pytest.approx(9 / lab.free.sum())


def test_default_radius_covers_about_the_papers_64_percent(lab):
    from hfdlab.core.demo_sets import stream_coverages

    covs = stream_coverages(lab, Params(), 0, 5, 40)  # the teacher stream, none skipped
    assert 0.55 < np.mean(covs) < 0.75


def test_the_teacher_reaches_the_goal_from_every_start(lab):
    dist = goal_distances(lab)
    assert np.isfinite(dist[lab.reachable]).all()
    demos = teacher_demonstrations(lab, 60, seed=9)
    for d in demos:
        assert d.reached_goal
        i, j = lab.cell_of(*d.poses[-1, :2])
        assert lab.goal[j, i]
        assert len(d.states) == len(d.actions) == len(d.poses) - 1
        # each recorded state is the state of the pose before the action
        first = d.poses[0]
        assert d.states[0] == lab.state(*lab.cell_of(first[0], first[1]), int(first[2]))
    assert teacher_demonstrations(lab, 3, seed=9)[2].pairs() == demos[2].pairs()


def test_experiments_are_deterministic_and_seeded(lab):
    a = run_experiment(lab, SMALL)
    b = run_experiment(lab, SMALL, workers=1)
    c = run_experiment(lab, Experiment(**{**SMALL.__dict__, "seed": 5}))
    assert np.array_equal(a.records, b.records)
    assert all(np.array_equal(a.paths[k], b.paths[k]) for k in a.paths)
    assert not np.array_equal(a.records, c.records)


def test_all_algorithms_of_a_session_meet_the_same_starts(lab):
    r = run_experiment(lab, SMALL)
    for s in range(SMALL.sessions):
        firsts = {tuple(r.paths[(a, s)][0]) for a in range(3)}
        assert len(firsts) == 1
    assert len({tuple(r.paths[(0, s)][0]) for s in range(SMALL.sessions)}) == SMALL.sessions


def test_compiled_and_reference_loops_agree_exactly(lab):
    p = Params()
    h = heuristics.ad_hoc(lab)
    outs = []
    for fast in (True, False):
        q = np.zeros((lab.n_states, 3))
        records = np.zeros((3, len(RECORD_FIELDS)))
        path = np.zeros((400, 3))
        path_len = np.zeros(1, dtype=np.int64)
        if fast:
            run_episodes(lab.world, q, h, p.xi, p.alpha, p.gamma, p.epsilon, 400, 3,
                         seed_state(7), seed_state(8), records, path, path_len)  # fmt: skip
        else:
            run_episodes_reference(ReferenceEngine(lab), q, h, p.xi, p.alpha, p.gamma,
                                   p.epsilon, 400, 3, SplitMix64(7), SplitMix64(8), records,
                                   path, path_len)  # fmt: skip
        outs.append((q, records, path[: path_len[0]]))
    (q1, r1, p1), (q2, r2, p2) = outs
    # Discrete outcomes agree exactly; robot seconds come from two ways of
    # computing the same distances.
    exact = [RECORD_FIELDS.index(f) for f in ("steps", "return", "backoffs", "truncated")]
    assert np.array_equal(r1[:, exact], r2[:, exact])
    np.testing.assert_allclose(r1[:, 3], r2[:, 3], rtol=1e-9)
    assert np.array_equal(q1, q2)
    np.testing.assert_allclose(p1, p2, atol=1e-9)
    assert r1[:, 0].sum() > 300  # it did run


def test_training_on_the_physics_engine_gives_the_fast_engines_results(lab):
    exp = Experiment(algorithms=("q", "hfdaql"), episodes=2, sessions=1, demos=2,
                     params=Params(max_steps=250))  # fmt: skip
    fast = run_experiment(lab, exp)
    physics = run_experiment(lab, Experiment(**{**exp.__dict__, "engine": "physics"}))
    exact = [RECORD_FIELDS.index(f) for f in ("steps", "return", "backoffs", "truncated")]
    assert np.array_equal(fast.records[..., exact], physics.records[..., exact])
    np.testing.assert_allclose(fast.records[..., 3], physics.records[..., 3], rtol=1e-9)


def test_truncated_episodes_are_reported():
    lab = make_lab(ROOM)
    r = run_experiment(lab, Experiment(algorithms=("q",), episodes=3, sessions=1,
                                       params=Params(max_steps=3)))  # fmt: skip
    assert (r.field("steps") <= 3).all()
    assert r.field("truncated").sum() >= 1
    assert "true" in to_csv(r)


def test_csv_is_tidy(lab):
    r = run_experiment(lab, SMALL)
    lines = to_csv(r).splitlines()
    assert lines[0] == ",".join(COLUMNS)
    assert len(lines) == 1 + 3 * SMALL.sessions * SMALL.episodes
    algorithm, demo_set, session, episode, steps, ret, backoffs, seconds, truncated = (
        lines[1].split(","))  # fmt: skip
    assert (algorithm, demo_set, session, episode) == ("q", "1", "1", "1")
    assert int(steps) == r.field("steps")[0, 0, 0]
    assert float(seconds) == r.field("robot_seconds")[0, 0, 0]
    assert truncated in ("true", "false")
    assert {line.split(",")[0] for line in lines[1:]} == {"q", "haql", "hfdaql"}


def test_cancel_stops_between_chunks(lab):
    import threading

    cancel = threading.Event()
    cancel.set()
    r = run_experiment(lab, SMALL, cancel=cancel)
    assert not r.complete and r.done.sum() == 0


def test_hfdaql_needs_fewer_steps_than_q_learning_early(lab):
    """The paper's qualitative result, on 10 sessions × 10 episodes."""
    r = run_experiment(lab, Experiment(algorithms=("q", "hfdaql"), episodes=10, sessions=10,
                                       seed=1))  # fmt: skip
    steps = r.field("steps")
    assert steps[1].mean() < 0.5 * steps[0].mean()
    (test,) = stats.early_tests(r)
    assert test.t > 0 and test.significant


@pytest.mark.parametrize("bad", [
    {"episodes": 0}, {"sessions": -1}, {"algorithms": ("q", "sarsa")}, {"engine": "warp"},
    {"params": Params(alpha=0.0)}, {"params": Params(gamma=1.0)}, {"params": Params(tau=2.0)},
    {"params": Params(eta=float("nan"))}, {"params": Params(max_steps=0)},
    {"episodes": 1_000_000, "sessions": 1_000},  # 112 GiB of records
])  # fmt: skip
def test_out_of_range_settings_are_refused(bad):
    with pytest.raises(ValueError):
        Experiment(**bad).check()


def test_the_demonstration_study_varies_count_and_set_independently(lab):
    from hfdlab.core.demo_sets import teacher_set
    from hfdlab.core.study import demonstration_study

    study = demonstration_study(lab, range(1, 4), sets=4, sessions=2, episodes=3)
    assert [(r.demos, r.demo_set, r.session) for r in study.rows] == [
        (n, m, s) for n in (1, 2, 3) for m in range(4) for s in (0, 1)]  # fmt: skip
    # Sets of 2 are not the first 2 of a set of 3: no demonstration is shared.
    two, three = teacher_set(lab, 0, 2, 0), teacher_set(lab, 0, 3, 0)
    assert not any(np.array_equal(a.states, b.states) for a in two for b in three)
    # The sessions of a set share its coverage; each set has sessions of its own.
    for n in (1, 2, 3):
        rows = [r for r in study.rows if r.demos == n and r.demo_set == 0]
        assert len({r.coverage for r in rows}) == 1 and 0 < rows[0].coverage < 1
    assert len({r.early_steps for r in study.rows}) > len(study.rows) // 2
    quality, quantity = study.partials()
    assert -1 <= quality <= 1 and -1 <= quantity <= 1
    verdict = study.verdict(resamples=199)
    assert verdict.outcome in ("quality", "quantity", "undecided")
    assert verdict.quality.low <= verdict.quality.estimate <= verdict.quality.high
    assert "partial Spearman" in verdict.words
    assert [n for n, _, _ in study.by_count()] == [1, 2, 3]


def test_first_episode_paths_replay_to_the_same_end(lab):
    """A path holds every pose of the first episode, start to goal; its actions, read
    back from the headings, drive the fast engine through exactly those poses."""
    from hfdlab.core.learning import path_actions
    from hfdlab.sim import engine

    r = run_experiment(lab, SMALL)
    for a in range(3):
        path = r.paths[(a, 0)]
        assert len(path) == r.field("steps")[a, 0, 0] + 1
        x, y, k = path[0]
        for n, action in enumerate(path_actions(path)):
            x, y, k, *_ = engine.step(lab.world, x, y, int(k), action)
            assert (x, y, k) == tuple(path[n + 1])
        i, j = lab.cell_of(x, y)
        assert lab.goal[j, i]
