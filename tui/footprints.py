"""Figure 5 as lines of text: the first episode of each algorithm on the room, side by
side when the width allows it (one character a cell), else one under the other (two
characters a cell where they fit), each on the same scale of visits, its start and
end marked, its steps and robot time beside the paper's on its frame.

    episodes = first_episodes(results, session=0)
    strips = draw(lab, episodes, width=120)               # the whole figure
    strips = draw(lab, episodes, width=120, step=40)      # the first 40 actions of each

The figure is plain strips (no widget), so the screen, the export and the tests
draw the same thing.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from rich.segment import Segment
from rich.style import Style
from textual.strip import Strip

from hfdlab.core import stats
from hfdlab.core.experiment import Results
from hfdlab.core.figures import PAPER_FIRST_EPISODE, VISIT_BUCKETS, visit_buckets, visits
from hfdlab.core.params import ALGORITHMS
from hfdlab.sim.lab import Lab
from hfdlab.sim.vocabulary import CellKind, cell_kinds

from . import glyphs

FRAME = Style(dim=True)
TITLE = Style(bold=True)
GAP = 1  # columns between panels side by side


@dataclass(frozen=True)
class Episode:
    """One algorithm's first episode as Figure 5 shows it."""

    algorithm: str
    path: np.ndarray | None  # (actions + 1, 3) poses x, y, k; None: it did not run
    seconds: float  # robot time of the whole episode
    truncated: bool

    @property
    def steps(self) -> int:
        return 0 if self.path is None else len(self.path) - 1


def first_episodes(results: Results, session: int) -> list[Episode]:
    """The first episode of every algorithm in `session` (from 0)."""
    seconds = results.field("robot_seconds")
    cut = results.field("truncated")
    out = []
    for a, name in enumerate(results.experiment.algorithms):
        ran = int(results.done[a, session]) > 0
        path = results.paths.get((a, session)) if ran else None
        out.append(Episode(name, path, float(seconds[a, session, 0]) if ran else 0.0,
                           bool(cut[a, session, 0]) if ran else False))  # fmt: skip
    return out


@dataclass(frozen=True)
class Layout:
    """How the panels are arranged: side by side or stacked, characters per cell,
    and whether the side walls are drawn."""

    side_by_side: bool
    cell: int  # characters per cell: 1 or 2
    walls: bool
    gap: int = 0  # columns between panels side by side

    def panel_width(self, nx: int) -> int:
        return nx * self.cell + (2 if self.walls else 0)


def layout(width: int, panels: int, nx: int) -> Layout:
    """Side by side, with walls if they fit, at one character a cell when `panels`
    rooms fit in `width`; else stacked, two characters a cell if they fit."""
    gaps = GAP * (panels - 1)
    if panels * (nx + 2) + gaps <= width:
        return Layout(True, 1, True, GAP)
    if panels * nx + gaps <= width:
        return Layout(True, 1, False, GAP)
    if panels * nx <= width:
        return Layout(True, 1, False)
    if 2 * nx + 2 <= width:
        return Layout(False, 2, True)
    if 2 * nx <= width:
        return Layout(False, 2, False)
    return Layout(False, 1, nx + 2 <= width)


def draw(lab: Lab, episodes: list[Episode], width: int, step: int | None = None) -> list[Strip]:
    """The figure `width` columns wide (at least one room; wider content is cut by the
    host): a panel per episode, then the legend. With `step`, each episode is drawn
    up to its `step`-th action, the robot where it was then."""
    shape = layout(width, len(episodes), lab.nx)
    panels = [_panel(lab, e, shape, step) for e in episodes]
    lines: list[Strip] = []
    if shape.side_by_side:
        gap = Strip.blank(shape.gap)
        for rows in zip(*panels, strict=True):
            parts = []
            for n, row in enumerate(rows):
                if n and shape.gap:
                    parts.append(gap)
                parts.append(row)
            lines.append(Strip.join(parts))
    else:
        for n, panel in enumerate(panels):
            if n:
                lines.append(Strip.blank(1))
            lines.extend(panel)
    lines.extend(_legend(width))
    return lines


def height(lab: Lab, panels: int, width: int) -> int:
    """How many lines `draw` gives."""
    shape = layout(width, panels, lab.nx)
    panel = lab.ny + 2
    body = panel if shape.side_by_side else panels * panel + panels - 1
    return body + len(_legend(width))


