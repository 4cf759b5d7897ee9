"""The help screen: every key the app knows, with its alternates."""

from __future__ import annotations

from rich.table import Table
from textual.app import ComposeResult
from textual.binding import Binding
from textual.containers import VerticalScroll
from textual.screen import ModalScreen
from textual.widgets import Static

from ..keys import BROWSER_NOTE, help_rows

ABOUT = (
    "Drive the Pioneer to the goal (lower right) to record a demonstration; each key "
    "press is one action. HfDAQL spreads the demonstrated (state, action) pairs over "
    "the map as the heuristic H; the heat map shows it. The walkthrough: the lab, "
    "demonstrations (keys or t), the heuristic (o), then T or F5 for training, whose "
    "results follow there."
)
FOOT = ("Click a free cell of the map to start a demonstration there. Esc, ? or F1 closes "
        "this screen.")


class HelpScreen(ModalScreen[None]):
    """Lists the (keys, what they do) rows a screen gives (keys.help_rows), then the
    app's keys it left out."""

    BINDINGS = [
        Binding("escape,q", "app.close_modal('help')", "close help"),
        Binding("question_mark,f1", "app.toggle_modal('help')", "close help", show=False),
    ]
    modal_name = "help"  # what the app's toggle_modal knows it by

    def __init__(self, rows: list[tuple[str, str]], about: str = ABOUT, foot: str = FOOT):
        super().__init__()
        self.rows = rows
        self.about, self.foot = about, foot

    def compose(self) -> ComposeResult:
        table = Table(box=None, padding=(0, 2), show_header=True, header_style="bold")
        table.add_column("keys", no_wrap=True, style="bold cyan")
        table.add_column("what they do")
        listed = {keys for keys, _ in self.rows}
        # Every screen's help lists the app's keys (the lesson's among them) that it has
        # not listed itself: they work on every screen, and its footer shows some.
        ours = [b for b in type(self.app).BINDINGS if isinstance(b, Binding)]
        everywhere = [row for row in help_rows(ours) if row[0] not in listed]
        for keys, description in [*self.rows, *everywhere]:
            table.add_row(keys, description)
        with VerticalScroll(id="help-body"):
            if getattr(self.app, "browser", False):
                yield Static(BROWSER_NOTE, id="help-browser")
            yield Static(self.about, id="help-about")
            yield Static(table)
            yield Static(self.foot, id="help-foot")
