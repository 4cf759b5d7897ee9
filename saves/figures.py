"""Publication figures of a session, drawn from its records with matplotlib (the
optional ``figures`` extra): Figure 3, the mean steps per episode and the middle half of
the sessions on a log axis; Figure 4, the per-episode t against HfDAQL with the dashed
critical values ±t*; Figure 5, the first episode of each algorithm on the room's plan.

    figures = publication_figures(session)      # {"fig3-learning-curves.png": b"...", ...}

Each figure comes as PNG and PDF bytes; nothing is written here (the caller writes
them atomically). The figures carry no date, so the same session gives the same PDF.
"""

from __future__ import annotations

import csv
import io
import os
import shutil
import tempfile
from collections.abc import Callable
from pathlib import Path

import numpy as np

from hfdlab.core import stats
from hfdlab.core.experiment import Results
from hfdlab.core.figures import (
    PAPER_FIRST_EPISODE,
    VISIT_BUCKETS,
    exceedance_sentence,
    fdr_sentence,
    finished_part,
    visit_buckets,
    visits,
)
from hfdlab.core.params import ALGORITHMS
from hfdlab.sim.lab import Lab

from .session import Session

EXTRA = "figures"
INSTALL = f"pip install 'hfdlab[{EXTRA}]'"
FORMATS = ("png", "pdf")
DPI = 200
# Okabe and Ito's colour-blind-safe palette, and a line style each, so that the
# algorithms also differ in grey.
COLOURS = {"q": "#D55E00", "haql": "#0072B2", "hfdaql": "#009E73"}
LINES = {"q": "-", "haql": "--", "hfdaql": "-."}
ROOM_COLOURS = {"desk": "#cdb891", "locker": "#8d8d8d", "wall": "#3a3a3a"}
OTHER_OBSTACLE = "#b0b0b0"
GOAL = "#7fcf9a"
BAND = (25, 75)  # Figure 3's band: these percentiles of the sessions' steps per episode
NAMES = {3: "fig3-learning-curves", 4: "fig4-t-statistics", 5: "fig5-first-episodes"}


class MissingExtra(RuntimeError):
    """matplotlib is not installed: the publication figures need the extra."""


def available() -> bool:
    """Whether matplotlib can be imported (the extra is installed)."""
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        return False
    return True


def publication_figures(session: Session, session_index: int = 0) -> tuple[dict[str, bytes],
                                                                            list[str]]:  # fmt: skip
    """The session's figures as {file name: bytes}, each in every FORMAT, and a note for
    each figure that could not be drawn (Figure 4 needs HfDAQL and two sessions). The
    footprints of Figure 5 are those of session `session_index` (from 0)."""
    results = session.results
    if results is None:
        raise ValueError("the session holds no results")
    shown, note = finished_part(results)
    if shown is None:
        raise ValueError(note)
    files: dict[str, bytes] = {}
    notes: list[str] = []
    drawn = {3: learning_curves(shown, note), 4: t_statistics(shown, note),
             5: first_episodes(session.lab, results, session_index)}  # fmt: skip
    for number, figure in drawn.items():
        if figure is None:
            notes.append(f"Figure {number} needs HfDAQL and at least 2 sessions: not drawn")
            continue
        for fmt in FORMATS:
            files[f"{NAMES[number]}.{fmt}"] = render(figure, fmt)
    return files, notes


# -- drawing --------------------------------------------------------------------------------


def _new_figure(width: float, height: float):
    """A figure of its own (no pyplot: no global state, no window, any thread)."""
    try:
        from matplotlib.figure import Figure
    except ImportError:
        raise MissingExtra(f"the publication figures need matplotlib: {INSTALL}") from None
    return Figure(figsize=(width, height), layout="constrained")


def figure_of(number: int, lab: Lab, results: Results, session_index: int = 0):
    """Figure 3, 4 or 5 of `results` (the part that can be shown), or None if it cannot
    be drawn (Figure 4 without HfDAQL or with one session)."""
    shown, note = finished_part(results)
    if shown is None:
        return None
    if number == 3:
        return learning_curves(shown, note)
    if number == 4:
        return t_statistics(shown, note)
    return first_episodes(lab, results, session_index)


