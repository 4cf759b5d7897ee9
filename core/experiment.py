"""The paper's experiment (SPEC §7): algorithms × sessions × episodes.

Sessions differ by seed only. In one session every algorithm meets the same
sequence of start poses (one generator, seeded by the session) and the same
exploration stream; the heuristic of HfDAQL comes from the same demonstrations
in every session. Sessions run in threads: the compiled loop releases the GIL.
"""

from __future__ import annotations

import os
import threading
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, replace

import numpy as np

from hfdlab.sim.lab import Lab
from hfdlab.sim.rng import SplitMix64, derive_seed, seed_state

from . import heuristics
from .demonstrations import Demonstration, teacher_demonstrations
from .learning import STEPS, run_episodes, run_episodes_reference
from .limits import first_path_poses
from .params import RECORD_FIELDS, Experiment, Params

# Streams of random numbers, each seeded from (seed, session, stream).
STREAM_STARTS, STREAM_EXPLORE, STREAM_TEACHER = 1, 2, 3
# Episodes per compiled call: progress and cancellation are checked between calls.
# Fewer when episodes may be long, so that a stop takes effect within about a
# second (2.5 million actions at over 10 million a second).
CHUNK = 25
CHUNK_ACTIONS = 2_500_000
# Poses a first episode's path has room for at first: all of the paper's (at most
# 100,001). A longer episode is run again with room for all of it (see `job`).
FIRST_PATH_ROWS = 2**17


@dataclass
class Results:
    """What a run produced. records[a, s, e] holds RECORD_FIELDS of episode e of
    session s of algorithm a; paths[(a, s)] the poses (x, y, k) of its first episode
    (of a very long one, its first ``limits.first_path_poses`` poses), for exactly the
    (algorithm, session) pairs whose first episode ran."""

    experiment: Experiment
    records: np.ndarray  # (algorithms, sessions, episodes, 5) float64
    done: np.ndarray  # (algorithms, sessions) int: episodes completed
    paths: dict[tuple[int, int], np.ndarray]
    demonstrations: list[Demonstration]
    heuristic: np.ndarray | None  # HfDAQL's H, if HfDAQL ran
    coverage: float | None

    @property
    def complete(self) -> bool:
        return bool((self.done == self.experiment.episodes).all())

    def field(self, name: str) -> np.ndarray:
        """(algorithms, sessions, episodes) of one record field."""
        return self.records[..., RECORD_FIELDS.index(name)]


def finished_part(results: Results, live: bool = False) -> tuple[Results | None, str]:
    """The part of `results` that statistics may use, and a note when it is not all:
    all of a finished run; of a stopped one (or, `live`, of one under way), the
    sessions that every algorithm finished, else the episodes that every session
    reached, else nothing. (Episodes that never ran hold zeros, which no mean should
    count.)"""
    if results.complete:
        return results, ""
    exp, done = results.experiment, results.done
    ran = (f"{'so far' if live else 'stopped after'} {int(done.sum()):,} of "
           f"{done.size * exp.episodes:,} episodes")  # fmt: skip
    whole = np.flatnonzero((done == exp.episodes).all(axis=0))
    if len(whole):
        renumber = {int(s): n for n, s in enumerate(whole)}
        paths = {(a, renumber[s]): p for (a, s), p in results.paths.items() if s in renumber}
        part = replace(results, experiment=replace(exp, sessions=len(whole)),
                       records=results.records[:, whole], done=done[:, whole], paths=paths)
        return part, f"{ran}: the {len(whole)} sessions that finished"
    reached = int(done.min())
    if reached:
        part = replace(results, experiment=replace(exp, episodes=reached),
                       records=results.records[:, :, :reached], done=np.minimum(done, reached))
        return part, f"{ran}: the first {reached} episodes, which every session ran"
    if live:
        return None, f"{ran}: the figures come when a session has run every algorithm"
    return None, f"{ran}: no session finished an episode yet"


def heuristic_for(lab: Lab, algorithm: str, params: Params,
                  demonstrations: Sequence[Demonstration]) -> np.ndarray:  # fmt: skip
    """H of an algorithm: 0 for Q-learning, ad hoc for HAQL, spread demonstrations for HfDAQL."""
    if algorithm == "q":
        return heuristics.zero(lab)
    if algorithm == "haql":
        return heuristics.ad_hoc(lab, params.adhoc)
    pairs = [p for d in demonstrations for p in d.pairs()]
    return heuristics.spread(lab, pairs, params.eta, params.tau, params.radius)


def default_demonstrations(lab: Lab, exp: Experiment) -> list[Demonstration]:
    """The demonstrations HfDAQL learns from when none are given: the scripted
    teacher's `exp.demos`, from the teacher's stream of `exp.seed`."""
    return teacher_demonstrations(lab, exp.demos, derive_seed(exp.seed, STREAM_TEACHER))


class _PhysicsStepper:
    """The physics engine behind the plain-Python loop's engine interface."""

    def __init__(self, lab: Lab):
        from hfdlab.sim.physics import PhysicsEngine
        from hfdlab.sim.reference import ReferenceEngine

        self.lab = lab
        self.physics = PhysicsEngine(lab)
        self.random_start = ReferenceEngine(lab).random_start  # the same draws as the others

    def step(self, x: float, y: float, k: int, action: int):
        self.physics.reset(x, y, k)
        return tuple(self.physics.step(action))


def _interpreted_engine(lab: Lab, name: str):
    if name == "physics":
        return _PhysicsStepper(lab)
    from hfdlab.sim.reference import ReferenceEngine

    return ReferenceEngine(lab)


