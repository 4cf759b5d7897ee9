"""`hfdlab sweep`'s output: a progress bar over the cells while it runs, then a
summary table per point and a terminal figure (a heat map over two grid axes,
lines over one, bars for a preset of single changes)."""

from __future__ import annotations

import os

import numpy as np
from rich import box
from rich.console import Console
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    ProgressColumn,
    TextColumn,
    TimeElapsedColumn,
    TimeRemainingColumn,
)
from rich.table import Table
from rich.text import Text

from hfdlab.core.params import ALGORITHMS
from hfdlab.core.sweep import Point, Sweep
from hfdlab.core.sweep_report import Estimate, PointSummary, Report, Sensitivity

SHORT = {"q": "Q", "haql": "HAQL", "hfdaql": "HfDAQL"}
# The heat map's buckets, from the best (fewest steps) to the worst: a glyph and a
# colour each, so that it reads without colour too.
RAMP = (("██", "green"), ("▓▓", "chartreuse3"), ("▒▒", "yellow3"), ("░░", "dark_orange"),
        ("··", "red"))  # fmt: skip


class RateColumn(ProgressColumn):
    """Cells per minute, from this run's cells."""

    def render(self, task) -> Text:
        speed = task.finished_speed or task.speed
        return Text("" if speed is None else f"{speed * 60:,.1f} cells/min", style="cyan")


def progress_bar(console: Console) -> Progress:
    return Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
                    TextColumn("cells"), RateColumn(), TextColumn("ETA"),
                    TimeRemainingColumn(), TimeElapsedColumn(), console=console)  # fmt: skip


def _value(v) -> str:
    return f"{v:g}" if isinstance(v, float) else str(v)


def _estimate(e: Estimate) -> str:
    if e.low == e.high or not np.isfinite(e.low):  # no interval: a set of one session
        return f"{e.value:,.0f}"
    return f"{e.value:,.0f} [{e.low:,.0f}–{e.high:,.0f}]"


def _changes(sweep: Sweep, point: Point) -> str:
    """What a point changes from the protocol: ``tau=0.25``, or ``protocol``."""
    base = dict(sweep.base_point())
    changed = [f"{k}={_value(v)}" for k, v in point if v != base[k]]
    return " ".join(changed) or "protocol"


def _axes(sweep: Sweep) -> tuple[list[tuple[str, tuple]], list[tuple[str, object]]]:
    """A grid's axes of several values, and its keys held at one value."""
    if len(sweep.designs) != 1:
        return [], []
    axes = list(sweep.designs[0])
    return [a for a in axes if len(a[1]) > 1], [(k, v[0]) for k, v in axes if len(v) == 1]


def summary_table(rep: Report) -> Table:
    sweep = rep.sweep
    e = sweep.experiment
    single_grid = len(sweep.designs) == 1
    varied, fixed = _axes(sweep)
    held = "".join(f", {k}={_value(v)}" for k, v in fixed)
    who = SHORT[rep.points[0].algorithm] if rep.points else "HfDAQL"
    table = Table(
        title=f"{sweep.name}{held}: {who}'s steps per episode, interquartile mean [95 % "
        f"stratified bootstrap CI] over {e.sessions} sessions × {sweep.demo_sets} "
        "demonstration sets",
        title_justify="left", caption=f"early: episodes 1-{rep.early_episodes}; late: the "
        f"last {rep.late_episodes} of {e.episodes}; ×B: the IQM over baseline B's at the "
        "same point, early/late (below 1: fewer steps than B)", caption_justify="left",
        box=box.SIMPLE_HEAD, pad_edge=False,
    )  # fmt: skip
    if single_grid:
        for key, _ in varied:
            table.add_column(key, justify="right")
    else:
        table.add_column("change", justify="left", overflow="fold")
    table.add_column("early", justify="right", no_wrap=True)
    table.add_column("late", justify="right", no_wrap=True)
    baselines = list(rep.points[0].ratios) if rep.points else []
    for b in baselines:
        table.add_column(f"×{SHORT[b]}\nearly/late", justify="right", no_wrap=True)
    has_coverage = any(p.coverage is not None for p in rep.points)
    if has_coverage:
        table.add_column("cov-\nerage", justify="right")
    for p in rep.points:
        if single_grid:
            values = dict(p.point)
            cells = [_value(values[k]) for k, _ in varied]
        else:
            cells = [_changes(sweep, p.point)]
        cells += [_estimate(p.early), _estimate(p.late)]
        for b in baselines:
            cells.append(f"{p.ratios[b][0]:.2f}/{p.ratios[b][1]:.2f}")
        if has_coverage:
            cells.append("" if p.coverage is None else f"{p.coverage:.0%}")
        table.add_row(*(Text(c) for c in cells))
    return table


