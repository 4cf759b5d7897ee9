"""The paper's Figures 3 and 4 as plotext plots: drawn on plotext itself for the command
line, or on a figure widget's `plt` in the app (the same calls, the same figure).

A draw function puts the data on a cleared plot of a known size and returns a
:class:`Drawn`: its title, its legend and the lines to print under it, which the
host shows outside the plot, where they cover no data. Log scales are drawn as
log10 of the data on a linear axis with labelled ticks: plotext 5's own log scale
takes the logarithm of its stored data again at every build, so a plot redrawn at a
new size broke (plotext issues #185 and #209).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field

import numpy as np
import plotext as plt
from rich.text import Text

from hfdlab.core import stats
from hfdlab.core.experiment import Results
from hfdlab.core.figures import (
    EARLY,
    SHORT,
    SMOOTHING,
    exceedance_sentence,
    fdr_sentence,
    moving_mean,
)
from hfdlab.core.params import ALGORITHMS

from .numbers import number

# Okabe and Ito's colour-blind-safe palette (the light blue, for a dark background).
COLORS = {"q": (213, 94, 0), "haql": (86, 180, 233), "hfdaql": (0, 158, 115)}
GUIDE = (240, 228, 66)  # ±t*: Okabe and Ito's yellow, over every curve
# Every curve is a fine braille line; a mark of its own every few columns (as
# matplotlib's markevery) tells them apart without colour too.
MARKS = {"q": "■", "haql": "▲", "hfdaql": "●"}
MARKS_ACROSS = 14  # about this many marks along a curve
DASH = "╍"
# A terminal plot is at most a few hundred dots wide: longer lines are thinned to this
# many points, keeping each stretch's least and greatest value, so the plot looks the
# same and draws in milliseconds.
MAX_POINTS = 800


@dataclass(frozen=True)
class Key:
    """One entry of a legend: a sample of the marker, its colour, what it stands for."""

    sample: str
    color: tuple[int, int, int] | None
    label: str


@dataclass
class Drawn:
    """What a draw function put on the plot, and what the host shows around it."""

    title: str
    y_title: str = ""
    keys: list[Key] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)  # lines under the plot
    values: dict[str, np.ndarray] = field(default_factory=dict)  # the curves drawn
    critical: float | None = None

    def legend(self, width: int = 1000) -> Text:
        """The legend: its entries in a row, as many lines as `width` columns need; an
        entry is never split."""
        text = Text()
        used = 0
        for key in self.keys:
            size = len(key.sample) + 1 + len(key.label)
            if used and used + 3 + size > width:
                text.append("\n")
                used = 0
            elif used:
                text.append("   ")
                used += 3
            style = f"bold rgb({key.color[0]},{key.color[1]},{key.color[2]})" if key.color else ""
            text.append(key.sample, style=style)
            text.append(f" {key.label}")
            used += size
        return text


@dataclass(frozen=True)
class CurvesView:
    """How Figure 3 is shown: one algorithm's band (least to most over sessions) or
    none, smoothed by a moving mean or not, all episodes or the first EARLY."""

    band: str | None = None
    smooth: bool = False
    zoom: bool = False


def _rgb(color: tuple[int, int, int], scale: float = 1.0) -> tuple[int, int, int]:
    return tuple(int(round(c * scale)) for c in color)


def episode_range(episodes: int, zoom: bool) -> int:
    """The last episode shown."""
    return min(episodes, EARLY) if zoom else episodes


def episode_ticks(p, last: int) -> None:
    """Episode 1 and round numbers up to the last, with thousands separators."""
    if last <= 1:
        p.xticks([1], ["1"])
        return
    step = 10 ** math.floor(math.log10(last))
    for factor in (1, 0.5, 0.2):  # 3 to 10 ticks
        if last / (step * factor) >= 3:
            step = max(1, int(step * factor))
            if last / step <= 10:
                break
    ticks = sorted({1, *range(step, last + 1, step)})
    if len(ticks) > 1 and ticks[1] - ticks[0] < step / 2:
        ticks.remove(ticks[1] if ticks[1] != last else 1)
    p.xticks(ticks, [f"{t:,}" for t in ticks])
    p.xlim(1, last)


def thinned(y: np.ndarray, max_points: int = MAX_POINTS,
            first: int = 1) -> tuple[list[float], list[float]]:  # fmt: skip
    """(x, y) of a per-episode line (episodes from `first`) with at most `max_points`
    points: every stretch of episodes is drawn by its least and greatest value, in order."""
    y = np.asarray(y, dtype=np.float64)
    n = len(y)
    x = np.arange(first, first + n, dtype=np.float64)
    if n <= max_points:
        return x.tolist(), y.tolist()
    edges = np.linspace(0, n, max_points // 2 + 1).astype(np.int64)
    xs, ys = [], []
    for lo, hi in zip(edges[:-1], edges[1:], strict=True):
        part = y[lo:hi]
        low, high = int(np.argmin(part)), int(np.argmax(part))
        for k in sorted((low, high)) if low != high else (low,):
            xs.append(float(x[lo + k]))
            ys.append(float(part[k]))
    return xs, ys


def _band(low: np.ndarray, high: np.ndarray, columns: int) -> tuple[list[float], list[float]]:
    """A zigzag between the least and the greatest value at each of `columns` places
    across the episodes (each place takes its stretch of episodes, or the episode under
    it): drawn as a line, it fills the band, however few or many the episodes."""
    n = len(low)
    places = max(columns, 2)
    if n > places:
        edges = np.linspace(0, n, places + 1).astype(np.int64)
        spans = [(lo, hi) for lo, hi in zip(edges[:-1], edges[1:], strict=True) if hi > lo]
        xs = [1 + (lo + hi - 1) / 2 for lo, hi in spans]
        bottoms = [float(low[lo:hi].min()) for lo, hi in spans]
        tops = [float(high[lo:hi].max()) for lo, hi in spans]
    else:
        xs = np.linspace(1, n, places).tolist()
        under = np.clip(np.rint(xs).astype(np.int64) - 1, 0, n - 1)
        bottoms, tops = low[under].tolist(), high[under].tolist()
    out_x, out_y = [], []
    for c, (x, bottom, top) in enumerate(zip(xs, bottoms, tops, strict=True)):
        out_x.extend((x, x))
        out_y.extend((bottom, top) if c % 2 == 0 else (top, bottom))
    return out_x, out_y


def _marks(p, y: np.ndarray, name: str, index: int) -> None:
    """The algorithm's mark on its curve every few episodes, each algorithm's shifted by
    a third of the spacing so that marks of different curves do not fall together."""
    n = len(y)
    every = max(1, round(n / MARKS_ACROSS))
    first = 1 + (index * every) // 3
    x = np.arange(first, n + 1, every)
    if len(x):
        p.scatter(x.tolist(), y[x - 1].tolist(), marker=MARKS[name], color=COLORS[name])


def log_ticks(p, lo: float, hi: float) -> None:
    """Ticks at 1, 2, 5 × powers of ten between lo and hi (values ≥ 1), placed at their
    log10 and labelled with the value, thousands separated."""
    lo, hi = max(lo, 1.0), max(hi, 1.0)
    if hi / lo < 2:
        lo, hi = lo / 1.5, hi * 1.5
    ticks = [m * 10**e for e in range(int(math.floor(math.log10(lo))), int(math.log10(hi)) + 2)
             for m in (1, 2, 5) if lo <= m * 10**e <= hi]  # fmt: skip
    if len(ticks) > 6:
        ticks = [t for t in ticks if str(t)[0] == "1"]
    if len(ticks) < 2:
        ticks = [round(lo), round(hi)]
    p.yticks([math.log10(t) for t in ticks], [f"{t:,}" for t in ticks])
    p.ylim(math.log10(lo), math.log10(hi))


def plot_learning_curves(p, results: Results, view: CurvesView = CurvesView(),
                         width: int = 100) -> Drawn:  # fmt: skip
    """Figure 3 on `p` (plotext or a widget's plt, cleared and sized): the mean steps per
    episode over sessions (smoothed if asked), on a log scale; with a band, also the
    least and the most steps over sessions of that algorithm."""
    exp = results.experiment
    steps = results.field("steps")
    last = episode_range(exp.episodes, view.zoom)
    curves = stats.mean_curve(results)
    shown: dict[str, np.ndarray] = {}
    lo, hi = math.inf, 0.0
    keys = []
    band = view.band if view.band in exp.algorithms else None
    if band is not None:
        a = exp.algorithms.index(band)
        low, high = steps[a, :, :last].min(axis=0), steps[a, :, :last].max(axis=0)
        xs, ys = _band(np.log10(np.maximum(low, 1)), np.log10(np.maximum(high, 1)), width * 2)
        p.plot(xs, ys, marker="braille", color=_rgb(COLORS[band], 0.45))
        lo, hi = float(low.min()), float(high.max())
        keys.append(Key("⣿⣿⣿", _rgb(COLORS[band], 0.45),
                        f"{SHORT[band]}: least to most of {exp.sessions} sessions"))  # fmt: skip
    for a, name in enumerate(exp.algorithms):
        curve = moving_mean(curves[a], SMOOTHING) if view.smooth else curves[a]
        curve = curve[:last]
        shown[name] = curve
        lo, hi = min(lo, float(curve.min())), max(hi, float(curve.max()))
        p.plot(*thinned(np.log10(np.maximum(curve, 1))), marker="braille", color=COLORS[name])
        keys.insert(a, Key(f"⠒{MARKS[name]}⠒", COLORS[name], ALGORITHMS[name]))
    for a, name in enumerate(exp.algorithms):  # the marks over every line
        _marks(p, np.log10(np.maximum(shown[name], 1)), name, a)
    log_ticks(p, lo, hi)
    episode_ticks(p, last)
    p.xlabel("episode")
    what = (f"moving mean over {SMOOTHING} episodes of the mean" if view.smooth
            else "mean")  # fmt: skip
    span = f"episodes 1–{last:,}" if view.zoom else f"all {last:,} episodes"
    return Drawn(
        title=f"Fig. 3: steps per episode, {what} over {exp.sessions} sessions, {span}",
        y_title=f"steps per episode ({what} over sessions, log scale)",
        keys=keys,
        values={name: c for name, c in shown.items()},
    )


def plot_t_statistics(p, results: Results, zoom: bool = False, height: int = 20,
                      test: str = stats.DEFAULT_TEST) -> Drawn:  # fmt: skip
    """Figure 4 on `p`: the per-episode t (`test`: core.stats' paired t by default, the
    paper's Student's t as an option) of each algorithm against HfDAQL, and the
    two-sided 5% critical values ±t* dashed over them, labelled (Welch's at the median
    of its degrees of freedom). Under it the episodes above the line, raw and with the
    false discovery rate controlled. Without anything to test (no HfDAQL, or one
    session), the Drawn says why and the plot stays empty."""
    exp = results.experiment
    curves = stats.t_curves(results, test)
    name_of_test = stats.TESTS[test]
    if not curves:
        why = "it needs HfDAQL" if "hfdaql" not in exp.algorithms else "it needs 2 sessions"
        return Drawn(title=f"Fig. 4: {name_of_test} against HfDAQL: {why}")
    crit, df = stats.critical_line(results, test)
    df_text = f"df {df:g}" + (", the median" if test == "welch" else "")
    last = episode_range(exp.episodes, zoom)
    # NaN where both groups are constant and equal (drawn as 0); ±inf where they are
    # constant and differ (drawn at the largest finite |t|).
    finite = np.concatenate([t[np.isfinite(t)] for t in curves.values()])
    cap = max(float(np.abs(finite).max()) if finite.size else 0.0, crit)
    keys, lo, hi = [], -crit, crit
    shown_t: dict[str, np.ndarray] = {}
    for name, t in curves.items():
        y = np.nan_to_num(t, nan=0.0, posinf=cap, neginf=-cap)[:last]
        lo, hi = min(lo, float(y.min())), max(hi, float(y.max()))
        p.plot(*thinned(y), marker="braille", color=COLORS[name])
        shown_t[name] = y
        keys.append(Key(f"⠒{MARKS[name]}⠒", COLORS[name], f"{ALGORITHMS[name]} against HfDAQL"))
    for n, (name, y) in enumerate(shown_t.items()):
        _marks(p, y, name, n)
    for sign in (1, -1):  # drawn last: over the data, past both ends (the axes cut it)
        p.plot([1 - last, 2 * last], [sign * crit] * 2, marker=DASH, color=GUIDE)
    keys.append(Key(DASH * 3, GUIDE, f"±t* = {crit:.2f} ({df_text}): significant at 5%, "
                                     "two-sided"))  # fmt: skip
    _t_ticks(p, lo, hi, crit, height)
    episode_ticks(p, last)
    p.xlabel("episode")
    span = f"episodes 1–{last:,}" if zoom else f"all {last:,} episodes"
    counts = exceedance_sentence(curves, crit, exp.episodes)
    return Drawn(
        title=f"Fig. 4: {name_of_test} against HfDAQL per episode over {exp.runs} sessions, "
              f"{span}",
        y_title="t (> 0: HfDAQL needs fewer steps)",
        keys=keys,
        notes=[counts, fdr_sentence(results, test)],
        values=dict(curves),
        critical=crit,
    )


def _t_ticks(p, lo: float, hi: float, crit: float, height: int) -> None:
    """Round ticks (whole numbers in steps of 1, 2, 5, ...) and ±t* with its value;
    a round tick within a row of ±t* gives way to it."""
    span = max(hi - lo, 1e-9)
    step = 1.0
    while span / step > 8:
        step *= 2.5 if str(step)[0] == "2" else 2.0
    ticks = np.arange(math.ceil(lo / step) * step, hi + step / 2, step)
    # A row of the plot, at least: `height` is the pane's, the plot has fewer rows
    # (title, legend, notes, axes), so a row is taken as larger than it may be.
    row = span / max(height - 10, 4)
    kept = [float(t) for t in ticks if abs(abs(t) - crit) > 1.5 * row]
    places = [*kept, crit, -crit]
    labels = [number(t) for t in kept] + [number(crit, ".2f"), number(-crit, ".2f")]
    order = np.argsort(places)
    p.yticks([places[n] for n in order], [labels[n] for n in order])


# -- the command line: one figure as text --------------------------------------------------


def _start(p, width: int, height: int) -> None:
    p.clear_figure()
    p.plotsize(width, height)
    if os.environ.get("NO_COLOR"):
        p.theme("clear")


def as_text(drawn: Drawn, plot: str, width: int) -> Text:
    """A figure for a console: the title, the legend and the y title above the plot,
    the notes below it."""
    text = Text(drawn.title, style="bold")
    text.append("\n")
    text.append_text(drawn.legend(width))
    if drawn.y_title:
        text.append(f"\n▲ {drawn.y_title}", style="dim")
    text.append("\n")
    text.append_text(Text.from_ansi(plot))
    for note in drawn.notes:
        text.append(f"\n{note}")
    return text


def learning_curves(results: Results, width: int = 100, height: int = 22) -> Text:
    """Figure 3 for a console."""
    _start(plt, width, height)
    drawn = plot_learning_curves(plt, results, width=width)
    return as_text(drawn, plt.build(), width)


def t_statistics(results: Results, width: int = 100, height: int = 18,
                 test: str = stats.DEFAULT_TEST) -> Text | None:  # fmt: skip
    """Figure 4 for a console, or None when there is nothing to test."""
    if not stats.t_curves(results, test):
        return None
    _start(plt, width, height)
    drawn = plot_t_statistics(plt, results, height=height, test=test)
    return as_text(drawn, plt.build(), width)