# -- one panel ------------------------------------------------------------------------------


def _panel(lab: Lab, episode: Episode, shape: Layout, step: int | None) -> list[Strip]:
    """The room with the episode on it, framed; the frame carries the titles."""
    inner = lab.nx * shape.cell
    path = episode.path
    name = ALGORITHMS[episode.algorithm]
    paper = PAPER_FIRST_EPISODE.get(episode.algorithm, "")
    if path is None:
        top, bottom = f"{name}: did not run", ""
        buckets = np.full((lab.ny, lab.nx), -1)
        marks: dict[tuple[int, int], tuple[str, Style]] = {}
    else:
        shown = episode.steps if step is None else min(step, episode.steps)
        buckets = visit_buckets(visits(lab, path[: shown + 1]))
        if step is None:
            top = f"{name}: {episode.steps:,} steps" + (", cut" if episode.truncated else "")
        else:
            top = f"{name}: step {shown:,} of {episode.steps:,}"
        time = stats.format_duration(episode.seconds)
        bottom = _fit([f"{time} robot time, paper {paper}", f"{time}, paper {paper}",
                       f"{time} ({paper})"], inner - 2)  # fmt: skip
        marks = {}
        x, y, k = path[0]
        marks[lab.cell_of(float(x), float(y))] = (glyphs.arrow(float(k) * math.pi / 8),
                                                  glyphs.ROBOT)  # fmt: skip
        x, y, k = path[shown]
        if step is None or shown == episode.steps:
            marks[lab.cell_of(float(x), float(y))] = glyphs.FOOTPRINT_END
        else:
            marks[lab.cell_of(float(x), float(y))] = (glyphs.arrow(float(k) * math.pi / 8),
                                                      glyphs.ROBOT)  # fmt: skip
    kinds = cell_kinds(lab.map.cell_kinds(), lab.free, lab.reachable)
    rows = [_rule("┌", "┐", top, inner, shape.walls, TITLE)]
    for j in range(lab.ny - 1, -1, -1):  # north up
        segments = [Segment("│", FRAME)] if shape.walls else []
        for i in range(lab.nx):
            segments.append(_cell(lab, kinds, buckets, marks, i, j, shape.cell))
        if shape.walls:
            segments.append(Segment("│", FRAME))
        rows.append(Strip(segments).simplify())
    rows.append(_rule("└", "┘", bottom, inner, shape.walls, Style()))
    return rows


def _fit(texts: list[str], width: int) -> str:
    """The first of `texts` that fits in `width`, else the last cut to fit."""
    for text in texts:
        if len(text) <= width:
            return text
    return texts[-1][: max(width, 0)]


def _rule(left: str, right: str, text: str, inner: int, walls: bool, style: Style) -> Strip:
    """A frame's top or bottom line with `text` set in it; without side walls the
    corners stand on the room's first and last cells."""
    width = inner + (2 if walls else 0)
    text = _fit([text], width - 4)
    label = f" {text} " if text else ""
    line = left + "─" + label + "─" * max(width - 3 - len(label), 0) + right
    line = line[:width]
    head = len(left) + 1
    return Strip([Segment(line[:head], FRAME), Segment(label, style),
                  Segment(line[head + len(label):], FRAME)], width)  # fmt: skip


def _cell(lab: Lab, kinds, buckets, marks, i: int, j: int, width: int) -> Segment:
    mark = marks.get((i, j))
    b = int(buckets[j, i])
    if b >= 0:
        text, style = glyphs.VISIT_GLYPHS[b] * width, glyphs.VISIT_STYLES[b]
    else:
        look, style = glyphs.ROOM[kinds[j][i]]
        text = look[:width]
    if mark is not None:
        text = mark[0] + text[1:]
        style = mark[1]
    return Segment(text, style)


# -- the legend -----------------------------------------------------------------------------


def _legend(width: int) -> list[Strip]:
    """What the glyphs mean, in as many lines as `width` needs; an entry is never split."""
    entries: list[list[tuple[str, Style]]] = []
    scale = [("visits", TITLE)]
    for b, label in enumerate(VISIT_BUCKETS):
        scale += [(" ", Style()), (glyphs.VISIT_GLYPHS[b], glyphs.VISIT_STYLES[b]),
                  (label.replace(" ", ""), Style())]  # fmt: skip
    scale.append((" (actions in a cell)", Style(italic=True)))
    entries.append(scale)
    entries.append([(glyphs.ARROWS[0], glyphs.ROBOT), (" start", Style())])
    entries.append([glyphs.FOOTPRINT_END, (" end", Style())])
    for kind in (CellKind.DESK, CellKind.LOCKER, CellKind.GOAL, CellKind.FREE):
        look, style = glyphs.ROOM[kind]
        entries.append([(look[0], style), (f" {kind}", Style())])
    return _lines(entries, width)