def _pooled(points: list[PointSummary], key_x: str, key_y: str, late: bool):
    """The mean over the other axes of the ratio to the first baseline (or of the
    IQM without one), for each (x, y) of two axes."""
    grid: dict[tuple, list[float]] = {}
    for p in points:
        values = dict(p.point)
        if p.ratios:
            r = next(iter(p.ratios.values()))
            v = r[1] if late else r[0]
        else:
            v = (p.late if late else p.early).value
        grid.setdefault((values[key_x], values[key_y]), []).append(v)
    return {k: float(np.mean(v)) for k, v in grid.items()}


def heat_map(rep: Report, late: bool) -> Table | None:
    """Over the first two axes of a grid: the ratio to the first baseline (the mean
    over any further axes), each cell shaded by a glyph and a colour."""
    sweep = rep.sweep
    varied, _ = _axes(sweep)
    if len(varied) < 2 or not rep.points:
        return None
    (kx, xs), (ky, ys) = varied[0], varied[1]
    pooled = _pooled(rep.points, kx, ky, late)
    if not pooled:
        return None
    first = next(iter(rep.points[0].ratios), None)
    what = f"ratio of {SHORT[rep.points[0].algorithm]}'s to {SHORT[first]}'s" if first else "IQM"
    rest = [k for k, _ in varied[2:]]
    title = (f"{'late' if late else 'early'} steps, {what} IQM"
             + (f" (the mean over {', '.join(rest)})" if rest else ""))
    lo, hi = min(pooled.values()), max(pooled.values())
    table = Table(title=title, title_justify="left", min_width=min(len(title), 100))
    table.add_column(f"{ky} \\ {kx}", justify="right")
    for x in xs:
        table.add_column(_value(x), justify="center")
    no_color = bool(os.environ.get("NO_COLOR"))
    for y in ys:
        row = [Text(_value(y))]
        for x in xs:
            v = pooled.get((x, y))
            if v is None:
                row.append(Text(""))
                continue
            bucket = 0 if hi == lo else min(len(RAMP) - 1, int((v - lo) / (hi - lo) * len(RAMP)))
            glyph, colour = RAMP[bucket]
            row.append(Text(f"{glyph} {v:.3g}", style="" if no_color else colour))
        table.add_row(*row)
    table.caption = (f"{RAMP[0][0]} fewest ({lo:.3g}) {' '.join(g for g, _ in RAMP[1:-1])} "
                     f"{RAMP[-1][0]} most ({hi:.3g})")  # fmt: skip
    table.caption_justify = "left"
    return table


def _plottable(points: list[PointSummary]) -> bool:
    """Whether every mean and ratio a figure draws is finite and positive (a log axis):
    the store's records are checked on reading, so this only keeps plotext from ever
    meeting a NaN that some other route let through. (An interval's ends are NaN for
    a single run: they are then not drawn.)"""
    values = [e.value for p in points for e in (p.early, p.late)]
    values += [r for p in points for pair in p.ratios.values() for r in pair]
    return bool(values) and all(np.isfinite(v) and v > 0 for v in values)


def lines(rep: Report, width: int) -> str | None:
    """Over the one axis of a grid: the early and late IQM (and CI) per value, log y,
    with the baselines'."""
    import plotext as plt

    sweep = rep.sweep
    varied, _ = _axes(sweep)
    if len(varied) != 1 or len(rep.points) < 2:
        return None
    if not _plottable(rep.points):
        return None
    key = varied[0][0]
    values = [dict(p.point)[key] for p in rep.points]
    numeric = all(isinstance(v, int | float) and not isinstance(v, bool) for v in values)
    xs = [float(v) for v in values] if numeric else list(range(1, len(values) + 1))
    who = SHORT[rep.points[0].algorithm]
    out = []
    for late in (False, True):
        plt.clear_figure()
        plt.plotsize(width, 16)
        if os.environ.get("NO_COLOR"):
            plt.theme("clear")
        window = f"the last {rep.late_episodes}" if late else f"episodes 1-{rep.early_episodes}"
        plt.title(f"steps per episode over {window} against {key} (IQM, 95 % CI; log)")
        est = [p.late if late else p.early for p in rep.points]
        plt.plot(xs, [e.value for e in est], label=who, color="green", marker="hd")
        if all(np.isfinite(e.low) and np.isfinite(e.high) and e.low > 0 for e in est):
            plt.plot(xs, [e.low for e in est], color="green", marker="dot")
            plt.plot(xs, [e.high for e in est], color="green", marker="dot")
        for n, b in enumerate(rep.points[0].ratios):
            ys = [e.value / p.ratios[b][1 if late else 0] for e, p in zip(est, rep.points,
                                                                             strict=True)]
            plt.plot(xs, ys, label=SHORT[b], color=("red", "orange")[n % 2], marker="braille")
        plt.yscale("log")
        plt.xlabel(key)
        if not numeric:
            plt.xticks(xs, [_value(v) for v in values])
        out.append(plt.build())
    return "\n".join(out)


