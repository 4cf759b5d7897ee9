"""The lesson pane: one chapter of the lesson with its live values, the thing to try,
and what the lesson noticed. Beside the map at 120 columns and more; below that, nine
lines over the map (the map scrolls to keep the robot in view). The app mounts one on
whichever screen is on view and tells it what to show (attributes down). All text is
plain: a lesson file's text is never read as markup.
"""

from __future__ import annotations

from rich.console import Group
from rich.text import Text
from textual.containers import VerticalScroll
from textual.widgets import Static

from ..lesson_state import LessonState

KEYS = "PgUp: back · L: close · ?: keys"
SCROLL_KEYS = "{ } scroll"  # the pane's border says them


class LessonPane(VerticalScroll, can_focus=False):
    """Shows a :class:`LessonState`."""

    DEFAULT_CSS = """
    LessonPane {
        dock: right;
        width: 38;
        margin: 1 0 1 0;
        padding: 0 1;
        background: $panel;
        border-left: tall $accent;
        scrollbar-size: 1 1;
    }
    LessonPane.-narrow {
        dock: top;
        width: 100%;
        height: 9;
        margin: 0;
        border-left: none;
        border-bottom: tall $accent;
    }
    """

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self._state: LessonState | None = None
        self._drawn: tuple | None = None  # what the body shows now (see _draw)

    def compose(self):
        yield Static(id="lesson-body")

    def on_mount(self) -> None:
        self._draw()

    def show(self, state: LessonState) -> None:
        self._state = state
        self._draw()

    def scroll_page(self, by: int) -> None:
        """A page of the chapter down (1) or up (-1), less a line to keep the place."""
        self.scroll_relative(y=by * max(self.scrollable_content_region.height - 1, 1),
                             animate=False)  # fmt: skip

    def on_resize(self) -> None:
        self._draw()  # the equations wrap at the new width

    def _draw(self) -> None:
        # Every key and every move of the robot asks for a redraw: the body is updated
        # (laid out and wrapped again) only when what it shows has changed.
        bodies = self.query("#lesson-body")
        narrow = self.has_class("-narrow")
        self.border_subtitle = SCROLL_KEYS if narrow else ""
        if self._state is not None and bodies:
            width = self.scrollable_content_region.width
            drawing = render(self._state, narrow, width)  # equations wrap at the width
            shown = _signature(drawing)
            if shown != self._drawn:
                self._drawn = shown
                bodies.first(Static).update(drawing)


def _signature(drawing: Group) -> tuple:
    """What a drawing shows: its texts with their styles, in order."""
    parts = []
    for part in drawing.renderables:
        if isinstance(part, Group):
            parts.append(_signature(part))
        else:
            parts.append((part.plain, str(part.style), tuple(part.spans)))
    return tuple(parts)


def wrap_equation(line: str, width: int) -> list[str]:
    """The line cut to `width` only at a space beside an operator (+ − = ← · ≠ …), so
    never inside a number or a name such as "max Q(s′,·)"; the lines after the first are
    indented. A piece longer than the width stays whole (the pane folds it)."""
    words = line.split(" ")
    pieces = [words[0]]
    for word in words[1:]:
        before, after = pieces[-1], word
        if (after[:1] in OPERATORS or before[-1:] in OPERATORS) and before.strip():
            pieces.append(word)
        else:
            pieces[-1] += " " + word
    if width <= 0:
        return [" ".join(pieces)]
    lines = [pieces[0]]
    for piece in pieces[1:]:
        if len(lines[-1]) + 1 + len(piece) <= width:
            lines[-1] += " " + piece
        else:
            lines.append("  " + piece)
    return lines


OPERATORS = set("+−-=←→≠≤≥<>×·/")


def render(state: LessonState, narrow: bool = False, width: int = 0) -> Group:
    """The chapter: its text, equations and thing to try. Narrow (a few lines over the
    map), the thing to try and the equations come first and the text follows."""
    chapter = state.chapter
    n, total = state.chapter_index + 1, len(state.lesson.chapters)
    where = "PgDn: next" if not state.last else "the last chapter"
    if narrow:
        head = Text(f"{n}/{total} ", style="dim")
        head.append(chapter.title, style="bold reverse")
        head.append(f"  {where} · L: close · {SCROLL_KEYS}", style="dim")
    else:  # the lesson's title whole (it wraps), then the chapter's
        title = Text(f"chapter {n} of {total}: ", style="dim")
        title.append(chapter.title, style="bold reverse")
        head = Group(Text(state.lesson.title, style="dim"), title)
    text = Text(state.fill(chapter.text))
    unknown = state.unknown()
    if unknown:  # what a "—" stands for
        text.append(f"\n({unknown})", style="dim")
    eqs = Text()
    for line in chapter.equations:
        for part in wrap_equation(state.fill(line), width):
            eqs.append(part + "\n", style="bold cyan")
    eqs.rstrip()
    tried = chapter.tried
    todo = None
    if tried is not None:
        if state.done:
            todo = Text("✓ " + state.noticed, style="bold green")
        else:
            todo = Text("Try: ", style="bold yellow")
            todo.append(state.fill(tried.say), style="yellow")
            waiting = state.waiting_for()
            if waiting:
                todo.append(f" {waiting}", style="bold yellow")
            progress = state.progress()
            if progress:
                todo.append(f"  ({progress})", style="dim")
    if narrow:
        return Group(head, *(p for p in (todo, eqs, text) if p is not None and p.plain))
    parts: list = [head, text]
    if eqs.plain:
        parts += [Text(""), eqs]
    if todo is not None:
        parts += [Text(""), todo]
    parts += [Text(""), Text(f"{where} · {KEYS} · {SCROLL_KEYS}", style="dim")]
    return Group(*parts)
