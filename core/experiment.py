"""The paper's experiment (SPEC §7): algorithms × demonstration sets × sessions × episodes.

Sessions differ by seed only. In one session every algorithm meets the same
sequence of start poses (one generator, seeded by the session) and the same
exploration stream; the heuristic of HfDAQL comes from the same demonstrations
in every session of a demonstration set. With several sets the protocol runs once
per set, each with sessions of its own: run g is session g % sessions of set
g // sessions, seeded by g, so that the first set's sessions are those of a run
with one set. Sessions run in threads: the compiled loop releases the GIL.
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
from .demo_sets import DemoSet, make_set, teacher_sets
from .demonstrations import Demonstration
from .learning import STEPS, run_episodes, run_episodes_reference, run_greedy, run_greedy_reference
from .limits import first_path_poses
from .params import RECORD_FIELDS, Experiment, Params

# Streams of random numbers, each seeded from (seed, run, stream); the teacher's is
# STREAM_TEACHER (see demo_sets), the greedy evaluation's starts and tie-breaks 4, 5.
STREAM_STARTS, STREAM_EXPLORE, STREAM_EVAL, STREAM_EVAL_TIES = 1, 2, 4, 5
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
    """What a run produced. records[a, g, e] holds RECORD_FIELDS of episode e of run g
    (session g % sessions of demonstration set g // sessions) of algorithm a;
    paths[(a, g)] the poses (x, y, k) of its first episode (of a very long one, its
    first ``limits.first_path_poses`` poses), for exactly the first set's (algorithm,
    session) pairs whose first episode ran; evaluation[a, g, c, n] the records of
    greedy episode n at checkpoint c."""

    experiment: Experiment
    records: np.ndarray  # (algorithms, runs, episodes, 5) float64
    done: np.ndarray  # (algorithms, runs) int: episodes completed
    paths: dict[tuple[int, int], np.ndarray]
    sets: list[DemoSet]  # one per demonstration set
    evaluation: np.ndarray | None = None  # (algorithms, runs, checkpoints, eval episodes, 5)

    @property
    def complete(self) -> bool:
        return bool((self.done == self.experiment.episodes).all())

    @property
    def demonstrations(self) -> list[Demonstration]:
        """Every set's demonstrations, set after set (one set: its demonstrations)."""
        return [d for s in self.sets for d in s.demonstrations]

    @property
    def heuristic(self) -> np.ndarray | None:
        """HfDAQL's H of the first set, if HfDAQL ran."""
        return self.sets[0].heuristic if self.sets else None

    @property
    def coverage(self) -> float | None:
        return self.sets[0].coverage if self.sets else None

    def demo_set(self) -> np.ndarray:
        """(runs,) the demonstration set of each run."""
        return np.arange(self.experiment.runs) // self.experiment.sessions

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
        # The finished sessions as one block (they need not fill whole demonstration sets).
        part = replace(results, experiment=replace(exp, sessions=len(whole), demo_sets=1),
                       records=results.records[:, whole], done=done[:, whole], paths=paths,
                       sets=results.sets[:1], evaluation=None)  # fmt: skip
        return part, f"{ran}: the {len(whole)} sessions that finished"
    reached = int(done.min())
    if reached:
        part = replace(results, experiment=replace(exp, episodes=reached, eval_every=0),
                       records=results.records[:, :, :reached], done=np.minimum(done, reached),
                       evaluation=None)  # fmt: skip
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
        return heuristics.ad_hoc(lab, params.adhoc, params.adhoc_headings)
    return heuristics.from_params(lab, [p for d in demonstrations for p in d.pairs()], params)


def default_demonstrations(lab: Lab, exp: Experiment) -> list[Demonstration]:
    """The demonstrations HfDAQL's first sessions learn from when none are given: the
    first teacher set at the target coverage (what ``hfdlab train``, the lab's teacher
    key and the inspector take). A stream without such a set is a NoSetError."""
    return list(teacher_sets(lab, exp, 1)[0].demonstrations)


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


Progress = Callable[[str, int, int], None]  # (algorithm, session, episodes done)
# (algorithm index, run g, first episode, records of the chunk): called as each chunk of
# episodes ends, from the thread that ran it, with a read-only view of its records.
OnChunk = Callable[[int, int, int, np.ndarray], None]


