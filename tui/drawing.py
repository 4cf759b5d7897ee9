"""The lab as characters, for the command line (rich)."""

from __future__ import annotations

from rich.table import Table
from rich.text import Text

from hfdlab.sim import vocabulary
from hfdlab.sim.lab import Lab
from hfdlab.sim.vocabulary import LEGEND_KINDS, CellKind

from .safe_text import safe_text

# Glyph first (the vocabulary's), colour second: the map reads under NO_COLOR and on
# 16 colours.
COLOURS = {
    CellKind.WALL: "bright_white",
    CellKind.DESK: "yellow",
    CellKind.LOCKER: "magenta",
    CellKind.OBSTACLE: "white",
    CellKind.GOAL: "bold green",
    CellKind.FREE: "blue",
    CellKind.FLOOR: "",
    CellKind.CUT_OFF: "red",
}
GLYPHS = {kind: (vocabulary.GLYPHS[kind], colour) for kind, colour in COLOURS.items()}


def lab_text(lab: Lab) -> Text:
    """The grid, north up, one character per cell, with a wall around it."""
    kinds = vocabulary.cell_kinds(lab.cell_kinds(), lab.free, lab.reachable)
    text = Text()
    wall, wall_style = GLYPHS[CellKind.WALL]
    text.append(wall * (lab.nx + 2) + "\n", wall_style)
    for j in range(lab.ny - 1, -1, -1):
        text.append(wall, wall_style)
        for i in range(lab.nx):
            glyph, style = GLYPHS[kinds[j][i]]
            text.append(glyph, style)
        text.append(wall + "\n", wall_style)
    text.append(wall * (lab.nx + 2), wall_style)
    return text


def legend_text() -> Text:
    text = Text()
    for kind in LEGEND_KINDS:
        glyph, style = GLYPHS[kind]
        text.append(f" {glyph} ", style)
        text.append(f"{kind}  ")
    return text


def lab_facts(lab: Lab) -> Table:
    free = int(lab.free.sum())
    cells = lab.nx * lab.ny
    table = Table.grid(padding=(0, 2))
    table.add_column(style="bold")
    table.add_column()
    table.add_row("map", safe_text(f"{lab.map.name} ({lab.map.source})"))  # from the file
    table.add_row("room", f"{lab.map.width:g} × {lab.map.height:g} m, {len(lab.map.obstacles)} "
                  f"obstacles")
    table.add_row("grid", f"{lab.nx} × {lab.ny} cells of {lab.cell:g} m, 16 headings, "
                  f"{lab.n_states:,} states")
    table.add_row("free", f"{free} cells ({free / cells:.1%} of the room, {lab.free_area:.2f} m²)")
    table.add_row("goal", f"{int((lab.goal & lab.free).sum())} free cells in x = "
                  f"[{lab.map.goal.x0:g}, {lab.map.goal.x1:g}], y = "
                  f"[{lab.map.goal.y0:g}, {lab.map.goal.y1:g}] m")
    table.add_row("starts", f"{len(lab.world.start_cells)} cells; {lab.unreachable} free cells "
                  f"cut off from the goal")
    return table