def demonstration_set(lab: Lab, exp: Experiment, index: int = 0) -> list[Demonstration]:
    """The `index`-th set of `exp.demos` scripted demonstrations of the teacher stream:
    set 0 is the one `hfdlab train` uses, the others come from further seeds."""
    seed = derive_seed(exp.seed, STREAM_TEACHER)
    if index:
        seed = derive_seed(exp.seed, STREAM_TEACHER, index)
    return teacher_demonstrations(lab, exp.demos, seed)


Progress = Callable[[str, int, int], None]  # (algorithm, session, episodes done)
# (algorithm index, session, first episode, records of the chunk): called as each chunk
# of episodes ends, from the thread that ran it, with a read-only view of its records.
OnChunk = Callable[[int, int, int, np.ndarray], None]


def run_experiment(
    lab: Lab,
    exp: Experiment,
    demonstrations: Sequence[Demonstration] | None = None,
    progress: Progress | None = None,
    cancel: threading.Event | None = None,
    workers: int | None = None,
    on_chunk: OnChunk | None = None,
    sessions: Sequence[int] | None = None,
) -> Results:
    """Run every (algorithm, session) of `exp`; a set `cancel` stops between chunks
    of episodes and the results say how far each got. `on_chunk` is handed each chunk
    of records as it is finished, so that a caller can show or store them at once.
    `sessions` runs only those (the others stay at 0 episodes done): a session's
    records do not depend on which others ran."""
    exp.check()
    if demonstrations is None:
        demonstrations = default_demonstrations(lab, exp) if "hfdaql" in exp.algorithms else []
    demonstrations = list(demonstrations)
    hs = {a: heuristic_for(lab, a, exp.params, demonstrations) for a in exp.algorithms}
    n_alg = len(exp.algorithms)
    records = np.zeros((n_alg, exp.sessions, exp.episodes, len(RECORD_FIELDS)))
    done = np.zeros((n_alg, exp.sessions), dtype=np.int64)
    paths: dict[tuple[int, int], np.ndarray] = {}
    cancel = cancel or threading.Event()

    path_rows = first_path_poses(n_alg, exp.sessions, exp.params.max_steps)

    def hand_out(a: int, session: int, first: int, n: int) -> None:
        if on_chunk is not None:
            view = records[a, session, first:first + n]
            view.flags.writeable = False
            on_chunk(a, session, first, view)

    def job(a: int, session: int) -> None:
        name = exp.algorithms[a]
        p = exp.params
        q = np.zeros((lab.n_states, 3))
        start_seed = derive_seed(exp.seed, session, STREAM_STARTS)
        explore_seed = derive_seed(exp.seed, session, STREAM_EXPLORE)
        if exp.engine == "fast":
            run, world, generator = run_episodes, lab.world, seed_state
        else:
            run, world = run_episodes_reference, _interpreted_engine(lab, exp.engine)
            generator = SplitMix64
        starts, explore = generator(start_seed), generator(explore_seed)
        path_len = np.zeros(1, dtype=np.int64)
        if cancel.is_set():
            return
        # The first episode alone, recording its path into a buffer of modest size; if
        # the episode outgrew it, once more from the same start (Q at zero, the same
        # seeds: learning is deterministic, so the records are the same bit for bit)
        # into one just large enough. Memory grows with the episode, not with max_steps.
        rows = min(path_rows, FIRST_PATH_ROWS)
        while True:
            path = np.zeros((rows, 3))
            run(world, q, hs[name], p.xi, p.alpha, p.gamma, p.epsilon, p.max_steps, 1,
                starts, explore, records[a, session, 0:1], path, path_len)  # fmt: skip
            needed = min(int(records[a, session, 0, STEPS]) + 1, path_rows)
            if needed <= rows:
                break
            q[:] = 0.0
            starts, explore, rows = generator(start_seed), generator(explore_seed), needed
        paths[(a, session)] = path if path_len[0] == rows else path[: path_len[0]].copy()
        done[a, session] = 1
        hand_out(a, session, 0, 1)
        if progress is not None:
            progress(name, session, 1)
        no_path = np.zeros((0, 3))
        chunk = max(1, min(CHUNK, CHUNK_ACTIONS // p.max_steps))
        for first in range(1, exp.episodes, chunk):
            if cancel.is_set():
                break
            n = min(chunk, exp.episodes - first)
            run(world, q, hs[name], p.xi, p.alpha, p.gamma, p.epsilon, p.max_steps, n,
                starts, explore, records[a, session, first:first + n], no_path,
                path_len)  # fmt: skip
            done[a, session] = first + n
            hand_out(a, session, first, n)
            if progress is not None:
                progress(name, session, first + n)

    chosen = range(exp.sessions) if sessions is None else sorted(set(sessions))
    if chosen and not 0 <= chosen[0] <= chosen[-1] < exp.sessions:
        raise ValueError(f"sessions {list(chosen)} outside 0 … {exp.sessions - 1}")
    jobs = [(a, s) for s in chosen for a in range(n_alg)]
    pool = ThreadPoolExecutor(max_workers=workers or os.cpu_count() or 1)
    try:
        for future in [pool.submit(job, a, s) for a, s in jobs]:
            future.result()
    except BaseException:
        # Ctrl-C, or a job that failed: the other jobs stop at their next chunk and the
        # error goes on at once, without waiting for them.
        cancel.set()
        pool.shutdown(wait=False, cancel_futures=True)
        raise
    pool.shutdown()
    h = hs.get("hfdaql")
    coverage = heuristics.coverage(lab, h) if h is not None else None
    return Results(exp, records, done, paths, demonstrations, h, coverage)
