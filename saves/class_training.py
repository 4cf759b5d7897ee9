"""Training a class's sets (``hfdlab serve --class``): worker processes that take the
store's queued jobs in submission order and run the class's protocol on each set.

Every set is trained on the same sessions (the class's seed): Q-learning, HAQL and
HfDAQL meet the same start poses and exploration in every student's run, so their
early steps compare across the class. A job's results are written in one transaction
with its status, under the claim it was taken with: a worker that outlived a server
restart (whose job went back to the queue) writes nothing, so no set is counted twice.
"""

from __future__ import annotations

import os
import re
import time
import traceback
from pathlib import Path

import numpy as np

from hfdlab.core import lifeline, stats
from hfdlab.core.experiment import run_experiment
from hfdlab.core.params import Experiment
from hfdlab.core.study import Study, StudyRow, demonstration_study
from hfdlab.sim.lab import Lab
from hfdlab.sim.maps import parse_map

from .class_store import ClassStore
from .session import _demonstrations_problem

DEFAULT_PROTOCOL = (10, 100)  # sessions × episodes
IDLE = 0.5  # seconds between looks at an empty queue
# The scripted teacher's study beside the class's: `hfdlab study`'s sets (1..10
# demonstrations, 20 independent sets of each), in the class's sessions and early
# episodes, so that its partial correlations measure what the class's measure.
SCRIPTED_COUNTS = range(1, 11)
SCRIPTED_SETS = 20
PROGRESS_EVERY = 1.0  # seconds between progress writes
_PROTOCOL = re.compile(r"^\s*(\d+)\s*[x×]\s*(\d+)\s*$")


def parse_protocol(text: str) -> tuple[int, int]:
    """"10x100" → (10 sessions, 100 episodes); ValueError with what is wrong."""
    found = _PROTOCOL.match(text or "")
    if not found:
        raise ValueError(f"{text!r} is not SESSIONSxEPISODES (e.g. 10x100)")
    sessions, episodes = int(found.group(1)), int(found.group(2))
    if sessions < 2:
        raise ValueError("at least 2 sessions (intervals need them)")
    if episodes < 1:
        raise ValueError("at least 1 episode")
    Experiment(episodes=episodes, sessions=sessions).check()
    return sessions, episodes


def class_experiment(store: ClassStore) -> Experiment:
    """The class's protocol, as the store holds it."""
    return Experiment(episodes=int(store.get("episodes")), sessions=int(store.get("sessions")),
                      seed=int(store.get("seed")))  # fmt: skip


def class_lab(store: ClassStore) -> Lab:
    return Lab.from_map(parse_map(store.get("map"), f"{store.path} (map)"))


def summary(results) -> dict:
    """What a student's set did: each algorithm's early steps (mean over the sessions
    of the mean steps of the first episodes) with its interval, HAQL's and Q-learning's
    ratio to HfDAQL's (how many times HfDAQL's early steps they need), and HfDAQL's early
    steps per session (for the class's study)."""
    algs = results.experiment.algorithms
    scores = stats.run_scores(results, "early")
    strata = results.demo_set()
    out: dict = {"early": {}, "ratio": {}}
    for a, name in enumerate(algs):
        iv = stats.interval(scores[a], strata, "mean")
        out["early"][name] = [iv.estimate, iv.low, iv.high]
    hfdaql = scores[algs.index("hfdaql")]
    for other in ("haql", "q"):
        iv = stats.paired_ratio(scores[algs.index(other)], hfdaql, strata)
        out["ratio"][other] = [iv.estimate, iv.low, iv.high]
    out["sessions"] = hfdaql.tolist()
    out["episodes"] = results.experiment.episodes
    return out


def train(store: ClassStore, job: int, submission: int, claim: str) -> bool:
    """Run the protocol on one submitted set and write its results (False: the job was
    no longer this worker's)."""
    lab, exp = class_lab(store), class_experiment(store)
    demos = store.demonstrations(submission)
    problem = _demonstrations_problem(lab, demos)
    if problem:
        store.fail(job, claim, f"a set that cannot be trained: {problem}")
        return False
    total = len(exp.algorithms) * exp.runs * exp.episodes
    done: dict[tuple[str, int], int] = {}
    last = [0.0]

    def progress(name: str, g: int, episodes: int) -> None:
        done[(name, g)] = episodes
        now = time.monotonic()
        if now - last[0] >= PROGRESS_EVERY:
            last[0] = now
            store.progress(job, claim, sum(done.values()) / total)

    results = run_experiment(lab, exp, demonstrations=demos, progress=progress, workers=1)
    return store.finish(job, claim, float(results.coverage), summary(results))


# -- the scripted teacher's study ----------------------------------------------------------


def scripted_key(store: ClassStore) -> tuple[int, int, int]:
    """(sessions, episodes, seed): what the scripted teacher's study of a class is kept
    under (the class's map is fixed when the class is made)."""
    exp = class_experiment(store)
    return exp.sessions, exp.episodes, exp.seed


