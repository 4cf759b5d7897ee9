"""Every value of H in one cell, with where it came from: the H inspector's full list."""

from __future__ import annotations

from rich.console import Group
from rich.text import Text
from textual.app import ComposeResult
from textual.binding import Binding
from textual.containers import VerticalScroll
from textual.screen import ModalScreen
from textual.widgets import Static


class CellSourcesScreen(ModalScreen[None]):
    """The (heading, action, value, source) lines of a cell; Esc or Enter closes."""

    BINDINGS = [Binding("escape,enter,q", "close", "close")]

    def __init__(self, i: int, j: int, lines: list[Text]):
        super().__init__()
        self.i, self.j, self.lines = i, j, lines

    def compose(self) -> ComposeResult:
        head = Text(f"H at cell (i {self.i}, j {self.j}): every value and where it came "
                    f"from", style="bold")  # fmt: skip
        how = Text("η·τ^(n+d): n turns from the demonstrated heading, d cells from the "
                   "demonstrated cell over free floor; of several, the first demonstrated "
                   "keeps the largest.", style="dim")  # fmt: skip
        with VerticalScroll(id="hcell-body"):
            yield Static(Group(head, how, Text(""), *self.lines))
            yield Static(Text("Esc or Enter closes.", style="dim"), id="hcell-foot")

    def action_close(self) -> None:
        self.dismiss(None)
