"""What the map's cells look like: glyph first, colour second, so that the map reads
under NO_COLOR=1 and over a 16-colour SSH session. Every style is built once here.

A cell is two characters wide, so that a 25 cm cell looks square in a terminal.
"""

from __future__ import annotations

import math

from rich.style import Style

# The vocabulary's arrows, legend and trail glyph, read by the widgets from here.
from hfdlab.sim.vocabulary import ARROWS, LEGEND_KINDS, CellKind, arrow  # noqa: F401
from hfdlab.sim.vocabulary import TRAIL as TRAIL_GLYPH  # noqa: F401

CELL_WIDTH = 2  # characters per map cell

# Base layer: the room, one look per kind of cell (the vocabulary's cell_kind rule),
# two characters wide; the goal and the cut-off floor differ from the one-character
# glyphs of the command line, so that they read at this width.
ROOM = {
    CellKind.WALL: ("██", Style(color="bright_white")),
    CellKind.DESK: ("▒▒", Style(color="yellow")),
    CellKind.LOCKER: ("▓▓", Style(color="magenta")),
    CellKind.OBSTACLE: ("▒▒", Style(color="white")),
    CellKind.GOAL: ("░░", Style(color="bright_green", bold=True)),
    CellKind.FREE: ("· ", Style(color="blue")),
    CellKind.CUT_OFF: ("~ ", Style(color="red")),
    CellKind.FLOOR: ("  ", Style()),
}

# The robot: the vocabulary's ARROWS, one for each 45° (the status panel gives the
# exact degrees), drawn in the half of its cell that holds its centre.
ROBOT = Style(color="black", bgcolor="bright_white", bold=True)
ROBOT_FLASH = Style(color="bright_white", bgcolor="red", bold=True)

# Sonar rays: a line glyph along the ray's direction, a cross where it hits.
RAY_GLYPHS = ("──", "╱╱", "││", "╲╲")
RAY = Style(color="cyan")
RAY_HIT = ("××", Style(color="bright_red", bold=True))

# Demonstration trails: the one being recorded, and the recorded ones, whose colour
# cycles with their number.
TRAIL_CURRENT = ("•", Style(color="bright_white", bold=True))
TRAIL_COLOURS = ("bright_cyan", "bright_magenta", "bright_green", "orange1", "bright_blue",
                 "bright_red")  # fmt: skip
TRAIL_STYLES = tuple(Style(color=c) for c in TRAIL_COLOURS)

# The heat map of H: bucket b holds η/2^(b+1) ≤ H < η/2^b, the top bucket H ≥ η (a
# demonstrated pair). With the paper's τ = 0.5 a bucket is one step of spreading.
HEAT_GLYPHS = ("..", "::", "--", "==", "++", "**", "##")  # lowest to highest
HEAT_COLOURS = ("#30123b", "#4145ab", "#2db5e8", "#3dfa8a", "#c3f034", "#fca50a", "#e4460a")
HEAT_FOREGROUND = ("white", "white", "black", "black", "black", "black", "white")
HEAT_STYLES = tuple(
    Style(color=fg, bgcolor=bg) for fg, bg in zip(HEAT_FOREGROUND, HEAT_COLOURS, strict=True)
)
HEAT_LEVELS = len(HEAT_GLYPHS)

# The heat map of V = max Q (the policy): the same buckets, drawn as bars of growing
# height over a blue ramp, so that V never looks like H (or like Figure 5's visits).
VALUE_GLYPHS = ("▁▁", "▂▂", "▃▃", "▄▄", "▅▅", "▆▆", "▇▇")
VALUE_COLOURS = ("#08306b", "#08519c", "#2171b5", "#4292c6", "#6baed6", "#9ecae1", "#c6dbef")
VALUE_FOREGROUND = ("white", "white", "white", "black", "black", "black", "black")
VALUE_STYLES = tuple(
    Style(color=fg, bgcolor=bg) for fg, bg in zip(VALUE_FOREGROUND, VALUE_COLOURS, strict=True)
)
# A heat map's look: (glyphs, styles), lowest bucket first.
HEAT = (HEAT_GLYPHS, HEAT_STYLES)
VALUE = (VALUE_GLYPHS, VALUE_STYLES)

# The greedy policy at one heading: FORWARD is the heading's arrow, the turns are
# circle arrows (TURN_CW ↻, TURN_CCW ↺); drawn in the first half of the cell.
POLICY_TURNS = {1: "↻", 2: "↺"}
POLICY = Style(bold=True)
POLICY_UNLEARNT = Style(dim=True)  # where V ≤ 0: the goal's reward has not reached it yet
# The action H favours in a cell (the heat map's H inspector): the same glyphs as the policy.
FAVOURED = Style(bold=True)
CURSOR = Style(reverse=True, bold=True)  # the cell selected in the H inspector
CURSOR_GLYPHS = "[]"


def heat_bucket(value: float, eta: float) -> int:
    """The heat-map bucket of a heuristic value: -1 for none, 0 … HEAT_LEVELS-1."""
    if not value > 0.0 or not eta > 0.0:
        return -1
    if value >= eta:
        return HEAT_LEVELS - 1
    halvings = math.ceil(math.log2(eta / value)) - 1  # value in [η/2^(h+1), η/2^h)
    return max(HEAT_LEVELS - 2 - halvings, 0)


def heat_floor(bucket: int, eta: float) -> float:
    """The least value of a bucket (the lowest bucket takes anything above 0)."""
    if bucket <= 0:
        return 0.0
    return eta / 2 ** (HEAT_LEVELS - 1 - bucket)


def ray_glyph(dx: float, dy: float) -> str:
    """The line glyph nearest to a ray's direction."""
    sector = math.floor(math.degrees(math.atan2(dy, dx)) / 45.0 + 0.5) % 4
    return RAY_GLYPHS[sector]

# Figure 5's footprints: visits (actions taken in a cell) on one common scale of
# doubling buckets (1, 2–3, 4–7, 8–15, ≥ 16), braille of growing density over a
# sequential palette (viridis): it looks unlike the heat map of H above, and reads
# without colour. One character a cell, so that three rooms fit side by side.
VISIT_GLYPHS = ("⠁", "⠃", "⠛", "⠿", "⣿")
VISIT_COLOURS = ("#3b528b", "#21918c", "#5ec962", "#b5de2b", "#fde725")
VISIT_FOREGROUND = ("white", "white", "black", "black", "black")
VISIT_STYLES = tuple(
    Style(color=fg, bgcolor=bg) for fg, bg in zip(VISIT_FOREGROUND, VISIT_COLOURS, strict=True)
)
FOOTPRINT_END = ("●", Style(color="black", bgcolor="bright_white", bold=True))

# Figure 5 on one map: each algorithm's path its own shape and colour (Q-learning,
# HAQL, HfDAQL); a cell two paths share shows both shapes (one character a cell: "2"),
# a cell all three share "3". Start and end cells are in reverse video, which stays
# under NO_COLOR.
PATH_GLYPHS = ("○", "△", "◆")
PATH_COLOURS = ("#e69f00", "#56b4e9", "#cc79a7")  # Okabe-Ito: apart for colour-blind eyes
PATH_STYLES = tuple(Style(color=c, bold=True) for c in PATH_COLOURS)
PATHS_TWO = ("2", Style(color="bright_white", bold=True))
PATHS_THREE = ("3", Style(color="bright_white", bold=True))
PATH_ENDS = Style(reverse=True, bold=True)
