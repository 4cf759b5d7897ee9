"""What the one-step inspector paints on its map, from the inspector's own Q, H and
visit counts: H (the favoured action and its bucket), V = max Q on a diverging scale,
the greedy action, where H decides, and the visits; and the legend that says so.

Every overlay is drawn at one heading (the one shown; `,` `.` change it), except the
visits, which count all 16. Each cell is two characters, glyph first, so that the map
reads under NO_COLOR=1: colour only repeats what the glyph says.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from rich.style import Style
from rich.text import Text

from hfdlab.core import heuristics
from hfdlab.sim.engine import HEADINGS, N_ACTIONS

from . import glyphs

Cell = tuple[int, int]
Look = tuple[str, Style]

MODES = ("none", "H", "V", "greedy", "H decides", "visits")
TITLES = {
    "none": "no overlay",
    "H": "H: the action it favours",
    "V": "V = max Q",
    "greedy": "greedy action",
    "H decides": "where H decides",
    "visits": "visits",
}

# V = max Q: the sign, then a bar whose height is the decade of |V| (< 1, < 10, < 100,
# ≥ 100), over blue below 0 and orange above; " 0" where a visited state's V is 0.
V_BARS = "▁▃▅▇"
V_NEGATIVE = tuple(Style(color=fg, bgcolor=bg) for fg, bg in
                   zip(("black", "black", "white", "white"),
                       ("#c6dbef", "#6baed6", "#2171b5", "#08306b"), strict=True))  # fmt: skip
V_POSITIVE = tuple(Style(color=fg, bgcolor=bg) for fg, bg in
                   zip(("black", "black", "white", "white"),
                       ("#fdd0a2", "#fd8d3c", "#d94801", "#7f2704"), strict=True))  # fmt: skip
V_ZERO = Style(color="bright_white", bold=True)
UNVISITED = ("○ ", Style(dim=True))
TIE = "="  # the greedy choice is a tie, broken at random
DECIDES = Style(color="bright_white", bgcolor="magenta", bold=True)
Q_DECIDES = Style(dim=True)
UPDATED = Style(reverse=True, bold=True)  # the state just updated
# Visits of a cell (all headings): 1–3, 4–15, 16–63, 64–255, ≥ 256.
VISIT_FLOORS = (1, 4, 16, 64, 256)


def value_bucket(v: float) -> int:
    """The decade of |V|: 0 for |V| < 1, 1 below 10, 2 below 100, 3 from 100 on."""
    a = abs(v)
    return 0 if a < 1 else 1 if a < 10 else 2 if a < 100 else 3


def value_look(v: float) -> Look:
    if v == 0.0:
        return " 0", V_ZERO
    b = value_bucket(v)
    return ("-" if v < 0 else "+") + V_BARS[b], (V_NEGATIVE if v < 0 else V_POSITIVE)[b]


def visit_bucket(n: int) -> int:
    """-1 for none, else the index of the last VISIT_FLOORS entry ≤ n."""
    return sum(n >= f for f in VISIT_FLOORS) - 1


def action_glyph(a: int, k: int) -> str:
    """FORWARD: the heading's arrow; the turns: ↻ ↺ (as the lab's policy draws them)."""
    return glyphs.POLICY_TURNS.get(int(a), glyphs.arrow(k * math.pi / 8))


@dataclass(frozen=True)
class Overlay:
    """The cells to paint (i, j) → (two characters, style), and the legend."""

    cells: dict[Cell, Look]
    legend: Text


def at_heading(table: np.ndarray, ny: int, nx: int, k: int) -> np.ndarray:
    """(ny, nx, 3) the rows of a (states, 3) table at heading k."""
    return table.reshape(ny, nx, HEADINGS, N_ACTIONS)[:, :, k, :]


def build(mode: str, lab, q: np.ndarray, h: np.ndarray, xi: float, eta: float,
          visits: np.ndarray, k: int, updated: Cell | None = None) -> Overlay:  # fmt: skip
    """The overlay `mode` at heading k from these tables; `updated` is the cell of the
    state just updated, drawn reversed (its glyphs kept) in every mode."""
    ny, nx = lab.ny, lab.nx
    free = lab.free
    cells: dict[Cell, Look] = {}
    seen = visits.reshape(ny, nx, HEADINGS)[:, :, k] > 0
    counts = {}
    if mode == "H":
        hk = at_heading(h, ny, nx, k)
        top = hk.max(axis=2)
        favoured = heuristics.favoured(lab, h, k)
        for j, i in zip(*np.nonzero(free & (top > 0)), strict=True):
            b = glyphs.heat_bucket(float(top[j, i]), eta)
            a = int(favoured[j, i])
            first = TIE if a < 0 else action_glyph(a, k)
            cells[(int(i), int(j))] = (first + glyphs.HEAT_GLYPHS[b][0], glyphs.HEAT_STYLES[b])
    elif mode == "V":
        v = at_heading(q, ny, nx, k).max(axis=2)
        for j, i in zip(*np.nonzero(free & seen), strict=True):
            cells[(int(i), int(j))] = value_look(float(v[j, i]))
    elif mode == "greedy":
        values = at_heading(q, ny, nx, k) + xi * at_heading(h, ny, nx, k)
        best = values.max(axis=2, keepdims=True)
        ties = (values == best).sum(axis=2)
        pick = values.argmax(axis=2)
        for j, i in zip(*np.nonzero(free), strict=True):
            c = (int(i), int(j))
            if not seen[j, i]:
                cells[c] = UNVISITED
            elif ties[j, i] > 1:
                cells[c] = (TIE + " ", glyphs.POLICY_UNLEARNT)
            else:
                cells[c] = (action_glyph(int(pick[j, i]), k) + " ", glyphs.POLICY)
    elif mode == "H decides":
        qk, hk = at_heading(q, ny, nx, k), at_heading(h, ny, nx, k)
        values = qk + xi * hk
        top_v = values == values.max(axis=2, keepdims=True)
        top_q = qk == qk.max(axis=2, keepdims=True)
        decided = (top_v != top_q).any(axis=2)
        counts = {"H": int((decided & free).sum()), "Q": 0}
        for j, i in zip(*np.nonzero(free & (decided | seen)), strict=True):
            c = (int(i), int(j))
            if decided[j, i]:
                a = int(values[j, i].argmax()) if top_v[j, i].sum() == 1 else -1
                cells[c] = ((TIE if a < 0 else action_glyph(a, k)) + "H", DECIDES)
            else:
                cells[c] = ("Q ", Q_DECIDES)
                counts["Q"] += 1
    elif mode == "visits":
        per_cell = visits.reshape(ny, nx, HEADINGS).sum(axis=2)
        for j, i in zip(*np.nonzero(free & (per_cell > 0)), strict=True):
            b = visit_bucket(int(per_cell[j, i]))
            cells[(int(i), int(j))] = (glyphs.VISIT_GLYPHS[b] * 2, glyphs.VISIT_STYLES[b])
    if updated is not None:
        text, style = cells.get(updated, ("[]", Style()))
        cells[updated] = (text, style + UPDATED)
    return Overlay(cells, legend(mode, k, eta, counts, int(free.sum())))


def legend(mode: str, k: int, eta: float, counts: dict[str, int], n_free: int) -> Text:
    """Two lines: the overlay and the heading shown, then what its glyphs mean."""
    text = Text()
    text.append(f"v {TITLES[mode]}", style="bold")
    if mode not in ("visits", "none"):
        text.append(f" · θ {k * 22.5:g}° (, .)", style="bold")
    text.append(" · ")
    text.append("[]", UPDATED)
    text.append(" just updated\n")
    arrows = f"{glyphs.arrow(k * math.pi / 8)} forward ↻ cw ↺ ccw"
    if mode == "H":
        text.append(f"{arrows} {TIE} tie; ")
        for b in range(glyphs.HEAT_LEVELS - 1, -1, -1):
            text.append(glyphs.HEAT_GLYPHS[b][0], glyphs.HEAT_STYLES[b])
            floor = glyphs.heat_floor(b, eta)
            text.append(f"≥{floor:.2g} " if b else ">0 ")
        text.append("blank: H = 0")
    elif mode == "V":
        for sign, styles in (("-", V_NEGATIVE), ("+", V_POSITIVE)):
            for b in range(4):
                text.append(sign + V_BARS[b], styles[b])
                text.append(" ")
        text.append("|V| <1 <10 <100 ≥100 · ")
        text.append(" 0", V_ZERO)
        text.append(" V = 0 · blank: not visited")
    elif mode == "greedy":
        text.append(f"argmax Q+ξH: {arrows} · {TIE} tie, drawn at random · ")
        text.append(UNVISITED[0].strip(), UNVISITED[1])
        text.append(" not visited: nothing learnt")
    elif mode == "H decides":
        text.append("→H", DECIDES)
        text.append(f" argmax(Q+ξH) ≠ argmax Q, arrow: its pick ({counts.get('H', 0)} of "
                    f"{n_free}) · ")  # fmt: skip
        text.append("Q", Q_DECIDES)
        text.append(f" visited, Q decides ({counts.get('Q', 0)})")
    elif mode == "visits":
        text.append("actions taken from a cell, all 16 headings: ")
        for b, floor in enumerate(VISIT_FLOORS):
            text.append(glyphs.VISIT_GLYPHS[b], glyphs.VISIT_STYLES[b])
            text.append(f"≥{floor} ")
    else:
        text.append("v: H, V = max Q, greedy action, where H decides, visits")
    return text
