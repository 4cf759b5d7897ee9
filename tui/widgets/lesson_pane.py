"""The lesson pane: one chapter of the lesson with its live values, the thing to try,
and what the lesson noticed. Beside the map at 120 columns and more, over the lower
part of the screen below that; the app mounts one on whichever screen is on view and
tells it what to show (attributes down). All text is plain: a lesson file's text is
never read as markup.
"""

from __future__ import annotations

from rich.console import Group
from rich.text import Text
from textual.containers import VerticalScroll
from textual.widgets import Static

from ..lesson_state import LessonState

KEYS = "PgUp: back · L: close · ?: keys"


class LessonPane(VerticalScroll, can_focus=False):
    """Shows a :class:`LessonState`."""

    DEFAULT_CSS = """
    LessonPane {
        dock: right;
        width: 38;
        height: 1fr;
        margin: 1 0 1 0;
        padding: 0 1;
        background: $panel;
        border-left: tall $accent;
        scrollbar-size: 1 1;
    }
    LessonPane.-narrow {
        dock: bottom;
        layer: lesson;
        width: 100%;
        height: 45%;
        max-height: 14;
        margin: 0 0 1 0;
        border-left: none;
        border-top: tall $accent;
    }
    """

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self._state: LessonState | None = None

    def compose(self):
        yield Static(id="lesson-body")

    def on_mount(self) -> None:
        self._draw()

    def show(self, state: LessonState) -> None:
        self._state = state
        self._draw()

    def _draw(self) -> None:
        bodies = self.query("#lesson-body")
        if self._state is not None and bodies:
            bodies.first(Static).update(render(self._state))


def render(state: LessonState) -> Group:
    chapter = state.chapter
    n, total = state.chapter_index + 1, len(state.lesson.chapters)
    head = Text(f"chapter {n} of {total} · {state.lesson.title}", style="dim", no_wrap=True,
                overflow="ellipsis")  # fmt: skip
    title = Text(chapter.title, style="bold reverse")
    parts: list = [head, title, Text(state.fill(chapter.text))]
    if chapter.equations:
        eqs = Text()
        for line in chapter.equations:
            eqs.append(state.fill(line) + "\n", style="bold cyan")
        eqs.rstrip()
        parts += [Text(""), eqs]
    tried = chapter.tried
    if tried is not None:
        parts.append(Text(""))
        if state.done:
            parts.append(Text("✓ " + state.noticed, style="bold green"))
        else:
            line = Text("Try: ", style="bold yellow")
            line.append(state.fill(tried.say), style="yellow")
            progress = state.progress()
            if progress:
                line.append(f"  ({progress})", style="dim")
            parts.append(line)
    where = "PgDn: next" if not state.last else "the last chapter"
    parts += [Text(""), Text(f"{where} · {KEYS}", style="dim")]
    return Group(*parts)