class LiveRecords:
    """A run's records gathered as run_experiment hands them out (its `on_chunk`): what
    a screen draws, a progress bar counts or a sweep stores while the run goes on.

    It may be called from every session thread at once. It promises:

    - the chunks of each (algorithm, run) come in their order, each beginning where
      the last ended (ValueError otherwise); the runs may interleave in any way;
    - once every chunk has come, whatever their sizes, :meth:`results` holds records
      and episodes done equal bit for bit to those of the Results run_experiment
      returns (not its first-episode paths nor its greedy evaluation: they are not in
      the chunks); before that, what has not come holds zeros and 0 episodes done, as
      the Results of a stopped run do;
    - `finished`, if given, gets (algorithm index, run g, a copy of its records) once,
      when the last chunk of that run comes, in the thread that handed it over.
    """

    def __init__(self, exp: Experiment, sets: Sequence[DemoSet] = (),
                 finished: Callable[[int, int, np.ndarray], None] | None = None):  # fmt: skip
        self.experiment = exp
        self.sets = list(sets)
        self.total = len(exp.algorithms) * exp.runs * exp.episodes  # episodes, when all ran
        self._records = np.zeros((len(exp.algorithms), exp.runs, exp.episodes,
                                  len(RECORD_FIELDS)))  # fmt: skip
        self._done = np.zeros((len(exp.algorithms), exp.runs), dtype=np.int64)
        self._finished = finished
        self._lock = threading.Lock()

    def __call__(self, a: int, g: int, first: int, records: np.ndarray) -> None:
        end = first + len(records)
        with self._lock:
            if first != self._done[a, g]:
                raise ValueError(f"a chunk of run {g} from episode {first}, after "
                                 f"{self._done[a, g]} episodes")  # fmt: skip
            self._records[a, g, first:end] = records
            self._done[a, g] = end
            whole = end == self.experiment.episodes
            run = self._records[a, g].copy() if whole and self._finished else None
        if run is not None:
            self._finished(a, g, run)

    def episodes(self, algorithm: str | None = None) -> int:
        """Episodes done so far, of every algorithm or of one."""
        with self._lock:
            if algorithm is None:
                return int(self._done.sum())
            return int(self._done[self.experiment.algorithms.index(algorithm)].sum())

    def by_algorithm(self) -> dict[str, int]:
        """Episodes done so far, per algorithm."""
        with self._lock:
            return {a: int(self._done[n].sum()) for n, a in enumerate(self.experiment.algorithms)}

    def results(self) -> Results:
        """A copy of what has come so far, with the demonstration sets given; no paths,
        no greedy evaluation."""
        with self._lock:
            records, done = self._records.copy(), self._done.copy()
        return Results(self.experiment, records, done, {}, self.sets)


def demonstration_sets(lab: Lab, exp: Experiment,
                       demonstrations: Sequence[Demonstration] | None = None,
                       sets: Sequence[DemoSet] | None = None) -> list[DemoSet]:  # fmt: skip
    """What HfDAQL learns from: `sets`, or the given demonstrations as one set, or the
    teacher's sets at the target coverage (see :mod:`.demo_sets`)."""
    hfdaql = "hfdaql" in exp.algorithms
    if sets is not None:
        if len(sets) != exp.demo_sets:
            raise ValueError(f"{len(sets)} demonstration sets given for demo_sets = "
                             f"{exp.demo_sets}")  # fmt: skip
        return list(sets)
    if demonstrations is not None:
        if exp.demo_sets != 1:
            raise ValueError("given demonstrations make one set: demo_sets must be 1")
        return [make_set(lab, exp.params, demonstrations, None, "the given demonstrations",
                         hfdaql)]  # fmt: skip
    if hfdaql:
        return teacher_sets(lab, exp)
    return [DemoSet([], None) for _ in range(exp.demo_sets)]


