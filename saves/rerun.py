"""Re-running a saved session from its own seeds, parameters and demonstrations."""

from __future__ import annotations

import threading
from dataclasses import dataclass

import numpy as np

from hfdlab.core.experiment import Progress, Results, run_experiment

from .session import Session


@dataclass(frozen=True)
class Reproduction:
    """A re-run's results and whether they equal the saved ones bit for bit."""

    results: Results
    identical: bool
    differences: tuple[str, ...]


def rerun(session: Session, progress: Progress | None = None,
          cancel: threading.Event | None = None) -> Reproduction:  # fmt: skip
    """Run the session's experiment again on its lab and demonstrations and compare the
    outcome with the saved results; a set `cancel` stops it early (then it differs)."""
    if session.results is None:
        raise ValueError("this session holds no results to reproduce")
    saved = session.results
    again = run_experiment(session.lab, session.experiment, session.demonstrations, progress,
                           cancel)  # fmt: skip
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
    if (saved.heuristic is None) != (again.heuristic is None) or (
        saved.heuristic is not None and not np.array_equal(saved.heuristic, again.heuristic)
    ):
        diffs.append("the heuristic differs")
    return Reproduction(again, not diffs, tuple(diffs))
