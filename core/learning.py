"""The learning loop: Q-learning (the paper's Algorithm 1), HAQL and HfDAQL
(Algorithm 2's second half) are one loop that differs only in H.

`run_episodes` is compiled and runs the fast engine without leaving compiled
code; `run_episodes_reference` is the same loop in plain Python on the
reference engine. Both draw from the same generators in the same order, so
on the same inputs they give the same results bit for bit.
"""

from __future__ import annotations

from hfdlab.sim import engine
from hfdlab.sim.compiled import njit
from hfdlab.sim.engine import N_ACTIONS, hot_loop
from hfdlab.sim.rng import SplitMix64, below, uniform

# Columns of the per-episode record (RECORD_FIELDS).
STEPS, RETURN, BACKOFFS, SECONDS, TRUNCATED = range(5)


@njit(cache=True, nogil=True, inline="always")
def _choose(q, h, xi, s, epsilon, rng):
    """eq. (4): a random action with probability ε, else argmax Q(s,a) + ξH(s,a),
    ties broken uniformly at random. (With H = 0 this is eq. (2).)"""
    if uniform(rng) < epsilon:
        return below(rng, N_ACTIONS)
    best = q[s, 0] + xi * h[s, 0]
    ties = 1
    choice = 0
    for a in range(1, N_ACTIONS):
        v = q[s, a] + xi * h[s, a]
        if v > best:
            best = v
            ties = 1
            choice = a
        elif v == best:
            ties += 1
    if ties > 1:
        pick = below(rng, ties)
        for a in range(N_ACTIONS):
            if q[s, a] + xi * h[s, a] == best:
                if pick == 0:
                    return a
                pick -= 1
    return choice


@hot_loop
def run_episodes(
    world, q, h, xi, alpha, gamma, epsilon, max_steps, n_episodes,
    start_rng, explore_rng, records, path, path_len,
):  # fmt: skip
    """Run `n_episodes` episodes, learning into `q` (in place).

    records[e] gets (steps, return, back-offs, robot seconds, truncated) of
    episode e; path[t] the pose (x, y, k) before action t of the first episode and
    one row more for where it ended, for as many rows as `path` holds, and
    path_len[0] how many it used. (A turn changes k by one and a forward keeps it,
    so the actions can be read back from the poses.)"""
    for e in range(n_episodes):
        x, y, k = engine.random_start(world, start_rng)
        s = engine.state_index(world, x, y, k)
        steps = 0
        total = 0.0
        backoffs = 0
        seconds = 0.0
        terminal = False
        while not terminal and steps < max_steps:
            if e == 0 and steps < path.shape[0]:
                path[steps, 0] = x
                path[steps, 1] = y
                path[steps, 2] = k
                path_len[0] = steps + 1
            a = _choose(q, h, xi, s, epsilon, explore_rng)
            x, y, k, r, backed, dt, terminal = engine.step(world, x, y, k, a)
            s2 = engine.state_index(world, x, y, k)
            # eq. (1): the heuristic never enters the update.
            future = 0.0
            if not terminal:
                future = max(q[s2, 0], max(q[s2, 1], q[s2, 2]))
            q[s, a] += alpha * (r + gamma * future - q[s, a])
            s = s2
            steps += 1
            total += r
            backoffs += backed
            seconds += dt
        if e == 0 and steps < path.shape[0]:
            path[steps, 0] = x
            path[steps, 1] = y
            path[steps, 2] = k
            path_len[0] = steps + 1
        records[e, STEPS] = steps
        records[e, RETURN] = total
        records[e, BACKOFFS] = backoffs
        records[e, SECONDS] = seconds
        records[e, TRUNCATED] = 0.0 if terminal else 1.0
    return n_episodes