def render(figure, fmt: str) -> bytes:
    """A figure as the bytes of a `fmt` file (png, pdf)."""
    out = io.BytesIO()
    metadata = {"CreationDate": None} if fmt == "pdf" else {}
    figure.savefig(out, format=fmt, dpi=DPI, metadata=metadata)
    return out.getvalue()


def _thousands(axis) -> None:
    from matplotlib.ticker import FuncFormatter

    axis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:,.0f}"))


def _episode_axis(ax, episodes: int) -> None:
    from matplotlib.ticker import MaxNLocator

    ax.set_xlim(1, max(episodes, 2))
    ax.xaxis.set_major_locator(MaxNLocator(nbins=6, steps=[1, 2, 5, 10], integer=True))
    _thousands(ax.xaxis)
    ax.set_xlabel("episode")


def learning_curves(results, note: str = ""):
    """Figure 3: the mean steps per episode over sessions, and the band from the first
    to the third quartile of the sessions, log y."""
    from matplotlib.patches import Patch

    exp = results.experiment
    steps = results.field("steps")
    fig = _new_figure(7.0, 4.2)
    ax = fig.add_subplot()
    x = np.arange(1, exp.episodes + 1)
    handles = []
    for a, name in enumerate(exp.algorithms):
        colour = COLOURS[name]
        if exp.sessions > 1:
            low, high = np.percentile(steps[a], BAND, axis=0)
            ax.fill_between(x, low, high, color=colour, alpha=0.18, linewidth=0)
        (line,) = ax.plot(x, steps[a].mean(axis=0), color=colour, linestyle=LINES[name],
                          linewidth=1.3, label=ALGORITHMS[name])  # fmt: skip
        handles.append(line)
    if exp.sessions > 1:
        handles.append(Patch(color="0.5", alpha=0.3, label="middle half of the sessions"))
    ax.set_yscale("log")
    _thousands(ax.yaxis)
    ax.set_ylabel(f"steps per episode (mean of {exp.sessions} sessions, log scale)")
    _episode_axis(ax, exp.episodes)
    ax.grid(True, which="major", color="0.9", linewidth=0.6)
    ax.set_axisbelow(True)
    fig.legend(handles=handles, loc="outside lower center", ncols=len(handles), frameon=False,
               fontsize=8.5)  # fmt: skip
    fig.suptitle("Figure 3: steps to the goal per episode" + (f" ({note})" if note else ""),
                 fontsize=10)  # fmt: skip
    return fig


def t_statistics(results, note: str = "", test: str = stats.DEFAULT_TEST):
    """Figure 4: the per-episode t (`test`, core.stats' paired t by default) of each
    algorithm against HfDAQL, with the two-sided 5% critical values ±t* dashed; None
    when there is nothing to test."""
    curves = stats.t_curves(results, test)
    if not curves:
        return None
    exp = results.experiment
    crit, df = stats.critical_line(results, test)
    fig = _new_figure(7.0, 4.2)
    ax = fig.add_subplot()
    x = np.arange(1, exp.episodes + 1)
    finite = np.concatenate([t[np.isfinite(t)] for t in curves.values()])
    cap = max(float(np.abs(finite).max()) if finite.size else 0.0, crit)
    handles = []
    for name, t in curves.items():
        y = np.clip(t, -cap, cap)  # ±inf where both groups are constant and differ
        (line,) = ax.plot(x, y, color=COLOURS[name], linestyle=LINES[name], linewidth=1.1,
                          label=f"{ALGORITHMS[name]} against HfDAQL")  # fmt: skip
        handles.append(line)
    label = f"±t* = {crit:.2f} (df {df:g}, 5%, two-sided)"
    for sign in (1, -1):  # dashed like the paper's, over the data
        guide = ax.axhline(sign * crit, color="black", linestyle=(0, (5, 3)), linewidth=1.1,
                           zorder=5, label=label)  # fmt: skip
    handles.append(guide)
    ax.axhline(0, color="0.6", linewidth=0.6, zorder=1)
    from matplotlib.ticker import MaxNLocator

    ax.yaxis.set_major_locator(MaxNLocator(nbins=8, integer=True))
    ax.set_ylabel("t  (> 0: HfDAQL needs fewer steps)")
    _episode_axis(ax, exp.episodes)
    fig.legend(handles=handles, loc="outside lower center", ncols=len(handles), frameon=False,
               fontsize=8.5)  # fmt: skip
    fig.suptitle(f"Figure 4: {stats.TESTS[test]} against HfDAQL per episode" +
                 (f" ({note})" if note else ""), fontsize=10)  # fmt: skip
    ax.set_title(exceedance_sentence(curves, crit, exp.episodes) + "; " +
                 fdr_sentence(results, test), fontsize=8.5)  # fmt: skip
    return fig


