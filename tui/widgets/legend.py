"""The map's legend: the room's glyphs, and the heat map's buckets when it is shown."""

from __future__ import annotations

from rich.text import Text
from textual.reactive import reactive
from textual.widgets import Static

from .. import glyphs


def _number(v: float) -> str:
    return f"{v:,.0f}" if v >= 100 else f"{v:.3g}"


class Legend(Static):
    """One or a few lines that say what each glyph on the map means."""

    eta = reactive(10.0, layout=True)
    heat = reactive("", layout=True)  # what the heat map shows; "" when it is off
    symbol = reactive("H", layout=True)  # the quantity the heat map shows: H, V
    look = reactive(glyphs.HEAT, layout=True)  # the heat map's glyphs and styles

    def render(self) -> Text:
        text = Text(no_wrap=False)
        if self.heat:
            text.append(f"{self.symbol} ", style="bold")
            for b in range(glyphs.HEAT_LEVELS - 1, -1, -1):
                floor = glyphs.heat_floor(b, self.eta)
                label = f"≥{_number(floor)}" if b else ">0"
                text.append(self.look[0][b], self.look[1][b])
                text.append(f"{label} ")
            text.append(f"({self.heat})", style="italic")
            return text
        for kind in glyphs.LEGEND_KINDS:
            glyph, style = glyphs.ROOM[kind]
            text.append(glyph, style)
            text.append(f" {kind}  ")
        text.append(glyphs.ARROWS[2], glyphs.ROBOT)
        text.append(" robot  ")
        text.append(glyphs.TRAIL_GLYPH, glyphs.TRAIL_STYLES[0])
        text.append(" trail")
        return text
