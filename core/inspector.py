"""The one-step inspector: the learning loop of :mod:`.learning`, one action at a time,
with every number of the choice (eq. (2)/(4)) and of the update (eq. (1)) kept.

This is the real learning, not a re-enactment: :class:`Inspector` draws from the same
two SplitMix64 streams as ``run_episodes`` (their plain-Python twins), in the same
order, and runs the same compiled ``engine.step``, so after an inspected episode its
Q table equals, bit for bit, the one ``run_episodes`` produces from the same seeds
(the tests say so). Whole episodes that nobody wants to see run in the compiled loop
itself, on the same streams.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from hfdlab.sim import engine
from hfdlab.sim.lab import Lab
from hfdlab.sim.rng import SplitMix64, derive_seed, seed_state
from hfdlab.sim.vocabulary import HEADINGS, N_ACTIONS

from .demonstrations import Demonstration
from .experiment import STREAM_EXPLORE, STREAM_STARTS, heuristic_for
from .learning import run_episodes
from .params import RECORD_FIELDS, Experiment, Params


@dataclass(frozen=True)
class State:
    """A discrete state: cell (i, j), heading bin k, and its index (j·nx + i)·16 + k."""

    i: int
    j: int
    k: int
    nx: int

    @property
    def index(self) -> int:
        return (self.j * self.nx + self.i) * HEADINGS + self.k


@dataclass(frozen=True)
class StepRecord:
    """Everything that happened in one action of the learning loop."""

    episode: int  # 1-based
    step: int  # 1-based, within the episode
    state: State
    pose: tuple[float, float, int]  # x, y, k before the action
    # The choice, eq. (2)/(4).
    draw: float  # q: the uniform draw set against ε
    epsilon: float
    explored: bool  # q < ε: a uniformly random action
    xi: float
    uses_h: bool  # the algorithm has a heuristic: eq. (4); without one, eq. (2)
    q: tuple[float, float, float]  # Q(s, a) before the update
    h: tuple[float, float, float]  # H(s, a)
    values: tuple[float, float, float]  # Q(s, a) + ξ·H(s, a), as the loop computes it
    greedy: tuple[int, ...]  # the actions where Q + ξH is largest
    q_best: tuple[int, ...]  # the actions where Q alone is largest
    action_draw: float | None  # u of the random action, or of the tie-break; None if unused
    action: int
    # The outcome.
    reward: float
    backed_off: bool
    terminal: bool
    seconds: float
    next_state: State
    next_pose: tuple[float, float, int]
    # The update, eq. (1): new = old + α·[r + γ·max_next − old]; H is not in it.
    alpha: float
    gamma: float
    q_next: tuple[float, float, float]  # Q(s′, ·) before the update
    max_next: float  # max Q(s′, ·), 0 when s′ is terminal
    old: float
    new: float

    @property
    def xh(self) -> tuple[float, float, float]:
        """ξ·H(s, a) of the three actions."""
        return tuple(self.xi * v for v in self.h)  # type: ignore[return-value]

    @property
    def h_decided(self) -> bool:
        """A greedy choice that Q alone would have made differently."""
        return not self.explored and set(self.greedy) != set(self.q_best)

    @property
    def tie_broken(self) -> bool:
        return not self.explored and len(self.greedy) > 1


@dataclass(frozen=True)
class EpisodeRecord:
    """One finished episode, as a row of the experiment's records (RECORD_FIELDS)."""

    episode: int  # 1-based
    steps: int
    total: float  # the return
    backoffs: int
    seconds: float
    truncated: bool

    def row(self) -> np.ndarray:
        return np.array([self.steps, self.total, self.backoffs, self.seconds,
                         1.0 if self.truncated else 0.0])  # fmt: skip


def _argmax_set(values: Sequence[float]) -> tuple[int, ...]:
    best = max(values)
    return tuple(a for a in range(N_ACTIONS) if values[a] == best)


