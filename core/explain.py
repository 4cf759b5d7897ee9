"""The inspector's step records as text: for ``hfdlab explain``'s handouts and for the
app's inspector panel.

Every number of eq. (1) is printed in one line of the form
``Q(s,a) ← OLD + α·[r + γ·MAXNEXT − OLD] = NEW``, so that anyone can redo the
arithmetic: rounded to 4 decimals by default, or (``exact=True``) as the shortest
decimal that reads back as the same float, so that float arithmetic redoes it bit for
bit. The minus sign is U+2212 (−), as in the paper; the operators are its `·` and `←`.
"""

from __future__ import annotations

from hfdlab.sim.robot import Action
from hfdlab.sim.vocabulary import BIN_DEGREES

from .inspector import EpisodeRecord, State, StepRecord

MINUS = "\u2212"
DECIMALS = 4
NAMES = tuple(a.name for a in Action)  # FORWARD, TURN_CW, TURN_CCW


def num(v: float, exact: bool = False) -> str:
    """A number as the handout prints it: −0.36, 0, 1000, 9.8 (no trailing zeros)."""
    if exact:
        text = repr(float(v))
        if text.endswith(".0"):
            text = text[:-2]
    else:
        text = f"{v:.{DECIMALS}f}".rstrip("0").rstrip(".")
    if text in ("-0", ""):
        text = "0"
    return text.replace("-", MINUS)


def signed(v: float) -> str:
    """A reward or a change with its sign: +1000, −50, −1, 0."""
    text = num(v)
    return text if text.startswith(MINUS) or text == "0" else "+" + text


def plural(n: int, word: str) -> str:
    """1 action, 2,500 actions."""
    return f"{n:,} {word}" if n == 1 else f"{n:,} {word}s"


def operand(v: float, exact: bool = False) -> str:
    """A number after an operator: in parentheses when negative, 0.9·(−3.439)."""
    text = num(v, exact)
    return f"({text})" if text.startswith(MINUS) else text


def state_text(s: State) -> str:
    return f"(i {s.i}, j {s.j}, k {s.k})"


def index_text(s: State) -> str:
    """The state index with its numbers: (j·nx + i)·16 + k = index."""
    return f"({s.j}·{s.nx} + {s.i})·16 + {s.k} = {s.index}"


def reward_text(r: StepRecord) -> str:
    what = "the goal, terminal" if r.terminal else "back-off" if r.backed_off else "one action"
    return f"r = {signed(r.reward)} ({what})"


def choice_text(r: StepRecord, exact: bool = False) -> str:
    """eq. (2)/(4): the draw q against ε, and the kind of choice it made."""
    eq = "eq. (4)" if r.uses_h else "eq. (2)"
    if r.explored:
        return f"{eq}: q = {num(r.draw, exact)} < ε = {num(r.epsilon)}: a random action"
    rule = "argmax Q + ξH" if eq == "eq. (4)" else "argmax Q"
    return f"{eq}: q = {num(r.draw, exact)} ≥ ε = {num(r.epsilon)}: greedy, {rule}"


def short_choice(r: StepRecord, exact: bool = False) -> str:
    """choice_text in a few words: q = 0.634 ≥ ε = 0.2: greedy (eq. (2))"""
    eq = "(4)" if r.uses_h else "(2)"
    if r.explored:
        return f"q = {num(r.draw, exact)} < ε = {num(r.epsilon)}: random, eq. {eq}"
    return f"q = {num(r.draw, exact)} ≥ ε = {num(r.epsilon)}: greedy, eq. {eq}"


def short_why(r: StepRecord, exact: bool = False) -> str:
    """why() in a few words: H decided (Q ties at 0); tie of 2 at 0: u = 0.87 → TURN_CW"""
    chosen = NAMES[r.action]
    if r.explored:
        return f"u = {num(r.action_draw, exact)}, ⌊3u⌋ = {r.action} → {chosen}"
    if r.h_decided:
        q_top = num(r.q[r.q_best[0]])
        text = (f"H decided: Q ties at {q_top}" if len(r.q_best) > 1
                else f"H decided: Q alone takes {NAMES[r.q_best[0]]}")  # fmt: skip
    else:
        text = "Q decided" if len(r.greedy) == 1 else ""
    if r.tie_broken:
        tie = (f"tie of {len(r.greedy)} at {num(r.values[r.greedy[0]])}: u = "
               f"{num(r.action_draw, exact)} → {chosen}")  # fmt: skip
        text = f"{text}; {tie}" if text else tie
    return text


def _names(actions) -> str:
    names = [NAMES[a] for a in actions]
    return names[0] if len(names) == 1 else ", ".join(names[:-1]) + " and " + names[-1]