def _lines(entries: list[list[tuple[str, Style]]], width: int) -> list[Strip]:
    """Legend entries packed into lines of `width`, two spaces apart; none is split."""
    lines, current, used = [], [], 0
    for entry in entries:
        size = sum(len(t) for t, _ in entry)
        if used and used + 2 + size > width:
            lines.append(Strip([Segment(t, s) for t, s in current]))
            current, used = [], 0
        if used:
            current.append(("  ", Style()))
            used += 2
        current.extend(entry)
        used += size
    if current:
        lines.append(Strip([Segment(t, s) for t, s in current]))
    return lines


# -- the three paths on one map -------------------------------------------------------------
#
# Where three rooms do not fit side by side (the lesson open at 120 columns), the
# first episodes are drawn on one room: each path its own shape (glyphs.PATH_GLYPHS),
# a cell two paths share both shapes, all three a "3"; so the class compares the
# paths without scrolling from one room to the next.


def path_cells(lab: Lab, path: np.ndarray) -> set[tuple[int, int]]:
    """The cells (i, j) the robot stood in along `path`, its last pose included."""
    i = np.clip(np.floor(path[:, 0] / lab.cell).astype(np.int64), 0, lab.nx - 1)
    j = np.clip(np.floor(path[:, 1] / lab.cell).astype(np.int64), 0, lab.ny - 1)
    return set(zip(i.tolist(), j.tolist(), strict=True))


def one_map_cell(width: int, nx: int) -> int:
    """Characters a cell on the one map `width` columns wide: 2 (square) if they fit."""
    return 2 if 2 * nx <= width else 1


def prefers_one_map(width: int, panels: int, nx: int) -> bool:
    """Whether the one map reads better than a room each in `width` (when a room each
    cannot be paged through: the lesson open): the rooms do not fit side by side and
    the map has square cells (two characters)."""
    return not layout(width, panels, nx).side_by_side and one_map_cell(width, nx) == 2


def draw_one_map(lab: Lab, episodes: list[Episode], width: int,
                 step: int | None = None) -> list[Strip]:  # fmt: skip
    """Every episode's path on one room `width` columns wide, then a legend naming each
    algorithm's glyph with its steps and robot time. With `step`, each path is drawn up
    to its `step`-th action, the robots where they were then (in reverse video)."""
    cell = one_map_cell(width, lab.nx)
    walls = lab.nx * cell + 2 <= width
    inner = lab.nx * cell
    owners: dict[tuple[int, int], list[int]] = {}
    ends: set[tuple[int, int]] = set()
    for n, e in enumerate(episodes):
        if e.path is None:
            continue
        shown = e.steps if step is None else min(step, e.steps)
        for c in path_cells(lab, e.path[: shown + 1]):
            owners.setdefault(c, []).append(n)
        for x, y, _ in (e.path[0], e.path[shown]):
            ends.add(lab.cell_of(float(x), float(y)))
    paper = " · ".join(f"{_short(e.algorithm)} {PAPER_FIRST_EPISODE.get(e.algorithm, '')}"
                       for e in episodes)  # fmt: skip
    # The legend's times are robot time: the bottom line says so, beside the paper's.
    bottom = _fit([f"robot time; the paper's: {paper}", f"paper: {paper}", paper], inner - 2)
    kinds = cell_kinds(lab.map.cell_kinds(), lab.free, lab.reachable)
    none = np.full((lab.ny, lab.nx), -1)
    # The legend on top, where it stays in view when the room is scrolled; no title
    # (the tab names the figure): room and legend fit the 32 rows the lesson leaves.
    rows = _one_map_legend(episodes, width, cell, step)
    if walls:
        rows.append(_rule("┌", "┐", "", inner, walls, TITLE))
    for j in range(lab.ny - 1, -1, -1):  # north up
        segments = [Segment("│", FRAME)] if walls else []
        for i in range(lab.nx):
            mine = owners.get((i, j))
            if mine is None:
                segments.append(_cell(lab, kinds, none, {}, i, j, cell))
            else:
                segments.extend(_path_cell(mine, cell, (i, j) in ends))
        if walls:
            segments.append(Segment("│", FRAME))
        rows.append(Strip(segments).simplify())
    rows.append(_rule("└", "┘", bottom, inner, walls, Style()))
    return rows


