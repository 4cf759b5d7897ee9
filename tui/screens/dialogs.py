"""Small modal dialogs: a file path to save to or open, and a yes/no question. Their
text may quote a path or a file: it is shown as plain text (never read as markup),
its control characters as escapes."""

from __future__ import annotations

from textual.app import ComposeResult
from textual.binding import Binding
from textual.containers import Vertical
from textual.screen import ModalScreen
from textual.widgets import Input, Static

from ..safe_text import safe_text


class PathScreen(ModalScreen[str | None]):
    """Asks for a file path; dismisses with the path typed, or None when cancelled."""

    BINDINGS = [Binding("escape", "cancel", "cancel")]

    def __init__(self, title: str, default: str, hint: str = ""):
        super().__init__()
        self.title_text = title
        self.default = default
        self.hint = hint

    def compose(self) -> ComposeResult:
        with Vertical(id="dialog-body"):
            yield Static(safe_text(self.title_text), id="dialog-title")
            yield Input(value=self.default, id="dialog-input")
            foot = "Enter: OK · Esc: cancel"
            yield Static(safe_text(f"{self.hint}\n{foot}" if self.hint else foot, lines=True),
                         id="dialog-foot")  # fmt: skip

    def on_mount(self) -> None:
        self.query_one(Input).focus()

    def on_input_submitted(self, event: Input.Submitted) -> None:
        event.stop()
        path = event.value.strip()
        if path:
            self.dismiss(path)

    def action_cancel(self) -> None:
        self.dismiss(None)


class ConfirmScreen(ModalScreen[bool]):
    """A yes/no question: y is yes, n or Esc is no (Enter alone never says yes)."""

    BINDINGS = [
        Binding("y", "answer(True)", "yes"),
        Binding("n,escape", "answer(False)", "no"),
    ]

    def __init__(self, question: str, yes: str = "yes", no: str = "no"):
        super().__init__()
        self.question = question
        self.yes, self.no = yes, no

    def compose(self) -> ComposeResult:
        with Vertical(id="dialog-body"):
            yield Static(safe_text(self.question), id="dialog-title")
            yield Static(f"y: {self.yes} · n / Esc: {self.no}", id="dialog-foot")

    def action_answer(self, yes: bool) -> None:
        self.dismiss(yes)


class RestoreScreen(ModalScreen[str | None]):
    """Offers an autosave left by an app that did not end cleanly: r restores it ("restore"),
    d deletes it and starts fresh ("discard"), Esc starts fresh and keeps it for the
    next start (None)."""

    BINDINGS = [
        Binding("r", "answer('restore')", "restore"),
        Binding("d", "answer('discard')", "start fresh"),
        Binding("escape", "answer(None)", "later"),
    ]

    def __init__(self, question: str):
        super().__init__()
        self.question = question

    def compose(self) -> ComposeResult:
        with Vertical(id="dialog-body"):
            yield Static(safe_text(self.question, lines=True), id="dialog-title")
            yield Static("r: restore it · d: start fresh (delete it) · Esc: start fresh, "
                         "ask again next time", id="dialog-foot")

    def action_answer(self, answer: str | None) -> None:
        self.dismiss(answer)
