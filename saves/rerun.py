"""Re-running a saved session from its own seeds, parameters and demonstrations."""

from __future__ import annotations

import threading
from dataclasses import dataclass

import numpy as np

from hfdlab.core.demo_sets import make_set
from hfdlab.core.experiment import OnChunk, Results, run_experiment

from .session import Session


@dataclass(frozen=True)
class Reproduction:
    """A re-run's results and whether they equal the saved ones bit for bit."""

    results: Results
    identical: bool
    differences: tuple[str, ...]


def rerun(session: Session, on_chunk: OnChunk | None = None,
          cancel: threading.Event | None = None) -> Reproduction:  # fmt: skip
    """Run the session's experiment again on its lab and demonstrations and compare the
    outcome with the saved results; `on_chunk` gets each chunk of records as it ends
    (run_experiment's); a set `cancel` stops it early (then it differs)."""
    if session.results is None:
        raise ValueError("this session holds no results to reproduce")
    saved, exp = session.results, session.experiment
    # Every demonstration set's heuristic is spread again from its demonstrations (the
    # saved one is what the re-run is compared with).
    sets = [make_set(session.lab, exp.params, s.demonstrations, s.index, s.origin,
                     "hfdaql" in exp.algorithms) for s in saved.sets]  # fmt: skip
    again = run_experiment(session.lab, exp, on_chunk=on_chunk, cancel=cancel, sets=sets)
    diffs = []
    if not np.array_equal(again.records, saved.records):
        cells = int((again.records != saved.records).sum())
        diffs.append(f"{cells:,} per-episode figures differ")
    if not np.array_equal(again.done, saved.done):
        diffs.append("a different number of episodes ran")
    if saved.paths.keys() != again.paths.keys() or any(
        not np.array_equal(saved.paths[key], again.paths[key]) for key in saved.paths
    ):
        diffs.append("a first-episode path differs")
    for a, b in zip(saved.sets, again.sets, strict=True):
        if (a.heuristic is None) != (b.heuristic is None) or (
            a.heuristic is not None and not np.array_equal(a.heuristic, b.heuristic)
        ):
            diffs.append("the heuristic differs")
            break
    if (saved.evaluation is None) != (again.evaluation is None) or (
        saved.evaluation is not None and not np.array_equal(saved.evaluation, again.evaluation)
    ):
        diffs.append("the greedy evaluation differs")
    return Reproduction(again, not diffs, tuple(diffs))
