"""H explained: where each of its values came from, and where it decides the action."""

import numpy as np
import pytest

from hfdlab.core import heuristics
from hfdlab.core.demonstrations import teacher_demonstrations
from hfdlab.core.experiment import Experiment, run_experiment
from hfdlab.core.influence import checkpoints, decides, per_cell, where_h_decides
from hfdlab.core.inspector import Inspector
from hfdlab.core.params import Params


@pytest.mark.parametrize("tau, radius", [(0.5, 4), (0.37, 2), (0.0, 3), (1.0, 1)])
def test_every_source_gives_the_value_spread_holds(lab, tau, radius):
    demos = teacher_demonstrations(lab, 4, 21)
    h = heuristics.spread(lab, [p for d in demos for p in d.pairs()], 10.0, tau, radius)
    h = h.reshape(lab.ny, lab.nx, 16, 3)
    taught = {lab.decode(s)[:2] for d in demos for s in d.states.tolist()}
    # Every taught cell, the cells beside them, and some that H never reaches.
    cells = sorted(taught | {(i + 1, j) for i, j in taught} | {(0, 0), (20, 14), (39, 28)})
    distances = {}
    for ti, tj in taught:
        distances[ti, tj] = lab.free_distances([(ti, tj)], radius)
        distances[ti, tj][tj, ti] = 0
    for i, j in cells:
        sources = heuristics.provenance(lab, [d.pairs() for d in demos], i, j, 10.0, tau,
                                        radius)  # fmt: skip
        for k in range(16):
            for a in range(3):
                src = sources[k][a]
                assert (0.0 if src is None else src.value) == h[j, i, k, a], (i, j, k, a)
                if src is None:
                    continue
                # The source is a real demonstrated pair, n turns and d cells away.
                s, taught_a = demos[src.demonstration - 1].pairs()[src.step - 1]
                ti, tj, tk = lab.decode(s)
                assert taught_a == a
                assert src.n == min((k - tk) % 16, (tk - k) % 16)
                assert src.d == distances[ti, tj][j, i]


def test_a_source_reads_as_the_formula_of_the_paper(lab):
    src = heuristics.Source(1.25, 3, 17, 1, 2, 10.0, 0.5)
    assert src.formula() == ("10·0.5^(1+2) = 1.25 from demonstration 3, step 17: "
                             "n = 1 turn, d = 2 cells")  # fmt: skip


def test_the_first_demonstration_to_give_a_value_keeps_it(lab):
    i, j = 10, 7
    pair = (lab.state(i, j, 3), 0)
    sources = heuristics.provenance(lab, [[pair], [pair]], i, j)
    assert sources[3][0].demonstration == 1 and sources[3][0].value == 10.0


def test_h_decides_where_q_alone_ties_and_h_does_not(lab):
    q = np.zeros((lab.n_states, 3))
    h = np.zeros((lab.n_states, 3))
    h[5, 0] = 1.0  # Q ties, H picks FORWARD: H decides
    q[6] = (-1.0, 0.0, 0.0)
    h[6, 0] = 2.0  # Q alone ties the turns, H lifts FORWARD above them
    q[7] = (0.0, -1.0, -1.0)
    h[7, 0] = 2.0  # Q and H agree
    h[8] = (3.0, 3.0, 3.0)  # H the same for all: it changes nothing
    assert np.flatnonzero(decides(q, h, 1.0)).tolist() == [5, 6]
    assert not decides(q, h, 0.0).any()  # ξ = 0 switches H off


def test_where_h_decides_shrinks_as_q_learns_and_never_for_q_learning(lab):
    exp = Experiment(episodes=60, sessions=1, seed=2, params=Params(max_steps=20_000))
    results = run_experiment(lab, exp)
    assert checkpoints(60) == (1, 10, 60) and checkpoints(500) == (1, 10, 100, 500)
    q, _, hfd = (where_h_decides(lab, results, a, 0) for a in range(3))
    assert [s.episode for s in hfd] == [1, 10, 60]
    assert all(s.reproduced for s in hfd + q)
    assert not any(s.mask.any() for s in q)
    assert hfd[0].share > 0.3 and hfd[-1].share < hfd[0].share
    cells = per_cell(lab, hfd[0].mask)
    assert cells[~lab.free].tolist() == [-1] * int((~lab.free).sum())
    assert cells.max() <= 16 and cells[lab.free].sum() == hfd[0].mask.sum()


def test_the_inspector_says_h_decided_exactly_where_decides_says_so(lab):
    exp = Experiment(seed=6, params=Params(max_steps=20_000))
    ins = Inspector.for_session(lab, exp, "hfdaql", 1, teacher_demonstrations(lab, 5, 6))
    met = 0
    for _ in range(300):
        x, y, k = ins.begin()
        s = lab.state(*lab.cell_of(x, y), k)
        before = ins.q[s : s + 1].copy()
        r = ins.step()
        assert r.state.index == s
        if not r.explored:
            assert r.h_decided == decides(before, ins.h[s : s + 1], exp.params.xi)[0]
            met += r.h_decided
    assert met > 0
