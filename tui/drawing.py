"""The lab as characters, for the command line (rich)."""

from __future__ import annotations

from rich.table import Table
from rich.text import Text

from hfdlab.sim.lab import Lab

from .safe_text import safe_text

# Glyph first, colour second: the map reads under NO_COLOR and on 16 colours.
GLYPHS = {
    "wall": ("█", "bright_white"),
    "desk": ("▒", "yellow"),
    "locker": ("▓", "magenta"),
    "obstacle": ("▒", "white"),
    "goal": ("G", "bold green"),
    "free": ("·", "blue"),
    "floor": (" ", ""),
    "cut off": ("x", "red"),
}


def lab_text(lab: Lab) -> Text:
    """The grid, north up, one character per cell, with a wall around it."""
    kinds = lab.cell_kinds()
    text = Text()
    wall, wall_style = GLYPHS["wall"]
    text.append(wall * (lab.nx + 2) + "\n", wall_style)
    for j in range(lab.ny - 1, -1, -1):
        text.append(wall, wall_style)
        for i in range(lab.nx):
            kind = kinds[j][i]
            if not kind:
                if lab.free[j, i]:
                    kind = "free" if lab.reachable[j, i] else "cut off"
                else:
                    kind = "floor"
            glyph, style = GLYPHS.get(kind, GLYPHS["obstacle"])
            text.append(glyph, style)
        text.append(wall + "\n", wall_style)
    text.append(wall * (lab.nx + 2), wall_style)
    return text


def legend_text() -> Text:
    text = Text()
    for kind in ("wall", "desk", "locker", "goal", "free", "cut off"):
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
