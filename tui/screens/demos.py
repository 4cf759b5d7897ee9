"""The list of recorded demonstrations, where one can be deleted."""

from __future__ import annotations

from textual.app import ComposeResult
from textual.binding import Binding
from textual.containers import Vertical
from textual.screen import ModalScreen
from textual.widgets import OptionList, Static
from textual.widgets.option_list import Option

from ..messages import DeleteDemonstration


class DemosScreen(ModalScreen[None]):
    """Shows (number, one-line summary) rows; `delete` posts DeleteDemonstration up."""

    BINDINGS = [
        Binding("delete,backspace,x", "delete", "delete"),
        Binding("escape,m,q", "close", "close"),
    ]

    def __init__(self, rows: list[tuple[int, str]]):
        super().__init__()
        self.rows = list(rows)

    def compose(self) -> ComposeResult:
        with Vertical(id="demos-body"):
            yield Static("Recorded demonstrations", id="demos-title")
            yield OptionList(*(Option(text, id=str(n)) for n, text in self.rows), id="demos-list")
            yield Static("↑/↓ choose · Del/x delete · Esc close", id="demos-foot")

    def on_mount(self) -> None:
        self.query_one(OptionList).focus()

    def action_delete(self) -> None:
        options = self.query_one(OptionList)
        index = options.highlighted
        if index is None:
            return
        option = options.get_option_at_index(index)
        options.remove_option_at_index(index)
        self.post_message(DeleteDemonstration(int(option.id)))
        if options.option_count == 0:
            self.dismiss(None)

    def action_close(self) -> None:
        self.dismiss(None)
