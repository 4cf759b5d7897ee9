"""The numbers behind the paper's figures that are not statistics: smoothed learning
curves, the window of early episodes, and the footprint of a first episode (how often
the robot acted in each cell, in integer buckets). The terminal figures (tui) and the
publication figures (saves.figures) draw the same numbers from here."""

from __future__ import annotations

import numpy as np

from hfdlab.sim.lab import Lab

from . import stats
from .experiment import finished_part

__all__ = ["exceedance_sentence", "fdr_sentence", "finished_part", "moving_mean",
           "visit_buckets", "visits"]

SMOOTHING = 10  # episodes in the moving mean of Figure 3's smoothed curves
# "The first episodes", where the paper's claim lives: Figure 3's zoom, Figure 4's counts,
# reproduce's claims and the lesson all use this one window.
EARLY = stats.EARLY_EPISODES

# The paper's robot time of the first episode (its section 6).
PAPER_FIRST_EPISODE = {"q": "3.5 h", "haql": "33 min", "hfdaql": "< 5 min"}

# Short names for sentences ("31 of 50 (HAQL)").
SHORT = {"q": "Q-learning", "haql": "HAQL", "hfdaql": "HfDAQL"}

# Figure 5's common scale: visits (actions taken in a cell) in doubling buckets.
VISIT_BUCKETS = ("1", "2–3", "4–7", "8–15", "≥ 16")


def moving_mean(y: np.ndarray, window: int = SMOOTHING) -> np.ndarray:
    """The mean of each episode and the `window - 1` before it (fewer at the start), so
    that the smoothed curve starts at episode 1 and never looks ahead."""
    y = np.asarray(y, dtype=np.float64)
    if window <= 1 or len(y) == 0:
        return y.copy()
    sums = np.cumsum(np.concatenate([[0.0], y]))
    n = np.arange(1, len(y) + 1)
    lo = np.maximum(n - window, 0)
    return (sums[n] - sums[lo]) / (n - lo)


def visits(lab: Lab, path: np.ndarray) -> np.ndarray:
    """(ny, nx) how many actions the robot took from each cell along `path` (poses
    x, y, k; the last pose is where it ended, no action is taken from it)."""
    counts = np.zeros((lab.ny, lab.nx), dtype=np.int64)
    if len(path) < 2:
        return counts
    i = np.clip(np.floor(path[:-1, 0] / lab.cell).astype(np.int64), 0, lab.nx - 1)
    j = np.clip(np.floor(path[:-1, 1] / lab.cell).astype(np.int64), 0, lab.ny - 1)
    np.add.at(counts, (j, i), 1)
    return counts


def visit_buckets(counts: np.ndarray) -> np.ndarray:
    """The bucket of each count on the common scale: -1 for none, then 0 for 1 visit,
    1 for 2–3, 2 for 4–7, 3 for 8–15, 4 for 16 or more."""
    counts = np.asarray(counts)
    out = np.full(counts.shape, -1, dtype=np.int64)
    seen = counts >= 1
    out[seen] = np.minimum(np.floor(np.log2(counts[seen])).astype(np.int64),
                           len(VISIT_BUCKETS) - 1)  # fmt: skip
    return out



def exceedance_sentence(curves: dict[str, np.ndarray], critical: float, episodes: int) -> str:
    """The paper's reading of Figure 4 in numbers: 't > t* in 47 of the first 50
    episodes (Q-learning), 31 of 50 (HAQL)'."""
    first = min(EARLY, episodes)
    scope = f"the first {first}" if first < episodes else f"the {first}"
    parts = []
    for n, (name, t) in enumerate(curves.items()):
        above, counted = stats.exceedances(t, critical, first)
        of = f"{scope} episodes" if n == 0 else f"{counted}"
        parts.append(f"{above} of {of} ({SHORT.get(name, name)})")
    return f"t > t* in {', '.join(parts)}" if parts else ""


def fdr_sentence(results, test: str = stats.DEFAULT_TEST) -> str:
    """Figure 4's counts with the false discovery rate controlled over the claim's own
    window: 'after Benjamini–Hochberg over episodes 1-10: 9 of the first 10 (Q-learning),
    0 (HAQL); t over the 20 sets' means'."""
    counts = stats.significant_counts(results, test, first=EARLY, fdr_over_first=True)
    if not counts:
        return ""
    episodes = results.experiment.episodes
    first = min(EARLY, episodes)
    scope = f"the first {first}" if first < episodes else f"the {first}"
    parts = [f"{c.better_fdr} of {scope} episodes ({SHORT.get(a, a)})" if n == 0
             else f"{c.better_fdr} ({SHORT.get(a, a)})" for n, (a, c) in enumerate(counts.items())]
    c = next(iter(counts.values()))
    over = f"the {c.n} sets' means" if c.unit == "sets" else f"{c.n} sessions"
    return (f"after Benjamini-Hochberg over episodes 1-{first}: {', '.join(parts)}; t over "
            f"{over}")
