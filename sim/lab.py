"""The lab: a map made ready for the robot — the grid, its masks and the arrays the
engines run on.

Discretisation (SPEC §2): cell (i, j) holds x in [i·cell, (i+1)·cell) and y in
[j·cell, (j+1)·cell); heading bin k is centred on k·22.5°. A state is the plain
int ``(j·nx + i)·16 + k``. A cell is *free* when the robot, centred in it, fits and
triggers no back-off whatever its heading; start poses use free cells from which
the goal can be reached.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import engine
from .engine import FastWorld
from .maps import Map, MapError, Rect, load_map
from .vocabulary import HEADINGS, heading_bin

WALL_THICKNESS = 1.0
# Neighbour steps of the cell graph: 4 sides and 4 diagonals; a diagonal step
# needs both side cells free, so no path squeezes between two corners.
_STEPS = ((1, 0), (-1, 0), (0, 1), (0, -1), (1, 1), (1, -1), (-1, 1), (-1, -1))


@dataclass(eq=False)
class Lab:
    """A checked map with its grid, free/goal/reachable masks and the fast world."""

    map: Map
    world: FastWorld
    free: np.ndarray  # (ny, nx) bool
    goal: np.ndarray  # (ny, nx) bool: the cell's centre lies in the goal
    reachable: np.ndarray  # (ny, nx) bool: free, and the goal can be reached from it
    rects: tuple[Rect, ...] = field(default=())  # walls first, then the map's obstacles

    # -- construction -------------------------------------------------------------

    @classmethod
    def load(cls, path: str | Path | None = None) -> Lab:
        """Read, check and prepare a map file; None is the built-in lab."""
        return cls.from_map(load_map(path))

    @classmethod
    def from_map(cls, m: Map) -> Lab:
        nx, ny = m.columns, m.rows
        walls = (
            Rect(-WALL_THICKNESS, 0.0, -WALL_THICKNESS, m.height + WALL_THICKNESS, "wall"),
            Rect(m.width, m.width + WALL_THICKNESS, -WALL_THICKNESS, m.height + WALL_THICKNESS,
                 "wall"),
            Rect(0.0, m.width, -WALL_THICKNESS, 0.0, "wall"),
            Rect(0.0, m.width, m.height, m.height + WALL_THICKNESS, "wall"),
        )  # fmt: skip
        rects = walls + m.obstacles
        rect_array = np.array([(r.x0, r.x1, r.y0, r.y1) for r in rects], dtype=np.float64)
        near_start, near_items, near_gap = _near_lists(rect_array, m.cell, nx, ny)
        centres_x = (np.arange(nx) + 0.5) * m.cell
        centres_y = (np.arange(ny) + 0.5) * m.cell
        goal = (
            (centres_y[:, None] >= m.goal.y0)
            & (centres_y[:, None] <= m.goal.y1)
            & (centres_x[None, :] >= m.goal.x0)
            & (centres_x[None, :] <= m.goal.x1)
        )
        dirs, sensors = engine.heading_tables()
        world = FastWorld(
            rect_array, near_start, near_items, near_gap, goal.ravel().copy(),
            np.zeros(0, dtype=np.int64), dirs, sensors, float(m.cell), nx, ny,
        )  # fmt: skip
        free = engine.free_cells(world)
        if not free.any():
            raise MapError(f"{m.source}: no free cell: the robot fits nowhere in this room")
        free_goal = free & goal
        if not free_goal.any():
            raise MapError(
                f"{m.source}: no cell of the goal x={[m.goal.x0, m.goal.x1]}, "
                f"y={[m.goal.y0, m.goal.y1]} can hold the robot's centre "
                f"(it keeps about {engine.REACH:.2f} m off walls and obstacles)"
            )
        reachable = _reachable_from(free, free_goal)
        starts = np.flatnonzero((reachable & ~goal).ravel()).astype(np.int64)
        if starts.size == 0:
            raise MapError(f"{m.source}: no free cell outside the goal to start from")
        world = world._replace(start_cells=starts)
        return cls(m, world, free, goal, reachable, rects)

    # -- the grid -----------------------------------------------------------------

    @property
    def nx(self) -> int:
        return self.world.nx

    @property
    def ny(self) -> int:
        return self.world.ny

    @property
    def cell(self) -> float:
        return self.world.cell

    @property
    def n_states(self) -> int:
        return self.nx * self.ny * HEADINGS

    @property
    def unreachable(self) -> int:
        """Free cells from which the goal cannot be reached (never used as starts)."""
        return int((self.free & ~self.reachable).sum())

    @property
    def free_area(self) -> float:
        """Square metres of free cells."""
        return float(self.free.sum()) * self.cell**2

    def state(self, i: int, j: int, k: int) -> int:
        return (j * self.nx + i) * HEADINGS + k

    def decode(self, s: int) -> tuple[int, int, int]:
        """(i, j, k) of a state index."""
        cell, k = divmod(int(s), HEADINGS)
        j, i = divmod(cell, self.nx)
        return i, j, k

    def cell_of(self, x: float, y: float) -> tuple[int, int]:
        i = min(max(math.floor(x / self.cell), 0), self.nx - 1)
        j = min(max(math.floor(y / self.cell), 0), self.ny - 1)
        return i, j

    def centre(self, i: int, j: int) -> tuple[float, float]:
        return (i + 0.5) * self.cell, (j + 0.5) * self.cell

    def pose_state(self, x: float, y: float, theta: float) -> int:
        """The state of a continuous pose (θ in radians)."""
        i, j = self.cell_of(x, y)
        return self.state(i, j, heading_bin(theta))

    def cell_kinds(self) -> list[list[str]]:
        """See :meth:`Map.cell_kinds`."""
        return self.map.cell_kinds()

    def free_distances(self, sources: list[tuple[int, int]], limit: int) -> np.ndarray:
        """Steps from the nearest source cell to every free cell, moving through free
        cells only (8 neighbours); -1 where farther than `limit` or cut off."""
        dist = np.full((self.ny, self.nx), -1, dtype=np.int64)
        queue: deque[tuple[int, int]] = deque()
        for i, j in sources:
            if self.free[j, i] and dist[j, i] < 0:
                dist[j, i] = 0
                queue.append((i, j))
        while queue:
            i, j = queue.popleft()
            d = dist[j, i]
            if d >= limit:
                continue
            for ni, nj in _free_neighbours(self.free, i, j):
                if dist[nj, ni] < 0:
                    dist[nj, ni] = d + 1
                    queue.append((ni, nj))
        return dist


def _near_lists(rects: np.ndarray, cell: float, nx: int, ny: int):
    """For each cell, the rectangles that a motion starting in it could sense."""
    margin = engine.near_margin(cell)
    items: list[int] = []
    gaps: list[float] = []
    start = np.zeros(nx * ny + 1, dtype=np.int64)
    for c in range(nx * ny):
        j, i = divmod(c, nx)
        # The gap between the cell and each rectangle (0 where they overlap).
        gx = np.maximum(0.0, np.maximum(rects[:, 0] - (i + 1) * cell, i * cell - rects[:, 1]))
        gy = np.maximum(0.0, np.maximum(rects[:, 2] - (j + 1) * cell, j * cell - rects[:, 3]))
        gap = np.hypot(gx, gy)
        near = np.flatnonzero(gap <= margin)
        near = near[np.argsort(gap[near], kind="stable")]
        items.extend(near.tolist())
        gaps.extend(gap[near].tolist())
        start[c + 1] = len(items)
    return start, np.array(items, dtype=np.int64), np.array(gaps, dtype=np.float64)


def _free_neighbours(free: np.ndarray, i: int, j: int):
    ny, nx = free.shape
    for di, dj in _STEPS:
        ni, nj = i + di, j + dj
        if not (0 <= ni < nx and 0 <= nj < ny and free[nj, ni]):
            continue
        if di and dj and not (free[j, ni] and free[nj, i]):
            continue
        yield ni, nj


def _reachable_from(free: np.ndarray, targets: np.ndarray) -> np.ndarray:
    seen = targets.copy()
    queue = deque((int(i), int(j)) for j, i in zip(*np.nonzero(targets), strict=True))
    while queue:
        i, j = queue.popleft()
        for ni, nj in _free_neighbours(free, i, j):
            if not seen[nj, ni]:
                seen[nj, ni] = True
                queue.append((ni, nj))
    return seen
