"""What a trained robot does: its Q table, its greedy policy and one greedy episode.

`run_experiment` keeps no Q table, so :func:`rebuild_q` learns one session again
with the same seeds, parameters and heuristic: the learning loop is deterministic,
so this is the Q the experiment ended with, and the re-run's per-episode records
must equal the experiment's bit for bit (the app checks and says so).

The greedy robot follows eq. (4) with ε = 0: argmax Q(s, a) + ξH(s, a), ties broken
uniformly at random by a seeded stream, on the physics engine.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from hfdlab.core.experiment import STREAM_EXPLORE, STREAM_STARTS, Results, heuristic_for
from hfdlab.core.learning import run_episodes
from hfdlab.core.params import RECORD_FIELDS
from hfdlab.sim.rng import SplitMix64, derive_seed, seed_state
from hfdlab.sim.vocabulary import HEADINGS, N_ACTIONS

if TYPE_CHECKING:
    from hfdlab.sim.lab import Lab
    from hfdlab.sim.physics import Frame, PhysicsEngine

GREEDY_CAP = 400  # actions: a greedy episode is cut here
# A greedy robot does not learn on the way, so where Q has not settled (turn left,
# turn right, ...) it loops for ever: the episode stops at a state's LOOP_VISITS-th visit.
LOOP_VISITS = 4


@dataclass(frozen=True)
class Learned:
    """The Q table of one (algorithm, session) of an experiment and the H it used."""

    algorithm: int  # index into the experiment's algorithms
    session: int
    episodes: int  # how many episodes it learned from
    q: np.ndarray  # (states, 3)
    h: np.ndarray  # (states, 3)
    xi: float
    reproduced: bool  # the re-run's records equal the experiment's


def rebuild_q(lab: Lab, results: Results, algorithm: int, session: int) -> Learned:
    """Learn run `session` of `algorithm` again, as run_experiment did (its seeds,
    parameters, heuristic and number of episodes), and return the Q it ends with."""
    exp = results.experiment
    name, p = exp.algorithms[algorithm], exp.params
    demo_set = results.sets[session // exp.sessions]
    if name == "hfdaql" and demo_set.heuristic is not None:
        h = demo_set.heuristic
    else:
        h = heuristic_for(lab, name, p, demo_set.demonstrations)
    n = int(results.done[algorithm, session])
    q = np.full((lab.n_states, N_ACTIONS), p.q0)
    records = np.zeros((n, len(RECORD_FIELDS)))
    starts = seed_state(derive_seed(exp.seed, session, STREAM_STARTS))
    explore = seed_state(derive_seed(exp.seed, session, STREAM_EXPLORE))
    no_path, path_len = np.zeros((0, 3)), np.zeros(1, dtype=np.int64)
    run_episodes(lab.world, q, h, p.xi, p.alpha, p.gamma, p.epsilon, p.max_steps, n,
                 starts, explore, records, no_path, path_len)  # fmt: skip
    same = bool(np.array_equal(records, results.records[algorithm, session, :n]))
    return Learned(algorithm, session, n, q, h, p.xi, same)


def greedy_action(learned: Learned, s: int, rng: SplitMix64) -> int:
    """eq. (4) with ε = 0: argmax Q(s, a) + ξH(s, a), ties broken uniformly at random."""
    values = learned.q[s] + learned.xi * learned.h[s]
    best = np.flatnonzero(values == values.max())
    return int(best[0] if len(best) == 1 else best[rng.below(len(best))])


def policy_at(lab: Lab, learned: Learned, k: int) -> np.ndarray:
    """(ny, nx) the greedy action in every cell at heading k: 0 FORWARD, 1 TURN_CW,
    2 TURN_CCW, -1 where the robot cannot be or all actions tie (nothing learned)."""
    values = (learned.q + learned.xi * learned.h).reshape(lab.ny, lab.nx, HEADINGS, N_ACTIONS)
    at_k = values[:, :, k, :]
    best = at_k.argmax(axis=2)
    ties = (at_k == at_k.max(axis=2, keepdims=True)).sum(axis=2) > 1
    return np.where(lab.free & ~ties, best, -1)


def value_at(lab: Lab, learned: Learned, k: int) -> np.ndarray:
    """(ny, nx) V = max_a Q(s, a) at heading k, NaN where the robot cannot be."""
    q = learned.q.reshape(lab.ny, lab.nx, HEADINGS, N_ACTIONS)
    return np.where(lab.free, q[:, :, k, :].max(axis=2), np.nan)


@dataclass(frozen=True)
class GreedyRun:
    """One greedy episode on the physics engine: the frames to animate (each with the
    robot seconds since the episode began) and the poses before every action and at
    the end, (n + 1, 3) x, y, k."""

    frames: list[tuple[float, Frame]]
    poses: np.ndarray
    reached_goal: bool
    looped: bool  # stopped because it came back to a state LOOP_VISITS times
    seconds: float
    backoffs: int

    @property
    def steps(self) -> int:
        return len(self.poses) - 1


def greedy_episode(lab: Lab, physics: PhysicsEngine, learned: Learned,
                   start: tuple[float, float, int], seed: int, frame_dt: float,
                   cap: int = GREEDY_CAP) -> GreedyRun:  # fmt: skip
    """Run the greedy policy from `start` until the goal, a loop or `cap` actions."""
    rng = SplitMix64(seed)
    x, y, k = start
    physics.reset(x, y, k)
    poses = [(float(x), float(y), float(k))]
    frames: list[tuple[float, Frame]] = []
    visits: dict[int, int] = {}
    clock, backoffs, terminal, looped = 0.0, 0, False, False
    while not terminal and len(poses) <= cap:
        s = lab.state(*lab.cell_of(x, y), k)
        visits[s] = visits.get(s, 0) + 1
        if visits[s] >= LOOP_VISITS:
            looped = True
            break
        for frame in physics.run(greedy_action(learned, s, rng), frame_dt):
            frames.append((clock + frame.seconds, frame))
        outcome = frames[-1][1].outcome
        clock += outcome.seconds
        x, y, k, terminal = outcome.x, outcome.y, int(outcome.k), bool(outcome.terminal)
        backoffs += bool(outcome.backed_off)
        poses.append((float(x), float(y), float(k)))
    return GreedyRun(frames, np.array(poses, dtype=np.float64), terminal, looped, clock, backoffs)


def random_start(lab: Lab, seed: int) -> tuple[float, float, int]:
    """A start pose as the experiment draws them: a random start cell and heading."""
    from hfdlab.sim import engine

    x, y, k = engine.random_start(lab.world, seed_state(seed))
    return float(x), float(y), int(k)


def reward_reach(gamma: float, goal: float = 1000.0, step: float = -1.0) -> int:
    """How many actions from the goal V can be > 0: an optimal path of n actions is
    worth −(1 − γⁿ⁻¹)/(1 − γ) + γⁿ⁻¹·goal, which falls to 0 near n = 44 for γ = 0.9.
    Farther away every V is ≤ 0 and differs little from its neighbours': there Q
    learns slowly, and a greedy robot often turns back and forth."""
    if not 0.0 < gamma < 1.0:
        return 1 if gamma <= 0.0 else 10**9  # γ = 0: only the last action sees the goal
    cost = -step / (1.0 - gamma)  # what endless −1s are worth
    return 1 + int(math.floor(math.log((goal + cost) / cost) / math.log(1.0 / gamma)))
