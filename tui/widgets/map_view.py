"""The lab as a Line-API widget: one cached Strip per grid row, north up, two
characters per cell; only the cells that change are re-rendered and refreshed.

Layers, top first: the robot, sonar rays, the trail being recorded, recorded
trails, marks (one glyph a cell: the greedy policy's arrows), an overlay (two
characters a cell, given whole: the inspector's), the heat map (of H, of V or of
visits), the room. The app sets them (attributes down); a click
on a cell is posted up as :class:`LabMap.CellClicked`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from rich.segment import Segment
from rich.style import Style
from textual import events
from textual.geometry import Region, Size, Spacing
from textual.message import Message
from textual.scroll_view import ScrollView
from textual.strip import Strip

from hfdlab.sim.maps import Map
from hfdlab.sim.vocabulary import cell_kind

from .. import glyphs
from ..glyphs import CELL_WIDTH

Cell = tuple[int, int]  # (i, j): column, row (row 0 is the south wall's side)


def _over(top: Style, heat: Style | None) -> Style:
    """A glyph's colour over the heat map's background."""
    if heat is None:
        return top
    return heat + Style(color=top.color, bold=top.bold)


@dataclass(frozen=True)
class Robot:
    """Where to draw the robot: its continuous pose and whether it flashes."""

    x: float
    y: float
    theta: float
    flash: bool = False


class LabMap(ScrollView, can_focus=False):
    """The room's grid with the robot, its sonar rays, trails and the heat map."""

    @dataclass
    class CellClicked(Message):
        """The user clicked the cell (i, j)."""

        i: int
        j: int

    def __init__(self, room: Map, **kwargs):
        super().__init__(**kwargs)
        self.room = room
        self.nx, self.ny, self.cell = room.columns, room.rows, room.cell
        self._kinds = room.cell_kinds()
        self._free: np.ndarray | None = None  # (ny, nx) bool, once the lab is ready
        self._reachable: np.ndarray | None = None
        self._robot: Robot | None = None
        self._robot_cell: tuple[int, int, int] | None = None  # (i, j, half)
        self._rays: dict[Cell, tuple[str, Style]] = {}
        self._trail: set[Cell] = set()
        self._trails: dict[Cell, int] = {}  # cell -> index of the latest trail through it
        self._marks: dict[Cell, tuple[str, Style]] = {}
        self._cursor: Cell | None = None  # a selected cell, drawn in reverse
        self._heat: np.ndarray | None = None  # (ny, nx) bucket, -1 where H = 0
        self.heat_values: np.ndarray | None = None  # (ny, nx) the values shown
        self._look = glyphs.HEAT  # the heat map's glyphs and styles
        self._overlay: dict[Cell, tuple[str, Style]] = {}
        self._strips: dict[int, Strip] = {}  # grid row j -> its rendered strip
        self.follow = True  # keep the robot in view when it moves
        self.virtual_size = Size(self.nx * CELL_WIDTH, self.ny)

    # -- what the app sets ------------------------------------------------------------

    def show_room(self, room: Map) -> None:
        """Another room (a session opened on another map): every layer is cleared until
        it is set again."""
        self.room = room
        self.nx, self.ny, self.cell = room.columns, room.rows, room.cell
        self._kinds = room.cell_kinds()
        self._free = self._reachable = None
        self._robot, self._robot_cell = None, None
        self._rays, self._trail, self._trails, self._marks = {}, set(), {}, {}
        self._overlay = {}
        self._cursor = None
        self._heat, self.heat_values = None, None
        self.virtual_size = Size(self.nx * CELL_WIDTH, self.ny)
        self._strips.clear()
        self.refresh(layout=True)

    def show_lab(self, free: np.ndarray, reachable: np.ndarray) -> None:
        """The free cells (where the robot fits) and those from which the goal is reached."""
        self._free, self._reachable = free, reachable
        self._invalidate_all()

    def show_robot(self, robot: Robot | None) -> None:
        self._robot = robot
        where = None
        if robot is not None:
            i, j = self._cell_of(robot.x, robot.y)
            half = min(max(math.floor(robot.x / self.cell * CELL_WIDTH) - i * CELL_WIDTH, 0),
                       CELL_WIDTH - 1)  # fmt: skip
            where = (i, j, half)
        old = self._robot_cell
        self._robot_cell = where
        self._touch({c[:2] for c in (old, where) if c is not None})
        if robot is not None and self.follow:
            self._scroll_to_cell(where[0], where[1])

    def show_rays(self, rays: list[tuple[float, float, float, float, bool]] | None) -> None:
        """Sonar rays as segments (x0, y0, x1, y1, hit), or None to hide them."""
        cells: dict[Cell, tuple[str, Style]] = {}
        for x0, y0, x1, y1, hit in rays or ():
            length = math.hypot(x1 - x0, y1 - y0)
            glyph = glyphs.ray_glyph(x1 - x0, y1 - y0)
            steps = max(1, math.ceil(length / (self.cell / 4)))
            for n in range(steps + 1):
                c = self._cell_of(x0 + (x1 - x0) * n / steps, y0 + (y1 - y0) * n / steps)
                cells.setdefault(c, (glyph, glyphs.RAY))
            if hit:
                cells[self._cell_of(x1, y1)] = glyphs.RAY_HIT
        old = self._rays
        self._rays = cells
        self._touch({c for c in old.keys() | cells.keys() if old.get(c) != cells.get(c)})

    def show_trail(self, poses: list[tuple[float, float]]) -> None:
        """The trail of the demonstration being recorded (its poses' x, y)."""
        cells = self._path_cells(poses)
        old = self._trail
        self._trail = cells
        self._touch(old ^ cells)

    def show_trails(self, trails: list[np.ndarray]) -> None:
        """The recorded demonstrations' trails: one (n, ≥2) array of poses each."""
        cells: dict[Cell, int] = {}
        for n, poses in enumerate(trails):
            for c in self._path_cells(poses[:, :2].tolist()):
                cells[c] = n
        old = self._trails
        self._trails = cells
        self._touch({c for c in old.keys() | cells.keys() if old.get(c) != cells.get(c)})

    def show_marks(self, marks: dict[Cell, tuple[str, Style]] | None) -> None:
        """One glyph (and its style) in the first half of each of these cells, such as
        the greedy policy's arrows; None hides them."""
        cells = dict(marks or {})
        old = self._marks
        self._marks = cells
        self._touch({c for c in old.keys() | cells.keys() if old.get(c) != cells.get(c)})

    def show_overlay(self, cells: dict[Cell, tuple[str, Style]] | None) -> None:
        """Two characters and their style for each of these cells, over the heat map and
        the room (the inspector's H, V, policy, ... at one heading); None hides them."""
        cells = dict(cells or {})
        old = self._overlay
        self._overlay = cells
        self._touch({c for c in old.keys() | cells.keys() if old.get(c) != cells.get(c)})

    @property
    def overlay_cells(self) -> dict[Cell, tuple[str, Style]]:
        """What the overlay paints, cell by cell (a copy)."""
        return dict(self._overlay)

    def show_cursor(self, cell: Cell | None) -> None:
        """A selected cell (i, j), drawn in reverse over every layer; None: none."""
        old, self._cursor = self._cursor, cell
        self._touch({c for c in (old, cell) if c is not None})
        if cell is not None and self.follow:
            self._scroll_to_cell(*cell)

    def show_heat(self, values: np.ndarray | None, eta: float,
                  look: tuple = glyphs.HEAT) -> None:  # fmt: skip
        """The heat map of per-cell values (ny, nx) in buckets by halvings of `eta`, drawn
        with `look` (glyphs.HEAT for H, glyphs.VALUE for V), or None to hide it."""
        self.heat_values = values
        if look is not self._look:
            self._look = look
            self._strips.clear()
            self.refresh()
        if values is None:
            heat = None
        else:
            heat = np.full(values.shape, -1, dtype=np.int64)
            for (j, i), v in np.ndenumerate(values):
                heat[j, i] = glyphs.heat_bucket(float(v), eta)
        old, self._heat = self._heat, heat
        if old is None and heat is None:
            return
        if old is None or heat is None:
            self._invalidate_all()
            return
        changed = np.argwhere(old != heat)
        self._touch({(int(i), int(j)) for j, i in changed})

    # -- the Line API -----------------------------------------------------------------

    def render_line(self, y: int) -> Strip:
        scroll_x, scroll_y = self.scroll_offset
        row = y + scroll_y
        if not 0 <= row < self.ny:
            return Strip.blank(self.size.width, self.rich_style)
        j = self.ny - 1 - row
        strip = self._strips.get(j)
        if strip is None:
            strip = self._strips[j] = self._render_row(j)
        return strip.crop_extend(scroll_x, scroll_x + self.size.width, self.rich_style)

    def _render_row(self, j: int) -> Strip:
        segments: list[Segment] = []
        text, style = "", None
        for i in range(self.nx):
            for t, s in self._cell_look(i, j):
                if s == style:
                    text += t
                else:
                    if text:
                        segments.append(Segment(text, style))
                    text, style = t, s
        segments.append(Segment(text, style))
        return Strip(segments, self.nx * CELL_WIDTH)

    def _cell_look(self, i: int, j: int) -> list[tuple[str, Style]]:
        """The two characters of a cell and their styles. The heat map replaces the
        room's floor; a ray replaces both characters, a trail one of them (the heat
        glyph keeps the other), the robot's arrow the half of the cell it is in."""
        text, style = self._room_look(i, j)
        heat_style = None
        if self._heat is not None and self._heat[j, i] >= 0:
            b = int(self._heat[j, i])
            text, style = self._look[0][b], self._look[1][b]
            heat_style = style
        overlay = self._overlay.get((i, j))
        if overlay is not None:
            text, style = overlay
            heat_style = style
        chars = [(text[0], style), (text[1], style)]
        mark = self._marks.get((i, j))
        if mark is not None:
            chars[0] = (mark[0], _over(mark[1], heat_style))
        ray = self._rays.get((i, j))
        trail = None
        if (i, j) in self._trail:
            trail = glyphs.TRAIL_CURRENT
        elif (i, j) in self._trails:
            n = self._trails[(i, j)]
            trail = (glyphs.TRAIL_GLYPH, glyphs.TRAIL_STYLES[n % len(glyphs.TRAIL_STYLES)])
        if ray is not None:
            ray_style = _over(ray[1], heat_style)
            chars = [(ray[0][0], ray_style), (ray[0][1], ray_style)]
        elif trail is not None:
            # On the heat map the trail takes the second character, else the first.
            chars[1 if heat_style is not None else 0] = (trail[0], _over(trail[1], heat_style))
        if (i, j) == self._cursor:  # brackets, so that it shows without colour too
            chars = [(glyphs.CURSOR_GLYPHS[n], s + glyphs.CURSOR) for n, (_, s) in enumerate(chars)]
        if self._robot_cell is not None and self._robot_cell[:2] == (i, j):
            robot = self._robot
            look = glyphs.ROBOT_FLASH if robot.flash else glyphs.ROBOT
            chars[self._robot_cell[2]] = (glyphs.arrow(robot.theta), look)
        if chars[0][1] == chars[1][1]:
            return [(chars[0][0] + chars[1][0], chars[0][1])]
        return chars

    def _room_look(self, i: int, j: int) -> tuple[str, Style]:
        ready = self._free is not None
        return glyphs.ROOM[cell_kind(self._kinds[j][i], ready and self._free[j, i],
                                     ready and self._reachable[j, i])]

    # -- clicks -------------------------------------------------------------------------

    def on_click(self, event: events.Click) -> None:
        offset = event.get_content_offset(self)
        if offset is None:
            return
        scroll_x, scroll_y = self.scroll_offset
        i = (offset.x + scroll_x) // CELL_WIDTH
        j = self.ny - 1 - (offset.y + scroll_y)
        if 0 <= i < self.nx and 0 <= j < self.ny:
            self.post_message(self.CellClicked(i, j))

    # -- bookkeeping --------------------------------------------------------------------

    def cell_region(self, i: int, j: int) -> Region:
        """Where cell (i, j) lies in the virtual (scrollable) canvas."""
        return Region(i * CELL_WIDTH, self.ny - 1 - j, CELL_WIDTH, 1)

    def _cell_of(self, x: float, y: float) -> Cell:
        i = min(max(math.floor(x / self.cell), 0), self.nx - 1)
        j = min(max(math.floor(y / self.cell), 0), self.ny - 1)
        return i, j

    def _path_cells(self, points: list[tuple[float, float]]) -> set[Cell]:
        """The cells that straight moves between consecutive points pass through."""
        cells: set[Cell] = set()
        for (x0, y0), (x1, y1) in zip(points, points[1:], strict=False):
            steps = max(1, math.ceil(math.hypot(x1 - x0, y1 - y0) / (self.cell / 4)))
            for n in range(steps + 1):
                cells.add(self._cell_of(x0 + (x1 - x0) * n / steps, y0 + (y1 - y0) * n / steps))
        if len(points) == 1:
            cells.add(self._cell_of(*points[0]))
        return cells

    def _touch(self, cells: set[Cell]) -> None:
        """Re-render the rows of these cells and repaint just the cells."""
        if not cells:
            return
        scroll_x, scroll_y = self.scroll_offset
        for i, j in cells:
            self._strips.pop(j, None)
            self.refresh(self.cell_region(i, j).translate((-scroll_x, -scroll_y)))

    def _invalidate_all(self) -> None:
        self._strips.clear()
        self.refresh()

    def _scroll_to_cell(self, i: int, j: int) -> None:
        if self.size.height >= self.ny and self.size.width >= self.nx * CELL_WIDTH:
            return
        self.scroll_to_region(self.cell_region(i, j), spacing=Spacing(3, 8, 3, 8),
                              animate=False, immediate=True)  # fmt: skip