def run_experiment(
    lab: Lab,
    exp: Experiment,
    demonstrations: Sequence[Demonstration] | None = None,
    progress: Progress | None = None,
    cancel: threading.Event | None = None,
    workers: int | None = None,
    sets: Sequence[DemoSet] | None = None,
    on_chunk: OnChunk | None = None,
    runs: Sequence[int] | None = None,
    checkpoints: Sequence[int] | None = None,
) -> Results:
    """Run every (algorithm, run) of `exp`; a set `cancel` stops between chunks of
    episodes and the results say how far each got. `progress` gets the run g.
    `on_chunk` is handed each chunk of records as it is finished (chunks end at the
    greedy evaluation's checkpoints), so that a caller can show or store them at once.
    `runs` runs only those runs g (the others stay at 0 episodes done): a run's
    records do not depend on which others ran, so a sweep can run one demonstration
    set's sessions (its runs) alone, or the sessions of a cell that were not stored.
    `checkpoints` evaluates the greedy policy after those episodes instead of every
    ``exp.eval_every`` (evaluation[:, :, c] is after checkpoints[c])."""
    exp.check()
    sets = demonstration_sets(lab, exp, demonstrations, sets)
    shared = {a: heuristic_for(lab, a, exp.params, []) for a in exp.algorithms if a != "hfdaql"}
    n_alg = len(exp.algorithms)
    records = np.zeros((n_alg, exp.runs, exp.episodes, len(RECORD_FIELDS)))
    done = np.zeros((n_alg, exp.runs), dtype=np.int64)
    checkpoints = exp.checkpoints if checkpoints is None else tuple(
        sorted({int(c) for c in checkpoints if 1 <= c <= exp.episodes}))
    evaluation = (np.zeros((n_alg, exp.runs, len(checkpoints), exp.eval_episodes,
                            len(RECORD_FIELDS))) if checkpoints else None)  # fmt: skip
    paths: dict[tuple[int, int], np.ndarray] = {}
    cancel = cancel or threading.Event()

    # Only the first set's sessions keep their first episode's path.
    path_rows = first_path_poses(n_alg, exp.sessions, exp.params.max_steps)

    def hand_out(a: int, g: int, first: int, n: int) -> None:
        if on_chunk is not None:
            view = records[a, g, first:first + n]
            view.flags.writeable = False
            on_chunk(a, g, first, view)

    def job(a: int, g: int) -> None:
        name = exp.algorithms[a]
        p = exp.params
        h = sets[g // exp.sessions].heuristic if name == "hfdaql" else shared[name]
        q = np.full((lab.n_states, 3), p.q0)
        start_seed = derive_seed(exp.seed, g, STREAM_STARTS)
        explore_seed = derive_seed(exp.seed, g, STREAM_EXPLORE)
        if exp.engine == "fast":
            run, greedy, world, generator = run_episodes, run_greedy, lab.world, seed_state
        else:
            run, greedy = run_episodes_reference, run_greedy_reference
            world, generator = _interpreted_engine(lab, exp.engine), SplitMix64
        starts, explore = generator(start_seed), generator(explore_seed)
        path_len = np.zeros(1, dtype=np.int64)
        if cancel.is_set():
            return

        def evaluate(after: int) -> None:
            """The greedy policy at a checkpoint: the same fixed starts every time, for
            every algorithm of the run; Q is only read."""
            if after in checkpoints:
                greedy(world, q, h, p.xi, exp.eval_max_steps, exp.eval_episodes,
                       generator(derive_seed(exp.seed, g, STREAM_EVAL)),
                       generator(derive_seed(exp.seed, g, STREAM_EVAL_TIES)),
                       evaluation[a, g, checkpoints.index(after)])  # fmt: skip

        # The first episode alone, recording its path into a buffer of modest size; if
        # the episode outgrew it, once more from the same start (Q at Q₀, the same
        # seeds: learning is deterministic, so the records are the same bit for bit)
        # into one just large enough. Memory grows with the episode, not with max_steps.
        keep = g < exp.sessions
        rows = min(path_rows, FIRST_PATH_ROWS) if keep else 0
        while True:
            path = np.zeros((rows, 3))
            run(world, q, h, p.xi, p.alpha, p.gamma, p.epsilon, p.max_steps, 1,
                starts, explore, records[a, g, 0:1], path, path_len)  # fmt: skip
            needed = min(int(records[a, g, 0, STEPS]) + 1, path_rows) if keep else 0
            if needed <= rows:
                break
            q[:] = p.q0
            starts, explore, rows = generator(start_seed), generator(explore_seed), needed
        if keep:
            paths[(a, g)] = path if path_len[0] == rows else path[: path_len[0]].copy()
        done[a, g] = 1
        evaluate(1)
        hand_out(a, g, 0, 1)
        if progress is not None:
            progress(name, g, 1)
        no_path = np.zeros((0, 3))
        chunk = max(1, min(CHUNK, CHUNK_ACTIONS // p.max_steps))
        first = 1
        while first < exp.episodes:
            if cancel.is_set():
                break
            # Chunks end at the checkpoints of the greedy evaluation.
            upcoming = [c for c in checkpoints if c > first]
            n = min(chunk, exp.episodes - first, (upcoming[0] - first) if upcoming else chunk)
            run(world, q, h, p.xi, p.alpha, p.gamma, p.epsilon, p.max_steps, n,
                starts, explore, records[a, g, first:first + n], no_path,
                path_len)  # fmt: skip
            first += n
            done[a, g] = first
            evaluate(first)
            hand_out(a, g, first - n, n)
            if progress is not None:
                progress(name, g, first)

    chosen = range(exp.runs) if runs is None else sorted(set(runs))
    if chosen and not 0 <= chosen[0] <= chosen[-1] < exp.runs:
        raise ValueError(f"runs {list(chosen)} outside 0 … {exp.runs - 1}")
    jobs = [(a, g) for g in chosen for a in range(n_alg)]
    pool = ThreadPoolExecutor(max_workers=workers or os.cpu_count() or 1)
    try:
        for future in [pool.submit(job, a, g) for a, g in jobs]:
            future.result()
    except BaseException:
        # Ctrl-C, or a job that failed: the other jobs stop at their next chunk and the
        # error goes on at once, without waiting for them.
        cancel.set()
        pool.shutdown(wait=False, cancel_futures=True)
        raise
    pool.shutdown()
    return Results(exp, records, done, paths, sets, evaluation)