class Inspector:
    """One (algorithm, session) of an experiment, learnt one action at a time.

    `q` is the live Q table; `episode` counts the finished episodes."""

    def __init__(self, lab: Lab, h: np.ndarray, params: Params, start_seed: int,
                 explore_seed: int):  # fmt: skip
        self.lab = lab
        self.h = h
        self.params = params
        self.q = np.full((lab.n_states, N_ACTIONS), params.q0)
        self.uses_h = bool(h.any())
        self._starts = SplitMix64(start_seed)
        self._explore = SplitMix64(explore_seed)
        self.episode = 0
        self.pose: tuple[float, float, int] | None = None  # None between episodes
        self.steps = 0
        self._total = 0.0
        self._backoffs = 0
        self._seconds = 0.0
        self.finished: list[EpisodeRecord] = []
        self.trail: list[tuple[float, float]] = []  # x, y of the episode under way (or last)
        self.last: StepRecord | None = None  # the latest step taken in Python
        # Every action taken one at a time (step, finish_episode), and how many of their
        # choices H decided: what a lesson counts, however many a key press took.
        self.taken = 0
        self.decided_by_h = 0
        # How many actions were taken from each state, by every way of learning here:
        # the inspector's visits overlay, counted, not guessed from Q.
        self.visits = np.zeros(lab.n_states, dtype=np.int64)
        self._path: np.ndarray | None = None  # run_episodes' poses, one episode at a time

    @classmethod
    def for_session(cls, lab: Lab, exp: Experiment, algorithm: str, session: int,
                    demonstrations: Sequence[Demonstration]) -> Inspector:  # fmt: skip
        """Session `session` (1-based) of `algorithm` in `exp`: the heuristic and the
        two random streams that ``run_experiment`` gives it."""
        h = heuristic_for(lab, algorithm, exp.params, demonstrations)
        return cls(lab, h, exp.params, derive_seed(exp.seed, session - 1, STREAM_STARTS),
                   derive_seed(exp.seed, session - 1, STREAM_EXPLORE))  # fmt: skip

    @property
    def under_way(self) -> bool:
        """An episode has begun and not ended."""
        return self.pose is not None

    # -- one action --------------------------------------------------------------

    def begin(self) -> tuple[float, float, int]:
        """The pose in the episode under way; between episodes, begin one (a random start)."""
        if self.pose is not None:
            return self.pose
        starts = self.lab.world.start_cells
        # engine.random_start's two draws: the cell, then the heading.
        c = int(starts[self._starts.below(len(starts))])
        k = self._starts.below(HEADINGS)
        self.pose = ((c % self.lab.nx + 0.5) * self.lab.cell,
                     (c // self.lab.nx + 0.5) * self.lab.cell, k)  # fmt: skip
        self.steps, self._total, self._backoffs, self._seconds = 0, 0.0, 0, 0.0
        self.trail = [self.pose[:2]]
        return self.pose

    def _choose(self, s: int) -> tuple:
        """eq. (4), drawing exactly as ``learning._choose`` does."""
        q = tuple(float(v) for v in self.q[s])
        h = tuple(float(v) for v in self.h[s])
        xi, eps = self.params.xi, self.params.epsilon
        values = tuple(q[a] + xi * h[a] for a in range(N_ACTIONS))
        greedy, q_best = _argmax_set(values), _argmax_set(q)
        draw = self._explore.uniform()
        explored = draw < eps
        u = None
        if explored:
            u = self._explore.uniform()
            action = int(u * N_ACTIONS)
        elif len(greedy) > 1:
            u = self._explore.uniform()
            action = greedy[int(u * len(greedy))]
        else:
            action = greedy[0]
        return q, h, values, greedy, q_best, draw, explored, u, action

    def _state(self, x: float, y: float, k: int) -> State:
        s = int(engine.state_index(self.lab.world, x, y, k))
        i, j, k = self.lab.decode(s)
        return State(i, j, k, self.lab.nx)

    def step(self) -> StepRecord:
        """Take one action (beginning an episode first if none is under way)."""
        x, y, k = self.begin()
        state = self._state(x, y, k)
        s = state.index
        q, h, values, greedy, q_best, draw, explored, u, a = self._choose(s)
        x2, y2, k2, r, backed, dt, terminal = engine.step(self.lab.world, x, y, k, a)
        x2, y2, k2, r, dt = float(x2), float(y2), int(k2), float(r), float(dt)
        backed, terminal = bool(backed), bool(terminal)
        nxt = self._state(x2, y2, k2)
        s2 = nxt.index
        q_next = tuple(float(v) for v in self.q[s2])
        # eq. (1), in the compiled loop's order of operations; H is not in it.
        future = 0.0 if terminal else max(q_next[0], max(q_next[1], q_next[2]))
        p = self.params
        old = float(self.q[s, a])
        new = old + p.alpha * (r + p.gamma * future - old)
        self.q[s, a] = new
        self.visits[s] += 1
        self.steps += 1
        self._total += r
        self._backoffs += backed
        self._seconds += dt
        record = StepRecord(
            self.episode + 1, self.steps, state, (x, y, k), draw, p.epsilon, explored, p.xi,
            self.uses_h, q, h, values, greedy, q_best, u, a, r, backed, terminal, dt, nxt,
            (x2, y2, k2), p.alpha, p.gamma, q_next, future, old, new,
        )  # fmt: skip
        self.pose = (x2, y2, k2)
        self.trail.append((x2, y2))
        self.last = record
        self.taken += 1
        self.decided_by_h += record.h_decided
        if terminal or self.steps >= p.max_steps:
            self._end(truncated=not terminal)
        return record

    @property
    def total(self) -> float:
        """The return of the episode under way so far."""
        return self._total

    def _end(self, truncated: bool) -> None:
        self.episode += 1
        self.finished.append(EpisodeRecord(self.episode, self.steps, self._total,
                                           self._backoffs, self._seconds, truncated))  # fmt: skip
        self.pose = None

    # -- many actions ------------------------------------------------------------

    def finish_episode(self, stop: Callable[[], bool] | None = None) -> EpisodeRecord | None:
        """The rest of the episode under way (or a whole new one), unrecorded. `stop` is
        asked every thousand actions; when it says so the episode stays under way, as
        far as it got, and None is returned."""
        n = self.episode
        while self.episode == n:
            self.step()
            if stop is not None and self.steps % 1000 == 0 and self.episode == n and stop():
                return None
        return self.finished[-1]

    def run_episodes(self, n: int, stop: Callable[[], bool] | None = None
                     ) -> list[EpisodeRecord]:  # fmt: skip
        """`n` whole episodes in the compiled loop, on the same streams; an episode
        under way is finished first (and counts as one of them). `stop` is asked after
        each episode; when it says so, the episodes run so far are returned."""
        done: list[EpisodeRecord] = []
        if n > 0 and self.under_way:
            done.append(self.finish_episode())
            n -= 1
        if n <= 0:
            return done
        p = self.params
        records = np.zeros((n, len(RECORD_FIELDS)))
        starts, explore = seed_state(self._starts.state), seed_state(self._explore.state)
        # One episode a call, so that run_episodes records every pose of each (it records
        # the first episode's only): the visits, on the same streams, the same Q.
        if self._path is None:
            self._path = np.zeros((p.max_steps + 1, 3))
        path_len = np.zeros(1, dtype=np.int64)
        nx, cell = self.lab.nx, self.lab.cell
        ran = 0
        for e in range(n):
            run_episodes(self.lab.world, self.q, self.h, p.xi, p.alpha, p.gamma, p.epsilon,
                         p.max_steps, 1, starts, explore, records[e:e + 1], self._path,
                         path_len)  # fmt: skip
            poses = self._path[: max(int(path_len[0]) - 1, 0)]
            i = np.clip((poses[:, 0] / cell).astype(np.int64), 0, nx - 1)
            j = np.clip((poses[:, 1] / cell).astype(np.int64), 0, self.lab.ny - 1)
            np.add.at(self.visits, (j * nx + i) * HEADINGS + poses[:, 2].astype(np.int64), 1)
            ran += 1
            if stop is not None and e < n - 1 and stop():
                break
        self._starts.state, self._explore.state = int(starts[0]), int(explore[0])
        self.trail = []
        new = []
        for steps, total, backoffs, seconds, truncated in records[:ran]:
            self.episode += 1
            new.append(EpisodeRecord(self.episode, int(steps), float(total), int(backoffs),
                                     float(seconds), bool(truncated)))  # fmt: skip
        self.finished.extend(new)
        return done + new
