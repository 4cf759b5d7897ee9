"""The one-step inspector's panel: the step that just happened, with every number of
eq. (2)/(4) and eq. (1), as :mod:`hfdlab.core.explain` words them for handouts.

Seven lines under the map: what is being inspected; the state and its index; the
table of Q, ξ·H and Q + ξH beside the draw and the reason for the choice, the reward
and s′ and max Q(s′,·); and the update of eq. (1) with its numbers (H is not in it).
"""

from __future__ import annotations

from dataclasses import dataclass

from rich.console import Group
from rich.table import Table
from rich.text import Text
from textual.reactive import reactive
from textual.widgets import Static

from hfdlab.core import explain
from hfdlab.core.inspector import EpisodeRecord, StepRecord
from hfdlab.core.params import ALGORITHMS


@dataclass(frozen=True)
class InspectorInfo:
    """What the panel shows; the screen builds one after every step."""

    algorithm: str  # q | haql | hfdaql
    session: int  # 1-based
    episode: int  # the episode under way or just ended, 1-based
    steps: int  # actions taken in it so far
    total: float  # its return so far
    record: StepRecord | None = None  # the step that just happened
    ended: EpisodeRecord | None = None  # the episode that this step ended
    busy: str = ""  # e.g. "running the rest of episode 3 …"
    exact: bool = False  # every digit instead of 4 decimals


KEYS = "space: one step · f: rest of the episode · n: next episode · a: algorithm · [ ]: session"
SHORT_KEYS = "space step · f rest · n next episode · a algorithm · [ ] session"  # under 100


class InspectorPanel(Static):
    """Shows an :class:`InspectorInfo`; `compact` (80 columns) words it shorter."""

    compact = reactive(False)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self._info: InspectorInfo | None = None

    def show(self, info: InspectorInfo) -> None:
        self._info = info
        self.update(render(info, self.compact))

    def watch_compact(self) -> None:
        if self._info is not None:
            self.show(self._info)

    def on_resize(self, event) -> None:
        # Under 100 columns (80 × 24, or beside the lesson pane) it words things shorter.
        self.compact = event.size.width < 100


def render(info: InspectorInfo, compact: bool = False) -> Group:
    head = Text(f"{ALGORITHMS[info.algorithm]} · session {info.session} · episode "
                f"{info.episode} · step {info.steps:,} · return {explain.num(info.total)}",
                style="bold")  # fmt: skip
    r = info.record
    if info.busy:
        return Group(head, Text(info.busy, style="italic"))
    if r is None:
        return Group(head, Text("The robot waits at its start pose: Q and H are as the "
                                "episodes before left them.", style="italic"),
                     Text(SHORT_KEYS if compact else KEYS, style="dim"))  # fmt: skip
    exact = info.exact
    state = Text("s = ")
    state.append(explain.state_text(r.state), style="bold")
    state.append(f"  index {explain.index_text(r.state)}")
    table = Table.grid(padding=(0, 1))
    for justify in ("left", "right", "right", "right", "left"):
        table.add_column(justify=justify, no_wrap=True)
    heads = ("a", "Q", "ξH", "Q+ξH") if compact else ("a", "Q(s,a)", "ξ·H(s,a)", "Q + ξH")
    table.add_row(*(Text(h, style="dim") for h in heads), "")
    for name, q, xh, total, mark in explain.table_rows(r, exact):
        style = "bold reverse" if mark else ""
        table.add_row(Text(name, style=style), q, xh, Text(total, style="bold" if mark else ""),
                      Text("◀" if mark else ""))  # fmt: skip
    choice = Text(explain.short_choice(r, exact) if compact else explain.choice_text(r, exact),
                  style="bold" if r.explored else "")  # fmt: skip
    why = Text(explain.short_why(r, exact) if compact else explain.why(r, exact),
               style="bold magenta" if r.h_decided else "")  # fmt: skip
    outcome = Text(f"r = {explain.signed(r.reward)}{_reward_kind(r)}  " if compact
                   else f"{explain.reward_text(r)}  ")
    outcome.stylize("bold red" if r.backed_off else "bold green" if r.terminal else "", 0, None)
    outcome.append(f"s′ = {explain.state_text(r.next_state)} = {r.next_state.index}")
    side = [choice, why, outcome]
    if compact:  # the number eq. (1) needs, beside the table (the update line is full)
        side.append(Text(explain.max_next_text(r, exact), style="cyan"))
    body = Table.grid(padding=(0, 2), expand=False)
    body.add_column(no_wrap=True)
    body.add_column(ratio=1)
    body.add_row(table, Group(*side))
    update = Text("eq. (1) ", style="bold")
    update.append(explain.update_text(r, exact), style="bold cyan")
    if not compact:
        update.append(f"   {explain.max_next_text(r, exact)}; H is not in it", style="dim")
    lines = [head, state, body, update]
    if info.ended is not None:
        e = info.ended
        if compact:  # in place of the head line: seven lines in all
            lines[0] = Text(f"{ALGORITHMS[info.algorithm]} · episode {e.episode}: "
                            f"{'cut' if e.truncated else 'the goal'} after "
                            f"{explain.plural(e.steps, 'action')}, "
                            f"return {explain.num(e.total)} · n: next", style="bold green")
        else:
            lines.append(Text(explain.episode_line(e) + ". n: the next episode",
                              style="bold green"))  # fmt: skip
    return Group(*lines)


def _reward_kind(r: StepRecord) -> str:
    return " goal" if r.terminal else " back-off" if r.backed_off else ""