def first_episodes(lab: Lab, results: Results, session_index: int = 0):
    """Figure 5: each algorithm's first episode of one session on the room's plan: the
    cells it acted in, on one common scale of visits, its path, start and end."""
    from matplotlib.colors import BoundaryNorm, ListedColormap
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch, Rectangle

    exp = results.experiment
    room = lab.map
    n = len(exp.algorithms)
    fig = _new_figure(3.3 * n + 0.6, 3.3)
    axes = fig.subplots(1, n, squeeze=False)[0]
    cmap = ListedColormap(_visit_colours(len(VISIT_BUCKETS)))
    norm = BoundaryNorm(np.arange(-0.5, len(VISIT_BUCKETS)), cmap.N)
    edges_x = np.arange(lab.nx + 1) * lab.cell
    edges_y = np.arange(lab.ny + 1) * lab.cell
    mesh = None
    seconds = results.field("robot_seconds")
    for a, (ax, name) in enumerate(zip(axes, exp.algorithms, strict=True)):
        ax.set_aspect("equal")
        ax.set_xlim(0, room.width)
        ax.set_ylim(0, room.height)
        ax.set_xticks([])
        ax.set_yticks([])
        for spine in ax.spines.values():
            spine.set_linewidth(2.0)  # the room's walls
        goal = room.goal
        ax.add_patch(Rectangle((goal.x0, goal.y0), goal.x1 - goal.x0, goal.y1 - goal.y0,
                               facecolor=GOAL, edgecolor="none", zorder=1))  # fmt: skip
        for rect in room.obstacles:
            ax.add_patch(Rectangle((rect.x0, rect.y0), rect.x1 - rect.x0, rect.y1 - rect.y0,
                                   facecolor=ROOM_COLOURS.get(rect.kind, OTHER_OBSTACLE),
                                   edgecolor="0.25", linewidth=0.5, zorder=3))  # fmt: skip
        path = results.paths.get((a, session_index))
        if path is None or int(results.done[a, session_index]) == 0:
            ax.set_title(f"{ALGORITHMS[name]}\nits first episode did not run", fontsize=9)
            continue
        buckets = visit_buckets(visits(lab, path)).astype(np.float64)
        mesh = ax.pcolormesh(edges_x, edges_y, np.ma.masked_less(buckets, 0), cmap=cmap,
                             norm=norm, zorder=2)  # fmt: skip
        ax.plot(path[:, 0], path[:, 1], color="black", linewidth=0.4, alpha=0.5, zorder=4)
        ax.plot(*path[0, :2], marker="o", markersize=6, markerfacecolor="white",
                markeredgecolor="black", zorder=6)  # fmt: skip
        ax.plot(*path[-1, :2], marker="X", markersize=7, markerfacecolor="black",
                markeredgecolor="white", zorder=6)  # fmt: skip
        steps = len(path) - 1
        time = stats.format_duration(float(seconds[a, session_index, 0]))
        cut = ", cut" if results.field("truncated")[a, session_index, 0] else ""
        ax.set_title(f"{ALGORITHMS[name]}\n{steps:,} steps, {time}{cut} "
                     f"(paper {PAPER_FIRST_EPISODE[name]})", fontsize=9)  # fmt: skip
    if mesh is not None:
        bar = fig.colorbar(mesh, ax=list(axes), ticks=range(len(VISIT_BUCKETS)), shrink=0.8,
                           pad=0.02)  # fmt: skip
        bar.ax.set_yticklabels(VISIT_BUCKETS)
        bar.set_label("visits (actions taken in the cell)", fontsize=8.5)
    kinds = sorted({r.kind for r in room.obstacles})
    handles = [
        Line2D([], [], marker="o", linestyle="", markerfacecolor="white",
               markeredgecolor="black", label="start"),
        Line2D([], [], marker="X", linestyle="", color="black", markeredgecolor="white",
               label="end"),
        Patch(facecolor=GOAL, label="goal"),
        *(Patch(facecolor=ROOM_COLOURS.get(k, OTHER_OBSTACLE), edgecolor="0.25",
                label=k or "obstacle") for k in kinds),
    ]  # fmt: skip
    fig.legend(handles=handles, loc="outside lower center", ncols=len(handles),
               frameon=False, fontsize=8.5)  # fmt: skip
    fig.suptitle(f"Figure 5: the first episode of session {session_index + 1} "
                 f"of {exp.sessions}", fontsize=10)  # fmt: skip
    return fig