def scripted_summary(study: Study, verdict) -> dict:
    """What the store keeps of the scripted study: its rows (for the scatter) and its
    verdict with intervals (so no screen runs its bootstrap)."""
    iv = lambda i: [i.estimate, i.low, i.high]  # noqa: E731
    return {"rows": [[r.demos, r.demo_set, r.session, r.coverage, r.early_steps]
                     for r in study.rows],  # fmt: skip
            "sets": len(study.by_set()), "per_count": study.sets,
            "counts": [min(r.demos for r in study.rows), max(r.demos for r in study.rows)],
            "sessions": study.sessions, "episodes": study.episodes,
            "quality": iv(verdict.quality), "quantity": iv(verdict.quantity),
            "difference": iv(verdict.difference), "outcome": verdict.outcome}  # fmt: skip


def scripted_study(summary: dict) -> Study:
    """The scripted study's rows as a core.study.Study again."""
    rows = [StudyRow(int(n), int(m), int(s), float(c), float(e))
            for n, m, s, c, e in summary["rows"]]  # fmt: skip
    return Study(rows, summary["episodes"], summary["sessions"], summary["per_count"])


def train_scripted(store: ClassStore, key: tuple[int, int, int], claim: str,
                   threads: int = 1) -> bool:  # fmt: skip
    """Compute the scripted teacher's study of `key` on the class's map and write it
    (False: it was no longer this worker's). One thread: the pool's size bounds the
    cores a class takes."""
    sessions, episodes, seed = key
    study = demonstration_study(class_lab(store), SCRIPTED_COUNTS, SCRIPTED_SETS, sessions,
                                min(stats.EARLY_EPISODES, episodes), seed,
                                threads=threads)  # fmt: skip
    return store.finish_scripted(key, claim, scripted_summary(study, study.verdict()))


def ensure_scripted(store: ClassStore, threads: int | None = None) -> bool:
    """Compute the class's scripted study here and now unless the store has it (or a
    worker is on it); whether it is in the store now."""
    key = scripted_key(store)
    store.want_scripted(key)
    claim = store.claim_scripted(key)
    if claim is not None:
        try:
            train_scripted(store, key, claim, threads or os.cpu_count() or 1)
        except BaseException as exc:
            store.fail_scripted(key, claim, f"{type(exc).__name__}: {exc}")
            raise
    found = store.scripted(key)
    return found is not None and found.status == "done"


# -- the worker processes ---------------------------------------------------------------


def server_alive(server_pid: int) -> bool:
    """Whether the server that started this worker still runs: the worker's parent is
    still it. (The one place that knows how a worker follows its server.)"""
    return os.getppid() == server_pid


def follow_the_server(server_pid: int) -> None:
    """End this process at once when its server is gone, even mid-training and however
    the server died (core.lifeline: the kernel's parent-death signal, armed because the
    server starts its workers from its event loop's thread, the main one, and a watch of
    the parent's pid): nothing of an unfinished job is written (its transaction never
    began), and the restarted server queues it again."""
    lifeline.hold(lifeline.Parent(server_pid, lasting_thread=True))


def worker_main(folder: str, server_pid: int, stop=None) -> None:
    """A worker's life: take the oldest queued job, train it, repeat, until the server
    is gone (or `stop`, an event, is set)."""
    follow_the_server(server_pid)
    store = ClassStore(Path(folder), create=False)
    key = scripted_key(store)
    try:
        while server_alive(server_pid) and not (stop is not None and stop.is_set()):
            # The scripted study first: it takes seconds, once per class, and the
            # teacher's screen shows it beside the class's from the start.
            claim = store.claim_scripted(key)
            if claim is not None:
                try:
                    train_scripted(store, key, claim)
                except Exception as exc:
                    store.fail_scripted(key, claim, f"{type(exc).__name__}: {exc}")
                    traceback.print_exc()
                continue
            taken = store.claim()
            if taken is None:
                time.sleep(IDLE)
                continue
            job, submission, claim = taken
            try:
                train(store, job, submission, claim)
            except Exception as exc:  # one bad set fails alone; the worker goes on
                store.fail(job, claim, f"{type(exc).__name__}: {exc}")
                traceback.print_exc()
    finally:
        store.close()


def results_line(summary: dict) -> str:
    """E.g. "HfDAQL 812 steps [700, 950] · HAQL ×2.1 · Q ×3.4"."""
    early = summary["early"]["hfdaql"]
    text = f"HfDAQL {early[0]:,.0f} early steps"
    if np.isfinite(early[1]):
        text += f" [{early[1]:,.0f}, {early[2]:,.0f}]"
    for other, label in (("haql", "HAQL"), ("q", "Q")):
        r = summary["ratio"][other]
        text += f" · {label} ×{r[0]:.2f}"
    return text


def main(argv: list[str] | None = None) -> int:
    """``python -m hfdlab.saves.class_training --class-dir=DIR --server-pid=N``: one
    worker of a class server's pool (not a command for people)."""
    import argparse
    import signal

    parser = argparse.ArgumentParser(prog="hfdlab-class-worker")
    parser.add_argument("--class-dir", required=True)
    parser.add_argument("--server-pid", type=int, required=True)
    args = parser.parse_args(argv)
    # Ctrl+C in the server's terminal reaches the whole group: the server ends its
    # workers itself (SIGTERM), after its tabs.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    worker_main(args.class_dir, args.server_pid)
    return 0


if __name__ == "__main__":
    import sys

    sys.exit(main())