def bars(rep: Report, width: int) -> str | None:
    """For a preset of single changes: each change's early and late steps as bars."""
    import plotext as plt

    sweep = rep.sweep
    if len(sweep.designs) == 1 or not rep.points or not _plottable(rep.points):
        return None
    labels = [_changes(sweep, p.point) for p in rep.points]
    plt.clear_figure()
    plt.plotsize(width, max(10, 2 * len(labels) + 6))
    if os.environ.get("NO_COLOR"):
        plt.theme("clear")
    who = SHORT[rep.points[0].algorithm]
    plt.title(f"{who}'s steps per episode (IQM): early (episodes 1-{rep.early_episodes}) "
              f"and late (the last {rep.late_episodes})")  # fmt: skip
    plt.multiple_bar(labels, [[p.early.value for p in rep.points],
                              [p.late.value for p in rep.points]],
                     labels=["early", "late"], orientation="horizontal")  # fmt: skip
    return plt.build()


def _ratio(e: Estimate) -> str:
    if not np.isfinite(e.low):
        return f"×{e.value:.2f}"
    return f"×{e.value:.2f} [{e.low:.2f}–{e.high:.2f}]"


def sensitivity_table(rep: Report, rows: list[Sensitivity]) -> Table:
    """Each choice's options, algorithm by algorithm: the early and late IQM with their
    intervals and the ratio to the default's over the same runs."""
    sweep = rep.sweep
    e = sweep.experiment
    table = Table(
        title=f"{sweep.name}: what each choice does to the steps per episode — IQM [95 % CI] "
        f"over {e.sessions} sessions × {sweep.demo_sets} demonstration sets, and the ratio "
        "to the default's IQM over the same runs [95 % CI, paired bootstrap]",
        title_justify="left", caption=f"early: episodes 1-{rep.early_episodes}; late: the "
        f"last {rep.late_episodes} of {e.episodes}; an algorithm appears under the choices "
        "it depends on; the same seeds and demonstration sets at every option",
        caption_justify="left", box=box.SIMPLE_HEAD, pad_edge=False,
    )  # fmt: skip
    table.add_column("choice, option", justify="left", no_wrap=True)
    table.add_column("", justify="left", no_wrap=True)
    table.add_column("early: IQM [CI]\n×default [CI]", justify="right", no_wrap=True)
    table.add_column("late: IQM [CI]\n×default [CI]", justify="right", no_wrap=True)
    has_coverage = any(r.coverage is not None for r in rows)
    if has_coverage:
        table.add_column("cov-\nerage", justify="right")
    previous = None
    for r in rows:
        if r.key != previous:
            if previous is not None:
                table.add_section()
            table.add_row(Text(r.key, style="bold"))
        option = "  " + _value(r.value).lower() + (" (default)" if r.default else "")
        cells = [option, SHORT[r.algorithm]]
        for window, ratio in ((r.early, r.early_ratio), (r.late, r.late_ratio)):
            cells.append(_estimate(window) + ("" if r.default else "\n" + _ratio(ratio)))
        if has_coverage:
            cells.append("" if r.coverage is None else f"{r.coverage:.1%}")
        table.add_row(*(Text(c) for c in cells))
        previous = r.key
    return table


def print_report(console: Console, rep: Report, plots: bool = True,
                 sensitivity: list[Sensitivity] | None = None) -> None:  # fmt: skip
    if not rep.complete:
        console.print(Text(f"{rep.cells_done} of {rep.cells_total} cells stored: the points "
                           "below are those whose cells are all there"))  # fmt: skip
    if not rep.points:
        console.print("no point is complete yet")
        return
    console.print(summary_table(rep))
    if sensitivity:
        console.print(sensitivity_table(rep, sensitivity))
    if not plots:
        return
    width = max(60, min(console.width, 120))
    for late in (False, True):
        figure = heat_map(rep, late)
        if figure is not None:
            console.print(figure)
    for figure in (lines(rep, width), bars(rep, width)):
        if figure:
            console.print(Text.from_ansi(figure))


def _count(n: int, what: str) -> str:
    return f"{n:,} {what}{'' if n == 1 else 's'}"


def describe_cells(sweep: Sweep) -> str:
    cells = sweep.cells()
    by_alg = {a: sum(c.algorithm == a for c in cells) for a in sweep.experiment.algorithms}
    parts = ", ".join(f"{n} {ALGORITHMS[a]}" for a, n in by_alg.items())
    return (f"{_count(len(sweep.points), 'point')} × "
            f"{_count(sweep.demo_sets, 'demonstration set')}: "
            f"{_count(len(cells), 'cell')} ({parts})")
