"""Where H decides: the states where the heuristic changes the greedy choice of eq. (4),
argmax Q(s,a) + ξH(s,a), from what Q alone would choose, argmax Q(s,a).

Early in HfDAQL's training Q is still 0 almost everywhere (all three actions tie) and H
picks the action wherever the demonstrations reached; as Q learns, it takes over. The
share of states where H decides, at episodes 1, 10, 100 and 500, is the picture of why
HfDAQL is fast early. Q at an episode is learnt again with the experiment's seeds (the
learning is deterministic, see :mod:`.policy`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from hfdlab.sim.lab import Lab
from hfdlab.sim.rng import derive_seed, seed_state
from hfdlab.sim.vocabulary import HEADINGS, N_ACTIONS

from .experiment import STREAM_EXPLORE, STREAM_STARTS, Results, heuristic_for
from .learning import run_episodes
from .params import RECORD_FIELDS

CHECKPOINTS = (1, 10, 100, 500)


def _top(values: np.ndarray) -> np.ndarray:
    """(states, 3) bool: the actions where `values` is largest (every tie)."""
    return values == values.max(axis=1, keepdims=True)


def decides(q: np.ndarray, h: np.ndarray, xi: float) -> np.ndarray:
    """(states,) bool: argmax Q + ξH is not argmax Q (as sets of tied actions), computed
    as the learning loop computes Q + ξH."""
    return (_top(q + xi * h) != _top(q)).any(axis=1)


def per_cell(lab: Lab, mask: np.ndarray) -> np.ndarray:
    """(ny, nx) how many of the 16 headings of each free cell the mask holds; -1 in
    cells the robot cannot be in."""
    counts = mask.reshape(lab.ny, lab.nx, HEADINGS).sum(axis=2)
    return np.where(lab.free, counts, -1)


@dataclass(frozen=True)
class Snapshot:
    """Where H decides after `episode` episodes of one (algorithm, session)."""

    episode: int
    mask: np.ndarray  # (states,) bool
    actions: np.ndarray  # (states,) int8: argmax Q + ξH where H decides (first of ties), -1
    share: float  # of the free states (free cells × 16 headings)
    reproduced: bool  # the re-run's records equal the experiment's


def checkpoints(done: int, wanted: Sequence[int] = CHECKPOINTS) -> tuple[int, ...]:
    """The wanted episodes that a run of `done` episodes reached, and its last one."""
    picked = [e for e in wanted if e <= done]
    if done >= 1 and done not in picked:
        picked.append(done)
    return tuple(picked)


def where_h_decides(lab: Lab, results: Results, algorithm: int, session: int,
                    episodes: Sequence[int] | None = None) -> list[Snapshot]:  # fmt: skip
    """Learn session `session` of `algorithm` again as run_experiment did, stopping at
    each of `episodes` (default: :func:`checkpoints` of what it ran) to see where H
    decides. The Q between stops is carried on: one run, not one per stop."""
    exp = results.experiment
    name, p = exp.algorithms[algorithm], exp.params
    if name == "hfdaql" and results.heuristic is not None:
        h = results.heuristic
    else:
        h = heuristic_for(lab, name, p, results.demonstrations)
    done = int(results.done[algorithm, session])
    stops = sorted(set(episodes)) if episodes is not None else list(checkpoints(done))
    if any(not 1 <= e <= done for e in stops):
        raise ValueError(f"episodes must lie in 1…{done}: {stops}")
    q = np.zeros((lab.n_states, N_ACTIONS))
    starts = seed_state(derive_seed(exp.seed, session, STREAM_STARTS))
    explore = seed_state(derive_seed(exp.seed, session, STREAM_EXPLORE))
    no_path, path_len = np.zeros((0, 3)), np.zeros(1, dtype=np.int64)
    free_states = np.repeat(lab.free.ravel(), HEADINGS)
    snaps, at = [], 0
    for stop in stops:
        records = np.zeros((stop - at, len(RECORD_FIELDS)))
        run_episodes(lab.world, q, h, p.xi, p.alpha, p.gamma, p.epsilon, p.max_steps,
                     stop - at, starts, explore, records, no_path, path_len)  # fmt: skip
        same = bool(np.array_equal(records, results.records[algorithm, session, at:stop]))
        mask = decides(q, h, p.xi) & free_states
        actions = np.where(mask, (q + p.xi * h).argmax(axis=1), -1).astype(np.int8)
        snaps.append(Snapshot(stop, mask, actions, float(mask.sum()) / float(free_states.sum()),
                              same and (not snaps or snaps[-1].reproduced)))  # fmt: skip
        at = stop
    return snaps
