"""The list of recorded demonstrations, where one can be deleted."""

from __future__ import annotations

from textual.app import ComposeResult
from textual.binding import Binding
from textual.containers import Vertical
from textual.screen import ModalScreen
from textual.widgets import OptionList, Static
from textual.widgets.option_list import Option

from ..messages import DeleteDemonstration
from ..safe_text import safe_text


class DemosScreen(ModalScreen[None]):
    """Shows (number, one-line summary) rows; `delete` posts DeleteDemonstration up."""

    BINDINGS = [
        Binding("delete,backspace,x", "delete", "delete"),
        Binding("escape,q", "app.close_modal('demos')", "close"),
        Binding("m", "app.toggle_modal('demos')", "close", show=False),
    ]
    modal_name = "demos"  # what the app's toggle_modal knows it by

    def __init__(self, rows: list[tuple[int, str]]):
        super().__init__()
        self.rows = list(rows)

    def compose(self) -> ComposeResult:
        with Vertical(id="demos-body"):
            yield Static("Recorded demonstrations", id="demos-title")
            # A row quotes a demonstration's source, which a file may hold: plain text.
            yield OptionList(*(Option(safe_text(text), id=str(n)) for n, text in self.rows),
                             id="demos-list")  # fmt: skip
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
            self.app.close_modal(self.modal_name)
