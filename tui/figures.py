"""The paper's figures as plotext plots: drawn on plotext itself for the command line,
or on a textual-plotext widget's `plt` in the app (the same calls, the same figure)."""

from __future__ import annotations

import os

import numpy as np
import plotext as plt

from hfdlab.core import stats
from hfdlab.core.experiment import Results
from hfdlab.core.params import ALGORITHMS

COLORS = {"q": "red", "haql": "orange", "hfdaql": "green"}
# Fine braille lines in colour; without colour (NO_COLOR) HfDAQL's line is drawn in
# half blocks, so that every algorithm has a marker of its own.
MARKERS = {"q": "braille", "haql": "dot", "hfdaql": "braille"}
NO_COLOR_MARKERS = {"q": "braille", "haql": "dot", "hfdaql": "hd"}


def markers() -> dict[str, str]:
    return NO_COLOR_MARKERS if os.environ.get("NO_COLOR") else MARKERS
SPREADS = ("mean", "band", "sessions")  # Figure 3: the mean only, min–max, every session
# A terminal plot is at most a few hundred dots wide: longer lines are thinned to this
# many points, keeping each stretch's least and greatest value, so the plot looks the
# same and draws in milliseconds.
MAX_POINTS = 800


def _start(title: str, width: int, height: int) -> None:
    plt.clear_figure()
    plt.plotsize(width, height)
    plt.title(title)
    if os.environ.get("NO_COLOR"):
        plt.theme("clear")


def _episode_ticks(p, episodes: int) -> None:
    """Whole episode numbers on the x axis: 1 and round numbers up to the last."""
    step = max(1, int(10 ** np.floor(np.log10(max(episodes, 1)))))
    if episodes / step < 3:
        step = max(1, step // 2)
    ticks = [1, *range(step, episodes + 1, step)] if episodes > 1 else [1]
    p.xticks(sorted(set(ticks)))


def thinned(y: np.ndarray, max_points: int = MAX_POINTS) -> tuple[list[float], list[float]]:
    """(x, y) of a per-episode line (episodes from 1) with at most `max_points` points:
    every stretch of episodes is drawn by its least and greatest value, in order."""
    n = len(y)
    x = np.arange(1, n + 1, dtype=np.float64)
    if n <= max_points:
        return x.tolist(), np.asarray(y, dtype=np.float64).tolist()
    edges = np.linspace(0, n, max_points // 2 + 1).astype(np.int64)
    xs, ys = [], []
    for lo, hi in zip(edges[:-1], edges[1:], strict=True):
        part = y[lo:hi]
        first, last = int(np.argmin(part)), int(np.argmax(part))
        for k in sorted((first, last)) if first != last else (first,):
            xs.append(float(x[lo + k]))
            ys.append(float(part[k]))
    return xs, ys


def plot_learning_curves(p, results: Results, spread: str = "mean") -> dict[str, np.ndarray]:
    """Figure 3 on `p` (plotext or a PlotextPlot's plt): the mean steps per episode over
    sessions, log y; with `spread` "band" also the least and the most steps over
    sessions, with "sessions" every session. Returns the mean curves drawn."""
    steps = results.field("steps")
    curves = stats.mean_curve(results)
    drawn = {}
    for a, name in enumerate(results.experiment.algorithms):
        style = {"color": COLORS[name], "marker": markers()[name]}
        lines = []
        if spread == "sessions":
            lines = list(steps[a])
        elif spread == "band":
            lines = [steps[a].min(axis=0), steps[a].max(axis=0)]
        for line in lines:
            p.plot(*thinned(np.maximum(line, 1)), marker="dot", color=COLORS[name])
        p.plot(*thinned(np.maximum(curves[a], 1)), label=ALGORITHMS[name], **style)
        drawn[name] = curves[a]
    p.yscale("log")
    _log_ticks(p, [v for name in drawn for v in (drawn[name].min(), drawn[name].max())])
    p.xlabel("episode")
    _episode_ticks(p, curves.shape[1])
    return drawn


def _log_ticks(p, values: list[float]) -> None:
    """1, 2, 5 × powers of ten on a log axis, within the range of `values`."""
    lo, hi = max(min(values, default=1.0), 1.0), max(max(values, default=10.0), 1.0)
    ticks = [m * 10**e for e in range(int(np.floor(np.log10(lo))), int(np.log10(hi)) + 1)
             for m in (1, 2, 5) if lo <= m * 10**e <= hi]  # fmt: skip
    if len(ticks) > 6:
        ticks = [t for t in ticks if str(t)[0] == "1"]
    if len(ticks) >= 2:
        p.yticks(ticks, [f"{t:,}" for t in ticks])


def plot_t_statistics(p, results: Results,
                      test: str = stats.DEFAULT_TEST) -> tuple[dict[str, np.ndarray], float] | None:
    """Figure 4 on `p`: the per-episode t (`test`, see core.stats) of each algorithm
    against HfDAQL, with the two-sided 5% critical value (and its negative; Welch's
    changes with its degrees of freedom from episode to episode, so it is drawn as a
    line). Returns the curves and the (median) critical value, or None when there is
    nothing to test (no HfDAQL, or one session)."""
    tests = stats.episode_tests(results, test)
    if not tests:
        return None
    curves = {a: e.t for a, e in tests.items()}
    critical = next(iter(tests.values())).critical
    crit = float(np.nanmedian(critical)) if np.isfinite(critical).any() else 0.0
    # NaN where both groups are constant and equal (drawn as 0); ±inf where they are
    # constant and differ (drawn at the largest finite |t|).
    finite = np.concatenate([t[np.isfinite(t)] for t in curves.values()])
    cap = max(float(np.abs(finite).max()) if finite.size else 0.0, crit)
    for name, t in curves.items():
        y = np.nan_to_num(t, nan=0.0, posinf=cap, neginf=-cap)
        p.plot(*thinned(y), label=f"{ALGORITHMS[name]} vs HfDAQL", color=COLORS[name],
               marker=markers()[name])  # fmt: skip
    if np.nanmax(critical) - np.nanmin(critical) < 1e-9:
        p.hline(crit, "blue")
        p.hline(-crit, "blue")
    else:
        line = np.nan_to_num(critical, nan=crit)
        p.plot(*thinned(line), color="blue", marker="dot")
        p.plot(*thinned(-line), color="blue", marker="dot")
    p.xlabel("episode")
    _episode_ticks(p, results.experiment.episodes)
    return curves, crit


def learning_curves(results: Results, width: int = 100, height: int = 22) -> str:
    """Figure 3: mean steps per episode over sessions, log y."""
    _start("Figure 3 - mean steps per episode (log scale)", width, height)
    plot_learning_curves(plt, results)
    return plt.build()


def t_statistics(results: Results, width: int = 100, height: int = 18,
                 test: str = stats.DEFAULT_TEST) -> str | None:  # fmt: skip
    """Figure 4: per-episode t of each algorithm against HfDAQL and the 5% line."""
    tests = stats.episode_tests(results, test)
    if not tests:
        return None
    critical = next(iter(tests.values())).critical
    value = f"{np.nanmedian(critical):.2f}" + (" (median)" if test == "welch" else "")
    _start(f"Figure 4 - {stats.TESTS[test]} against HfDAQL over {results.experiment.runs} "
           f"sessions (5% critical value {value})", width, height)  # fmt: skip
    plot_t_statistics(plt, results, test)
    return plt.build()
