"""What the environments draw: the lab as text (``render_mode="ansi"``), one character
a cell as ``hfdlab lab`` prints it, and as a small RGB raster drawn with numpy
(``render_mode="rgb_array"``). North is up in both."""

from __future__ import annotations

import math

import numpy as np

from hfdlab.sim import robot, vocabulary
from hfdlab.sim.lab import Lab
from hfdlab.sim.vocabulary import GLYPHS, TRAIL, CellKind

PIXELS_PER_CELL = 8
COLOURS = {
    CellKind.WALL: (235, 235, 235), CellKind.DESK: (214, 176, 46),
    CellKind.LOCKER: (176, 64, 176), CellKind.OBSTACLE: (150, 150, 150),
    CellKind.GOAL: (46, 184, 76), CellKind.FREE: (34, 46, 84),
    CellKind.FLOOR: (22, 22, 26), CellKind.CUT_OFF: (110, 30, 30),
}  # fmt: skip
TRAIL_COLOUR = (0, 200, 224)
ROBOT_COLOUR = (255, 255, 255)
BACKED_OFF_COLOUR = (240, 50, 50)
HEADING_COLOUR = (0, 0, 0)


def cell_kinds(lab: Lab) -> list[list[CellKind]]:
    """Per row j, per column i: the kind of the cell as `hfdlab lab` shows it."""
    return vocabulary.cell_kinds(lab.cell_kinds(), lab.free, lab.reachable)


def text(lab: Lab, kinds: list[list[str]], pose: tuple[float, float, float] | None,
         trail: list[tuple[float, float]], status: str = "") -> str:  # fmt: skip
    """The lab as lines of text with a wall around it, the cells of the trail and the
    robot's arrow; `status` is a last line below."""
    grid = [[GLYPHS[kind] for kind in row] for row in kinds]
    for x, y in trail:
        i, j = lab.cell_of(x, y)
        grid[j][i] = TRAIL
    if pose is not None:
        x, y, theta = pose
        i, j = lab.cell_of(x, y)
        grid[j][i] = vocabulary.arrow(theta)
    wall = GLYPHS[CellKind.WALL]
    lines = [wall * (lab.nx + 2)]
    lines += [wall + "".join(grid[j]) + wall for j in range(lab.ny - 1, -1, -1)]
    lines.append(wall * (lab.nx + 2))
    if status:
        lines.append(status)
    return "\n".join(lines) + "\n"


def room_raster(lab: Lab, kinds: list[list[str]]) -> np.ndarray:
    """The room, north up, a wall cell around it: (rows, columns, 3) uint8."""
    p = PIXELS_PER_CELL
    cells = np.empty((lab.ny + 2, lab.nx + 2, 3), dtype=np.uint8)
    cells[:] = COLOURS["wall"]
    for j, row in enumerate(kinds):
        for i, kind in enumerate(row):
            cells[lab.ny - j, i + 1] = COLOURS[kind]
    return np.repeat(np.repeat(cells, p, axis=0), p, axis=1)


def _pixel(lab: Lab, x: float, y: float) -> tuple[float, float]:
    """(row, column) of a point in metres, in the raster's pixels (fractions kept)."""
    scale = PIXELS_PER_CELL / lab.cell
    return (lab.ny + 1) * PIXELS_PER_CELL - y * scale, PIXELS_PER_CELL + x * scale


def raster(lab: Lab, room: np.ndarray, pose: tuple[float, float, float] | None,
           trail: list[tuple[float, float]], backed_off: bool) -> np.ndarray:  # fmt: skip
    """The room with the trail (a line through the poses since the reset) and the robot:
    a disk of its body's radius, red after a back-off, with a black line from its centre
    along its heading."""
    image = room.copy()
    h, w = image.shape[:2]
    if trail:
        points = np.array([_pixel(lab, x, y) for x, y in trail])
        if len(points) > 1:  # every half pixel along each piece of the path
            pieces = []
            for a, b in zip(points[:-1], points[1:], strict=True):
                n = int(np.abs(b - a).max() * 2) + 2
                pieces.append(a + np.linspace(0.0, 1.0, n)[:, None] * (b - a))
            points = np.concatenate(pieces)
        rows = np.clip(points[:, 0].astype(int), 0, h - 1)
        cols = np.clip(points[:, 1].astype(int), 0, w - 1)
        image[rows, cols] = TRAIL_COLOUR
    if pose is not None:
        x, y, theta = pose
        r0, c0 = _pixel(lab, x, y)
        radius = robot.BODY_RADIUS * PIXELS_PER_CELL / lab.cell
        rows, cols = np.ogrid[:h, :w]
        disk = (rows + 0.5 - r0) ** 2 + (cols + 0.5 - c0) ** 2 <= radius**2
        image[disk] = BACKED_OFF_COLOUR if backed_off else ROBOT_COLOUR
        for t in np.linspace(0.0, radius, int(radius * 2) + 2):
            r = int(r0 - t * math.sin(theta))
            c = int(c0 + t * math.cos(theta))
            if 0 <= r < h and 0 <= c < w:
                image[r, c] = HEADING_COLOUR
    return image
