"""The lab's H inspector: on the heat map, the action that H favours in each cell at the
heading shown; a cell selected (c, then the arrow keys, or a click) without starting a
demonstration, its 16 × 3 values of H and where each came from.

The lab screen holds one :class:`HInspector` and asks it what to draw; the sources
come from :func:`hfdlab.core.heuristics.provenance` of the model's demonstrations, so
they are the values the heat map shows, bit for bit.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

from hfdlab.core import heuristics

from . import glyphs
from .widgets import h_panel

if TYPE_CHECKING:
    from .model import SessionModel

Cell = tuple[int, int]
MOVES = {"up": (0, 1), "down": (0, -1), "left": (-1, 0), "right": (1, 0)}


def favoured_marks(model: SessionModel, heading: int) -> dict[Cell, tuple[str, object]]:
    """The glyph of the action H favours in each cell at `heading`: the heading's arrow
    for FORWARD, ↻ TURN_CW, ↺ TURN_CCW; no glyph where H is 0 or tied."""
    lab, h = model.lab, model.h
    if lab is None or h is None:
        return {}
    actions = heuristics.favoured(lab, h, heading)
    forward = glyphs.arrow(heading * math.pi / 8)
    return {(int(i), int(j)): (glyphs.POLICY_TURNS.get(int(actions[j, i]), forward),
                               glyphs.FAVOURED)
            for j, i in zip(*(actions >= 0).nonzero(), strict=True)}  # fmt: skip


class HInspector:
    """The selected cell and its sources."""

    def __init__(self):
        self.cell: Cell | None = None  # None: no cell selected (the inspector is off)
        self._sources: tuple | None = None  # (key, sources) of the last cell asked for

    @property
    def active(self) -> bool:
        return self.cell is not None

    def select(self, cell: Cell | None) -> None:
        self.cell = cell

    def move(self, direction: str, nx: int, ny: int) -> Cell:
        di, dj = MOVES[direction]
        i, j = self.cell
        self.cell = (min(max(i + di, 0), nx - 1), min(max(j + dj, 0), ny - 1))
        return self.cell

    def sources(self, model: SessionModel):
        """provenance() of the selected cell, for the model's demonstrations and params
        (kept until one of them changes)."""
        p = model.params
        demos = [r.demonstration for r in model.demonstrations]
        key = (self.cell, p.eta, p.tau, p.radius, tuple(id(d) for d in demos))
        if self._sources is None or self._sources[0] != key:
            i, j = self.cell
            found = heuristics.provenance(model.lab, [d.pairs() for d in demos], i, j, p.eta,
                                          p.tau, p.radius)  # fmt: skip
            self._sources = (key, found)
        return self._sources[1]

    def panel(self, model: SessionModel, heading: int):
        """The side panel: the cell's table and the sources at `heading`."""
        p = model.params
        i, j = self.cell
        return h_panel.render_cell(i, j, self.sources(model), heading, p.eta, p.tau, p.radius,
                                   p.xi)  # fmt: skip

    def listing(self, model: SessionModel) -> list:
        """Every non-zero value of the cell with its source (the full list, Enter)."""
        return h_panel.all_sources(self.sources(model))