def _visit_colours(n: int) -> list:
    """n steps of viridis, light (1 visit) to dark (many): readable on white, in grey
    and with the common forms of colour blindness."""
    from matplotlib import colormaps

    ramp = colormaps["viridis_r"]
    return [ramp(0.08 + 0.84 * b / (n - 1)) for b in range(n)]


def summary_csv(results) -> str:
    """The summary table of `hfdlab train` as numbers: per algorithm, steps of episode
    1, mean steps of the first 10 and of the last 50 episodes, robot seconds of
    episode 1 (means over sessions), truncated episodes, HfDAQL's coverage."""
    shown, _ = finished_part(results)
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow(("algorithm", "label", "first_steps", "early_steps", "late_steps",
                     "first_robot_seconds", "truncated", "coverage"))  # fmt: skip
    for row in stats.summary(shown):
        writer.writerow((row.algorithm, row.label, repr(row.first_steps), repr(row.early_steps),
                         repr(row.late_steps), repr(row.first_seconds), row.truncated,
                         "" if row.coverage is None else repr(row.coverage)))  # fmt: skip
    return out.getvalue()


# -- writing ---------------------------------------------------------------------------------


class FolderError(ValueError):
    """A folder that the figures cannot be written into; the message names it."""


def write_folder(folder: str | Path, files: Callable[[], dict[str, bytes]]) -> list[Path]:
    """Make the files (`files()`, called once the folder is known to be writable) and put
    them into `folder`, creating it if its parent exists. They are written into a
    temporary folder first and moved in when all are there, each by a rename, so a
    failure leaves the folder as it was and no file is ever half-written."""
    folder = Path(folder)
    if folder.exists() and not folder.is_dir():
        raise FolderError(f"{folder}: not a folder")
    new = not folder.exists()
    home = folder.parent if new else folder
    if new and not home.is_dir():
        raise FolderError(f"{folder}: its parent folder {home} does not exist")
    try:
        scratch = Path(tempfile.mkdtemp(dir=home, prefix=".hfdlab-figures-"))
    except OSError as exc:
        raise FolderError(f"{folder}: cannot write there ({exc.strerror or exc})") from None
    try:
        if new:  # mkdtemp makes it private; the folder gets what a new folder gets
            mask = os.umask(0)
            os.umask(mask)
            os.chmod(scratch, 0o777 & ~mask)
        made = files()
        for name, data in made.items():
            (scratch / name).write_bytes(data)
        if new:
            os.rename(scratch, folder)
            return [folder / name for name in made]
        for name in made:
            os.replace(scratch / name, folder / name)
        return [folder / name for name in made]
    except OSError as exc:
        raise FolderError(f"{folder}: cannot write there ({exc.strerror or exc})") from None
    finally:
        shutil.rmtree(scratch, ignore_errors=True)
