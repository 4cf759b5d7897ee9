"""The one-step inspector is the real learning, and `hfdlab explain` prints it so that
eq. (1) redoes by hand."""

import re

import numpy as np
import pytest

from hfdlab.core.demonstrations import teacher_demonstrations
from hfdlab.core.experiment import STREAM_EXPLORE, STREAM_STARTS, default_demonstrations
from hfdlab.core.inspector import Inspector
from hfdlab.core.learning import run_episodes
from hfdlab.core.params import RECORD_FIELDS, Experiment, Params
from hfdlab.sim.rng import derive_seed, seed_state
from hfdlab.tui.cli import main

EXP = Experiment(seed=3, params=Params(max_steps=20_000))


def _compiled(lab, h, exp, session, episodes):
    """What run_episodes learns in `episodes` episodes of session `session` (1-based)."""
    p = exp.params
    q = np.zeros((lab.n_states, 3))
    records = np.zeros((episodes, len(RECORD_FIELDS)))
    run_episodes(lab.world, q, h, p.xi, p.alpha, p.gamma, p.epsilon, p.max_steps, episodes,
                 seed_state(derive_seed(exp.seed, session - 1, STREAM_STARTS)),
                 seed_state(derive_seed(exp.seed, session - 1, STREAM_EXPLORE)),
                 records, np.zeros((0, 3)), np.zeros(1, dtype=np.int64))  # fmt: skip
    return q, records


@pytest.mark.parametrize("algorithm", ["q", "haql", "hfdaql"])
def test_an_inspected_episode_leaves_exactly_the_q_of_run_episodes(lab, algorithm):
    demos = teacher_demonstrations(lab, 3, 5)
    ins = Inspector.for_session(lab, EXP, algorithm, 2, demos)
    while True:  # episode 1, one inspected action at a time
        record = ins.step()
        if not ins.under_way:
            break
    q1, rec1 = _compiled(lab, ins.h, EXP, 2, 1)
    assert np.array_equal(ins.q, q1), "Q differs after the inspected episode"
    assert np.array_equal(ins.finished[0].row(), rec1[0])
    assert record.terminal and record.reward == 1000.0
    # Then a few steps, the rest of that episode, and two whole ones compiled.
    for _ in range(5):
        ins.step()
    ins.finish_episode()
    ins.run_episodes(2)
    q4, rec4 = _compiled(lab, ins.h, EXP, 2, 4)
    assert np.array_equal(ins.q, q4)
    assert np.array_equal(np.array([e.row() for e in ins.finished]), rec4)
    assert ins.episode == 4 and not ins.under_way


def test_each_record_holds_the_numbers_the_loop_used(lab):
    ins = Inspector.for_session(lab, EXP, "hfdaql", 1, default_demonstrations(lab, EXP))
    p = EXP.params
    seen = {"explored": 0, "tie": 0, "h decided": 0}
    for _ in range(400):
        before = ins.q.copy()
        r = ins.step()
        s, a = r.state.index, r.action
        assert r.state.index == lab.state(r.state.i, r.state.j, r.state.k)
        assert r.q == tuple(before[s]) and r.h == tuple(ins.h[s])
        assert r.values == tuple(before[s, b] + p.xi * ins.h[s, b] for b in range(3))
        assert r.explored == (r.draw < p.epsilon)
        if not r.explored:
            assert a in r.greedy and r.values[a] == max(r.values)
        assert r.old == before[s, a] and r.new == ins.q[s, a]
        assert r.max_next == (0.0 if r.terminal else max(before[r.next_state.index]))
        changed = np.argwhere(ins.q != before)
        assert changed.tolist() in ([], [[s, a]])  # the update touches Q(s,a) alone
        assert r.reward in (-1.0, -50.0, 1000.0) and r.backed_off == (r.reward == -50.0)
        seen["explored"] += r.explored
        seen["tie"] += r.tie_broken
        seen["h decided"] += r.h_decided
    assert all(seen.values()), seen  # every kind of choice met in 400 steps


def _explain(capsys, *argv):
    code = main(["explain", *argv])
    out, err = capsys.readouterr()
    assert code == 0, err
    return out


UPDATE = re.compile(r"Q\(s,(\w+)\) ← (\S+) \+ (\S+)·\[(\S+) \+ (\S+)·(\S+) − (\S+)\] = (\S+)$")


def _number(text: str) -> float:
    return float(text.strip("()").replace("−", "-"))


def _updates(out: str):
    """(state index, action, old, α, r, γ, max next, old again, new) of each printed step."""
    found = []
    state = None
    for line in out.splitlines():
        if line.startswith("s  = "):
            state = int(re.search(r"= (\d+)   \(x", line).group(1))
        m = UPDATE.search(line)
        if m:
            found.append((state, m.group(1), *map(_number, m.groups()[1:])))
    return found


def test_explain_prints_30_steps_whose_updates_redo_by_hand(capsys):
    out = _explain(capsys, "--algorithm", "hfdaql", "--steps", "30", "--seed", "0")
    steps = _updates(out)
    assert len(steps) == 30
    assert len(re.findall(r"^── episode \d+, step \d+", out, re.M)) == 30
    last: dict[tuple[int, str], float] = {}
    for s, action, old, alpha, r, gamma, future, old2, new in steps:
        assert (alpha, gamma) == (0.2, 0.9) and old == old2
        assert abs(old + alpha * (r + gamma * future - old) - new) <= 1e-4  # 4 decimals
        assert old == last.get((s, action), 0.0)  # OLD is what the last update left
        last[(s, action)] = new


def test_explain_exact_redoes_every_update_bit_for_bit(capsys):
    out = _explain(capsys, "--algorithm", "q", "--steps", "120", "--seed", "2", "--exact",
                   "--episode", "3", "--alpha", "0.3")  # fmt: skip
    steps = _updates(out)
    assert len(steps) == 120
    assert any(new != round(new, 4) for *_, new in steps)  # the digits are really there
    for _, _, old, alpha, r, gamma, future, _, new in steps:
        assert old + alpha * (r + gamma * future - old) == new


@pytest.mark.parametrize("argv, words", [
    (["--algorithm", "sarsa"], "invalid choice: 'sarsa'"),
    (["--steps", "0"], "--steps: 0 is not between 1 and"),
    (["--session", "0"], "--session: 0 is not between 1 and"),
    (["--episode", "-3"], "--episode: -3 is not between 1 and"),
    (["--alpha", "2"], "alpha = 2.0 is outside"),
    (["--steps", "many"], "'many' is not a whole number"),
    (["--seed", "9" * 3000], "is not between 0 and 2**63 - 1"),
    (["--map", "/no/such/map.toml"], "/no/such/map.toml: no such map file"),
])  # fmt: skip
def test_explain_mistakes_are_one_line_and_exit_2(capsys, argv, words):
    code = main(["explain", *argv])
    out, err = capsys.readouterr()
    assert code == 2 and words in err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err


def test_explain_counts_in_words_that_agree_with_the_number(capsys):
    out = _explain(capsys, "--algorithm", "q", "--steps", "1")
    assert ", 1 action\n" in out.splitlines(keepends=True)[0] and "1 actions" not in out
    out = _explain(capsys, "--algorithm", "q", "--steps", "2")
    assert "2 actions" in out.splitlines()[0]