def why(r: StepRecord, exact: bool = False) -> str:
    """Why this action: the random draw, Q alone, H deciding, or a tie broken."""
    chosen = NAMES[r.action]
    if r.explored:
        u = num(r.action_draw, exact)
        would = (NAMES[r.greedy[0]] if len(r.greedy) == 1
                 else f"a tie of {len(r.greedy)}")  # fmt: skip
        return f"random: u = {u}, ⌊3u⌋ = {r.action}: {chosen} (greedy: {would})"
    parts = []
    if r.h_decided:
        q_top = r.q[r.q_best[0]]
        if len(r.q_best) == len(NAMES):
            parts.append(f"H decided: Q ties at {num(q_top)}")
        elif len(r.q_best) > 1:
            parts.append(f"H decided: Q alone ties {_names(r.q_best)} at {num(q_top)}")
        else:
            parts.append(f"H decided: Q alone takes {NAMES[r.q_best[0]]} ({num(q_top)})")
        parts.append(f"ξ·H = {num(r.xh[r.greedy[0]])} puts {_names(r.greedy)} first")
    elif len(r.greedy) == 1:
        parts.append(f"Q decided: {chosen} has the largest Q + ξH"
                     if r.uses_h else f"Q decided: {chosen} has the largest Q")  # fmt: skip
    if r.tie_broken:
        u = num(r.action_draw, exact)
        top = num(r.values[r.greedy[0]])
        parts.append(f"tie at {top} broken at random among {len(r.greedy)}: "
                     f"u = {u}, ⌊{len(r.greedy)}u⌋ = {r.greedy.index(r.action)}: {chosen}")
    return "; ".join(parts)


def update_text(r: StepRecord, exact: bool = False) -> str:
    """eq. (1) with its numbers: Q(s,a) ← OLD + α·[r + γ·MAXNEXT − OLD] = NEW."""
    return (f"Q(s,{NAMES[r.action]}) ← {num(r.old, exact)} + {num(r.alpha, exact)}·"
            f"[{num(r.reward, exact)} + {num(r.gamma, exact)}·{operand(r.max_next, exact)} "
            f"{MINUS} {operand(r.old, exact)}] = {num(r.new, exact)}")  # fmt: skip


def max_next_text(r: StepRecord, exact: bool = False) -> str:
    if r.terminal:
        return "s′ is terminal: max Q(s′,·) counts as 0"
    values = ", ".join(num(v, exact) for v in r.q_next)
    return f"max Q(s′,·) = max({values}) = {num(r.max_next, exact)}"


def table_rows(r: StepRecord, exact: bool = False) -> list[tuple[str, str, str, str, str]]:
    """(action, Q, ξ·H, Q + ξH, mark) for the three actions; the mark says which was taken."""
    rows = []
    for a, name in enumerate(NAMES):
        mark = "◀ taken" if a == r.action else ""
        rows.append((name, num(r.q[a], exact), num(r.xh[a], exact), num(r.values[a], exact),
                     mark))  # fmt: skip
    return rows


def step_block(r: StepRecord, exact: bool = False) -> list[str]:
    """The text block of one step: state, choice, outcome, update."""
    x, y, _ = r.pose
    lines = [
        f"── episode {r.episode}, step {r.step} " + "─" * 40,
        f"s  = {state_text(r.state)}   index {index_text(r.state)}   "
        f"(x {x:.3f} m, y {y:.3f} m, θ {r.state.k * BIN_DEGREES:g}°)",
        choice_text(r, exact),
    ]
    head = ("", "Q(s,a)", "ξ·H(s,a)", "Q + ξH", "")
    rows = [head, *table_rows(r, exact)]
    widths = [max(len(row[c]) for row in rows) for c in range(len(head))]
    for row in rows:
        cells = [row[0].ljust(widths[0])] + [v.rjust(w) for v, w in zip(row[1:4], widths[1:4],
                                                                          strict=True)]
        lines.append(("    " + "  ".join(cells) + "  " + row[4]).rstrip())
    lines.append(f"a  = {NAMES[r.action]}: {why(r, exact)}")
    lines.append(f"{reward_text(r)}   s′ = {state_text(r.next_state)}   index "
                 f"{r.next_state.index}")  # fmt: skip
    lines.append(f"eq. (1): {update_text(r, exact)}")
    lines.append(f"         {max_next_text(r, exact)}; H does not enter the update")
    return lines


def episode_line(e: EpisodeRecord) -> str:
    end = "truncated" if e.truncated else "reached the goal"
    return (f"episode {e.episode} {end} after {plural(e.steps, 'action')}: return "
            f"{num(e.total)}, {plural(e.backoffs, 'back-off')}, {e.seconds:,.1f} s of robot "
            f"time")  # fmt: skip
