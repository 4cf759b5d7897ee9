"""The lab's words, in one place: headings and their bin, rewards, the kinds of cell
and the rule that gives a cell its kind, and the characters that draw them.

Every engine and every renderer reads these (as Minigrid's ``core/constants.py``
serves its world and its renderers), so the fast engine, the physics engine, the
reference, the environments, the command line and the app cannot drift apart. It
imports nothing compiled and no numpy: the lightest modules read it at start-up.
"""

from __future__ import annotations

import math
from enum import StrEnum

# -- headings (SPEC §2) ---------------------------------------------------------------

HEADINGS = 16  # heading bins; bin k is centred on k·BIN
BIN = 2.0 * math.pi / HEADINGS  # radians per bin
BIN_DEGREES = 360.0 / HEADINGS  # 22.5°
N_ACTIONS = 3  # FORWARD, TURN_CW, TURN_CCW (hfdlab.sim.robot.Action)


def snap(v: float) -> float:
    """A cosine or sine within 1e-12 of 0 or ±1 made exact, so that axis-parallel
    motion and rays stay exactly axis-parallel."""
    for exact in (-1.0, 0.0, 1.0):
        if abs(v - exact) < 1e-12:
            return exact
    return v


def heading_bin(theta: float) -> int:
    """The bin k whose centre k·22.5° is nearest to θ (radians)."""
    return round(theta / BIN) % HEADINGS


# -- rewards (SPEC §4) ----------------------------------------------------------------

REWARD_STEP = -1.0
REWARD_BACKOFF = -50.0
REWARD_GOAL = 1000.0


def reward(terminal: bool, backed_off: bool) -> float:
    """An action's reward: +1000 when it ends in the goal, else −50 when it ended in a
    back-off, else −1. (Plain Python; the fast engine compiles this very function.)"""
    if terminal:
        return REWARD_GOAL
    if backed_off:
        return REWARD_BACKOFF
    return REWARD_STEP


# -- cells ----------------------------------------------------------------------------


class CellKind(StrEnum):
    """What a cell of the map shows. The first four are obstacle kinds a map names
    (any other label shows as OBSTACLE); the last three are the floor's."""

    WALL = "wall"
    DESK = "desk"
    LOCKER = "locker"
    OBSTACLE = "obstacle"
    GOAL = "goal"
    FREE = "free"  # the robot fits, and the goal can be reached from here
    CUT_OFF = "cut off"  # the robot fits, but the goal cannot be reached
    FLOOR = "floor"  # floor where the robot does not fit


# The kinds a legend names, in its order.
LEGEND_KINDS = (CellKind.WALL, CellKind.DESK, CellKind.LOCKER, CellKind.GOAL, CellKind.FREE,
                CellKind.CUT_OFF)  # fmt: skip


def cell_kind(map_kind: str, free: bool | None, reachable: bool) -> CellKind:
    """The kind a cell shows, from what the map holds at its centre (``Map.cell_kinds``:
    an obstacle's kind or label, "goal", or "" for floor) and the lab's masks; `free`
    None while the lab is not ready yet (the floor is then just floor)."""
    if map_kind:
        try:
            return CellKind(map_kind)
        except ValueError:  # a label of the map's own
            return CellKind.OBSTACLE
    if not free:
        return CellKind.FLOOR
    return CellKind.FREE if reachable else CellKind.CUT_OFF


def cell_kinds(map_kinds: list[list[str]], free, reachable) -> list[list[CellKind]]:
    """Per row j, per column i: :func:`cell_kind` of every cell; `free` and `reachable`
    are (ny, nx) masks, `free` None while the lab is not ready."""
    return [
        [cell_kind(kind, None if free is None else bool(free[j, i]),
                   reachable is not None and bool(reachable[j, i]))
         for i, kind in enumerate(row)]
        for j, row in enumerate(map_kinds)
    ]  # fmt: skip


# -- characters -----------------------------------------------------------------------

# One character a cell (``hfdlab lab``, the environments' text): glyph first, so the
# map reads without colour. The app draws two characters a cell (tui/glyphs.py).
GLYPHS = {
    CellKind.WALL: "█",
    CellKind.DESK: "▒",
    CellKind.LOCKER: "▓",
    CellKind.OBSTACLE: "▒",
    CellKind.GOAL: "G",
    CellKind.FREE: "·",
    CellKind.FLOOR: " ",
    CellKind.CUT_OFF: "x",
}
# The robot: one arrow for each 45° (16 headings share 8 arrows).
ARROWS = "→↗↑↖←↙↓↘"
TRAIL = "∘"  # a cell a demonstration or an episode passed through


def arrow(theta: float) -> str:
    """The arrow of the 45° sector holding θ (radians)."""
    return ARROWS[math.floor(math.degrees(theta) / 45.0 + 0.5) % len(ARROWS)]