@hot_loop
def run_greedy(world, q, h, xi, max_steps, n_episodes, start_rng, tie_rng, records):
    """Evaluate the policy apart from training: `n_episodes` episodes of eq. (4) with
    ε = 0 (argmax Q + ξH, ties broken uniformly at random by `tie_rng`), from starts
    drawn from `start_rng`, each cut after `max_steps` actions. Nothing is learned: Q
    is only read. records[e] as run_episodes fills it."""
    for e in range(n_episodes):
        x, y, k = engine.random_start(world, start_rng)
        s = engine.state_index(world, x, y, k)
        steps = 0
        total = 0.0
        backoffs = 0
        seconds = 0.0
        terminal = False
        while not terminal and steps < max_steps:
            a = _choose(q, h, xi, s, 0.0, tie_rng)
            x, y, k, r, backed, dt, terminal = engine.step(world, x, y, k, a)
            s = engine.state_index(world, x, y, k)
            steps += 1
            total += r
            backoffs += backed
            seconds += dt
        records[e, STEPS] = steps
        records[e, RETURN] = total
        records[e, BACKOFFS] = backoffs
        records[e, SECONDS] = seconds
        records[e, TRUNCATED] = 0.0 if terminal else 1.0
    return n_episodes


def run_greedy_reference(ref, q, h, xi, max_steps, n_episodes, start_rng: SplitMix64,
                         tie_rng: SplitMix64, records):  # fmt: skip
    """:func:`run_greedy` in plain Python on a :class:`ReferenceEngine`."""
    lab = ref.lab
    for e in range(n_episodes):
        x, y, k = ref.random_start(start_rng)
        s = lab.state(*lab.cell_of(x, y), k)
        steps, total, backoffs, seconds, terminal = 0, 0.0, 0, 0.0, False
        while not terminal and steps < max_steps:
            a = _choose_reference(q, h, xi, s, 0.0, tie_rng)
            x, y, k, r, backed, dt, terminal = ref.step(x, y, k, a)
            s = lab.state(*lab.cell_of(x, y), k)
            steps += 1
            total += r
            backoffs += backed
            seconds += dt
        records[e] = steps, total, backoffs, seconds, 0.0 if terminal else 1.0
    return n_episodes


def path_actions(path) -> list[int]:
    """The actions of a recorded path, read back from its poses' headings."""
    turns = {1: 2, engine.HEADINGS - 1: 1}  # +1 bin: TURN_CCW, -1 bin: TURN_CW
    ks = [int(k) for k in path[:, 2]]
    return [turns.get((b - a) % engine.HEADINGS, 0) for a, b in zip(ks, ks[1:], strict=False)]


def _choose_reference(q, h, xi, s, epsilon, rng: SplitMix64) -> int:
    if rng.uniform() < epsilon:
        return rng.below(N_ACTIONS)
    values = [q[s, a] + xi * h[s, a] for a in range(N_ACTIONS)]
    best = max(values)
    ties = [a for a in range(N_ACTIONS) if values[a] == best]
    return ties[rng.below(len(ties))] if len(ties) > 1 else ties[0]


def run_episodes_reference(
    ref, q, h, xi, alpha, gamma, epsilon, max_steps, n_episodes,
    start_rng: SplitMix64, explore_rng: SplitMix64, records, path, path_len,
):  # fmt: skip
    """:func:`run_episodes` in plain Python on a :class:`ReferenceEngine`."""
    lab = ref.lab
    for e in range(n_episodes):
        x, y, k = ref.random_start(start_rng)
        s = lab.state(*lab.cell_of(x, y), k)
        steps, total, backoffs, seconds, terminal = 0, 0.0, 0, 0.0, False
        while not terminal and steps < max_steps:
            if e == 0 and steps < path.shape[0]:
                path[steps] = x, y, k
                path_len[0] = steps + 1
            a = _choose_reference(q, h, xi, s, epsilon, explore_rng)
            x, y, k, r, backed, dt, terminal = ref.step(x, y, k, a)
            s2 = lab.state(*lab.cell_of(x, y), k)
            future = 0.0 if terminal else max(q[s2, 0], q[s2, 1], q[s2, 2])
            q[s, a] += alpha * (r + gamma * future - q[s, a])  # eq. (1)
            s = s2
            steps += 1
            total += r
            backoffs += backed
            seconds += dt
        if e == 0 and steps < path.shape[0]:
            path[steps] = x, y, k
            path_len[0] = steps + 1
        records[e] = steps, total, backoffs, seconds, 0.0 if terminal else 1.0
    return n_episodes