def one_map_height(lab: Lab, episodes: list[Episode], width: int) -> int:
    """How many lines `draw_one_map` gives."""
    cell = one_map_cell(width, lab.nx)
    walls = lab.nx * cell + 2 <= width
    return lab.ny + 1 + walls + len(_one_map_legend(episodes, width, cell, None))


def read_one_map(lab: Lab, lines: list[str], width: int) -> dict[tuple[int, int], set[int]]:
    """What the one map's text (`draw_one_map`'s lines) says: for each cell a path
    marks, the indices of the episodes whose paths it names; {-2} for "two paths" at
    one character a cell (the inverse of the drawing, for whoever reads it)."""
    cell = one_map_cell(width, lab.nx)
    walls = lab.nx * cell + 2 <= width
    top = len(lines) - lab.ny - 1  # the room's first line: above it the legend and rule
    out: dict[tuple[int, int], set[int]] = {}
    for row, line in enumerate(lines[top: top + lab.ny]):
        j = lab.ny - 1 - row
        for i in range(lab.nx):
            text = line[walls + i * cell: walls + (i + 1) * cell]
            if text[:1] == glyphs.PATHS_THREE[0]:
                out[(i, j)] = {0, 1, 2}
            elif text[:1] == glyphs.PATHS_TWO[0]:
                out[(i, j)] = {-2}  # two paths, which two not said at one character a cell
            else:
                named = {glyphs.PATH_GLYPHS.index(c) for c in text if c in glyphs.PATH_GLYPHS}
                if named:
                    out[(i, j)] = named
    return out


def _short(name: str) -> str:
    return {"q": "Q", "haql": "HAQL", "hfdaql": "HfDAQL"}.get(name, name)


def _path_cell(mine: list[int], cell: int, end: bool) -> list[Segment]:
    """A cell on one or more paths: their shapes, or how many they are."""
    def look(style: Style) -> Style:
        return style + glyphs.PATH_ENDS if end else style

    if len(mine) == 1:
        n = mine[0]
        return [Segment(glyphs.PATH_GLYPHS[n] * cell, look(glyphs.PATH_STYLES[n]))]
    if len(mine) == 2 and cell == 2:
        return [Segment(glyphs.PATH_GLYPHS[n], look(glyphs.PATH_STYLES[n])) for n in mine]
    text, style = glyphs.PATHS_TWO if len(mine) == 2 else glyphs.PATHS_THREE
    return [Segment(text * cell, look(style))]


def _one_map_legend(episodes: list[Episode], width: int, cell: int,
                    step: int | None) -> list[Strip]:  # fmt: skip
    """Each algorithm's glyph, steps and robot time; then what shared cells look like."""
    entries: list[list[tuple[str, Style]]] = []
    for n, e in enumerate(episodes):
        name = ALGORITHMS[e.algorithm]
        if e.path is None:
            said = "did not run"
        else:
            steps = f"{e.steps:,} steps" + (", cut" if e.truncated else "")
            if step is not None:
                steps = f"step {min(step, e.steps):,} of {e.steps:,}"
            said = f"{steps}, {stats.format_duration(e.seconds)}"
            if cell == 1:  # the bottom line is too short to say it is robot time
                said += " robot time"
        entries.append([(glyphs.PATH_GLYPHS[n] * cell, glyphs.PATH_STYLES[n]),
                        (f" {name} {said}", Style())])  # fmt: skip
    if cell == 2:
        two = [(glyphs.PATH_GLYPHS[0], glyphs.PATH_STYLES[0]),
               (glyphs.PATH_GLYPHS[1], glyphs.PATH_STYLES[1]), (" two paths", Style())]
    else:
        two = [glyphs.PATHS_TWO, (" two paths", Style())]
    entries.append(two)
    entries.append([(glyphs.PATHS_THREE[0] * cell, glyphs.PATHS_THREE[1]), (" all three", Style())])
    entries.append([(" " * cell, glyphs.PATH_ENDS),
                    (" start, end" if step is None else " start, robots", Style())])
    return _lines(entries, width)
