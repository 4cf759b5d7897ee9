"""The H inspector's panel: for one cell, H of its 16 headings × 3 actions, and where
each value came from (η·τ^(n+d), which demonstration, which step, n turns, d cells),
as :func:`hfdlab.core.heuristics.provenance` finds it; and the one-line reading of H
at the robot's state for the status panel.
"""

from __future__ import annotations

from rich.console import Group
from rich.table import Table
from rich.text import Text

from hfdlab.core.heuristics import Source
from hfdlab.sim.robot import Action
from hfdlab.sim.vocabulary import BIN_DEGREES

NAMES = tuple(a.name for a in Action)
SHORT = ("FORWARD", "CW", "CCW")


def _value(v: float) -> str:
    return "·" if v == 0 else f"{v:.3g}"


def cell_table(sources: list[list[Source | None]], heading: int | None = None) -> Table:
    """16 rows (k, θ) × 3 columns of H; the row of `heading` stands out."""
    table = Table.grid(padding=(0, 1))
    table.add_column(justify="right", no_wrap=True)
    table.add_column(justify="right", no_wrap=True)
    for _ in SHORT:
        table.add_column(justify="right", no_wrap=True, min_width=5)
    table.add_row(*(Text(h, style="dim") for h in ("k", "θ", *SHORT)))
    for k in range(16):
        values = [0.0 if s is None else s.value for s in sources[k]]
        top = max(values)
        cells = [Text(_value(v), style="bold" if v == top and v > 0 else "") for v in values]
        style = "reverse" if k == heading else ""
        table.add_row(Text(str(k), style=style), Text(f"{k * BIN_DEGREES:g}°", style=style), *cells)
    return table


def source_lines(sources: list[list[Source | None]], heading: int) -> list[Text]:
    """Where the three values of one heading came from, one line each."""
    lines = []
    for a, name in enumerate(SHORT):
        s = sources[heading][a]
        text = Text(f"{name} ", style="bold")
        text.append(s.short() if s is not None else "0: no demonstrated pair within reach")
        lines.append(text)
    return lines


def render_cell(i: int, j: int, sources: list[list[Source | None]], heading: int,
                eta: float, tau: float, radius: int, xi: float) -> Group:  # fmt: skip
    """The panel for cell (i, j) at the heading shown."""
    head = Text(f"H at cell (i {i}, j {j})\n", style="bold")
    head.append(f"η {eta:g} · τ {tau:g} · radius {radius} · Enter: all sources", style="dim")
    where = Text(f"k {heading} (θ {heading * BIN_DEGREES:g}°) came from:", style="bold")
    eta_line = Text(f"eq. (4) ranks Q + {xi:g}·H: H outweighs a difference in Q smaller than "
                    f"itself", style="dim")  # fmt: skip
    return Group(head, cell_table(sources, heading), where, *source_lines(sources, heading),
                 eta_line)  # fmt: skip


def all_sources(sources: list[list[Source | None]]) -> list[Text]:
    """Every non-zero value of the cell and its source, for the full list."""
    lines = []
    for k in range(16):
        for a, name in enumerate(NAMES):
            s = sources[k][a]
            if s is not None:
                lines.append(Text(f"k {k:>2} {name:<8} {s.formula()}"))
    return lines or [Text("H = 0 for every heading and action here: no demonstrated pair "
                          "within reach", style="italic")]  # fmt: skip


def at_robot(h_row, xi: float) -> Text:
    """H(s,·) at the robot's state, and what eq. (4) makes of it."""
    text = Text()
    values = [float(v) for v in h_row]
    top = max(values)
    for name, v in zip(SHORT, values, strict=True):
        text.append(f"{name} {_value(v)}  ", style="bold" if v == top and v > 0 else "")
    if top > 0:
        favoured = [SHORT[a] for a, v in enumerate(values) if v == top]
        text.append(f"→ ξH favours {'/'.join(favoured)}", style="italic")
    else:
        text.append("H = 0 here: Q alone decides", style="italic")
    return text
