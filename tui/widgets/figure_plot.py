"""A plotext figure that is drawn again from its data whenever its size changes: the
title, the legend and the y title above the plot, the notes below it, all outside
the data. A drawing that fails becomes one line in the pane, never an exit.

    plot = FigurePlot(id="curves")
    plot.draw_with(lambda p, width, height: figures.plot_learning_curves(p, results))

plotext builds a figure in pure Python, which takes 0.2-0.6 s for a pane of the
app, and turning its text into the lines of the screen 15-80 ms more (more on a
loaded machine): on the event loop, every key waited behind them, ctrl+q included.
So a figure is built in a thread worker, on a plotext figure and a Rich console of
its own (plotext's figures are not meant to be shared between threads), one build
at a time in the whole app, down to the lines (Strips) the widget shows; the widget
never builds while it renders: it shows the last figure built until the one for its
current data, size and theme lands, and a flood of requests (a resize storm, a live
redraw a second) builds the first and the latest only.
"""

from __future__ import annotations

import io
import threading
from collections.abc import Callable
from dataclasses import dataclass

from rich.console import Console, Group, RenderableType
from rich.text import Text
from textual.message import Message
from textual.strip import Strip
from textual.style import Style as VisualStyle
from textual_plotext import PlotextPlot
from textual_plotext.plot import Plot

from ..figures import Drawn
from ..workers import Latest

Draw = Callable[[object, int, int], Drawn]  # (plt, width, height) -> what was drawn
MIN_PLOT_ROWS = 6
DEFAULT_SIZE = (100, 30)  # what a figure that was never laid out is drawn at
# One figure (or summary, tui/widgets/results_view.py) worked out at a time, whichever
# widget asks: they share the cores with a training, and the GIL with the event loop,
# which gets half of it beside one worker and a third beside two.
BUILDING = threading.Lock()


@dataclass(frozen=True)
class Request:
    """One drawing asked for: the `seq`-th request of its widget, for the widget's
    `generation`-th draw function, at a size and a theme, its lines in the pane's
    `style`; `build`: the plot's text too (False: only what is drawn, for a figure
    not on screen)."""

    seq: int
    generation: int
    width: int
    height: int
    theme: str
    style: VisualStyle
    build: bool = True

    @property
    def key(self) -> tuple:
        return (self.generation, self.width, self.height, self.theme)


class FigurePlot(PlotextPlot):
    """A figure drawn by a function of (plt, width, height) at the widget's size."""

    DEFAULT_CSS = """
    FigurePlot {
        width: 1fr;
        height: 1fr;
    }
    """

    @dataclass
    class Built(Message):
        """From the builder thread: what a request drew and built (or why it failed)."""

        request: Request
        drawn: Drawn | None
        shown: list[Strip] | None  # the lines, and them in the request's style
        styled: list[Strip] | None
        error: str

    class Updated(Message):
        """The figure on screen, or what it draws, changed (for the host)."""

        def __init__(self, plot: FigurePlot) -> None:
            super().__init__()
            self.plot = plot

    def __init__(self, draw: Draw | None = None, placeholder: str = "", **kwargs):
        super().__init__(**kwargs)
        self._draw = draw
        self.placeholder = placeholder
        # What the last drawing to land put on the plot, and why it failed ("" if it
        # did not): what is on screen, or about to be once it is built.
        self.drawn: Drawn | None = None
        self.error = ""
        self._generation = 0  # how many draw functions it was given
        self._floor = 0  # drawings of generations up to this one are thrown away
        self._seq = 0  # requests made
        self._landed = 0  # requests landed
        self._asked: tuple | None = None  # the key of the last build asked for
        self._shown: list[Strip] | None = None  # the lines of the last figure built
        self._shown_key: tuple | None = None
        self._styled: tuple | None = None  # (lines, width, style, them in that style)
        self._noted: tuple[tuple, list[Strip]] | None = None  # a note instead of a figure
        self._builds = Latest(self, self._build, group="figure")

    # -- what the host calls ------------------------------------------------------------------

    def on_unmount(self) -> None:
        # textual-plotext (1.0.1) subscribes every plot to the app's theme signal when it
        # is mounted and never unsubscribes. The signal's WeakKeyDictionary keeps the
        # plot's callback, and the callback keeps the plot: every figure of every screen
        # ever closed (its plotext figure, its data, its drawing) stayed for good.
        self.app.theme_changed_signal.unsubscribe(self)

    def draw_with(self, draw: Draw | None, placeholder: str = "") -> None:
        """Draw with `draw` from now on (None: show `placeholder`). What it draws is
        worked out at once in the builder, shown or not (a hidden tab), and built
        too when the figure is on screen; until then the last figure stays."""
        self._draw, self.placeholder = draw, placeholder
        self._generation += 1
        if draw is None:
            self.drawn, self.error = None, ""
            self._floor = self._generation
            self._shown = self._shown_key = self._asked = None
        else:
            width, height = self.size
            if not (width and height):
                width, height = DEFAULT_SIZE
            self._request(width, height, build=self.screen.is_current and self.is_on_screen)
        self.refresh()

    @property
    def settled(self) -> bool:
        """Every drawing asked for has landed."""
        return self._landed == self._seq

    @property
    def current(self) -> bool:
        """What it shows is its latest drawing at its size and theme."""
        return self._draw is None or self._shown_key == self._key()

    # -- drawing --------------------------------------------------------------------------------

    def _key(self) -> tuple:
        width, height = self.size
        return (self._generation, width, height, self._get_plotext_theme_name(self.app.theme))

    def _request(self, width: int, height: int, build: bool = True) -> None:
        self._seq += 1
        request = Request(self._seq, self._generation, width, height,
                          self._get_plotext_theme_name(self.app.theme), self.visual_style,
                          build)  # fmt: skip
        if build:
            self._asked = request.key
        self._builds.request(request, self._draw)

    def _lines(self) -> list[Strip]:
        """What the pane shows now, line by line; a build is asked for if the figure
        shown is not the one for the current drawing, size and theme."""
        if self._draw is None:
            return self._note(self.placeholder)
        key = self._key()
        if key != self._shown_key and key != self._asked and key[1] and key[2]:
            self._request(key[1], key[2])
        if self._shown is None:
            return self._note("drawing the figure …")
        return self._shown

    def _note(self, text: str) -> list[Strip]:
        """A dim line instead of a figure (made once for its text and width)."""
        key = (text, self.size.width)
        if self._noted is None or self._noted[0] != key:
            self._noted = (key, _strips(Text(text, style="dim"), self.size.width))
        return self._noted[1]

    def render_line(self, y: int) -> Strip:
        # The Line API: the figure's lines come built from the worker; here they only
        # take the pane's colours and width.
        lines, width, visual = self._lines(), self.size.width, self.visual_style
        styled = self._styled
        if styled is None or styled[0] is not lines or styled[1:3] != (width, visual):
            styled = self._styled = (lines, width, visual, _styled(lines, width, visual))
        if 0 <= y < len(styled[3]):
            return styled[3][y]
        return Strip.blank(width, visual.rich_style)

    def text(self) -> str:
        """The figure shown, as plain text (for tests and whoever reads the screen)."""
        return "\n".join(line.text for line in self._lines())

    def _build(self, request: Request, draw: Draw) -> None:
        """In the builder thread: draw on a plotext figure of its own, build, render to
        lines, post."""
        drawn = shown = styled = None
        error = ""
        with BUILDING:
            console = Console(file=io.StringIO(), width=request.width, height=request.height,
                              color_system="truecolor", force_terminal=True,
                              legacy_windows=False)  # fmt: skip
            try:
                p = Plot()
                drawn = draw(p, request.width, request.height)
                if request.build:
                    shown = _strips(_figure(p, drawn, request, console), request.width,
                                    console)  # fmt: skip
            except Exception as exc:  # a figure must never take the app down with it
                error = f"{type(exc).__name__}: {exc}"
                shown = _strips(Text(f"this figure could not be drawn at {request.width} × "
                                     f"{request.height}: {error}", style="bold red"),
                                request.width, console)  # fmt: skip
            if shown is not None:
                styled = _styled(shown, request.width, request.style)
        self.post_message(self.Built(request, drawn, shown, styled, error))

    def on_figure_plot_built(self, message: Built) -> None:
        message.stop()
        request = message.request
        self._landed = max(self._landed, request.seq)
        if self._draw is None or request.generation <= self._floor:
            return
        # Requests land in order: each is newer than what is shown, even if an even
        # newer one is on its way (a live figure redrawn faster than it builds).
        if message.error:
            self.log.error(f"figure {self.id}: {message.error}")
        self.drawn, self.error = message.drawn, message.error
        if request.build or message.error:
            self._shown, self._shown_key = message.shown, request.key
            self._styled = (message.shown, request.width, request.style, message.styled)
            self.refresh()
        self.post_message(self.Updated(self))


def _strips(renderable: RenderableType, width: int, console: Console | None = None) -> list[Strip]:
    """`renderable` as the lines of a pane `width` columns wide."""
    width = max(width, 1)
    if console is None:
        console = Console(file=io.StringIO(), width=width, color_system="truecolor",
                          force_terminal=True, legacy_windows=False)  # fmt: skip
    options = console.options.update(width=width, highlight=False)
    return [Strip(line) for line in console.render_lines(renderable, options, pad=False)]


def _styled(lines: list[Strip], width: int, style: VisualStyle) -> list[Strip]:
    """`lines` in a pane's colours (under their own), `width` columns each."""
    rich = style.rich_style
    return [line.apply_style(rich).crop_extend(0, width, rich) for line in lines]


def _figure(p: Plot, drawn: Drawn, request: Request, console: Console) -> RenderableType:
    """The head, the plot that fits under it and the notes, at the request's size."""
    width, height = request.width, request.height
    head = [Text(drawn.title, style="bold", no_wrap=True, overflow="ellipsis")]
    if drawn.keys:
        head.append(drawn.legend(width))
    if drawn.y_title:
        head.append(Text(f"▲ {drawn.y_title}", style="dim", no_wrap=True, overflow="ellipsis"))
    notes = [Text(note) for note in drawn.notes if note]
    used = sum(len(t.wrap(console, width)) for t in head + notes)
    rows = height - used
    if rows < MIN_PLOT_ROWS:
        return Group(*head, Text(f"(the plot needs {MIN_PLOT_ROWS + used} rows: the pane "
                                 f"has {height})", style="dim"), *notes)  # fmt: skip
    p.plotsize(width, rows)
    p._set_size(width, rows)  # as textual-plotext does: the size sticks only so
    p.theme(request.theme)
    plot = Text.from_ansi(p.build().rstrip("\n"), no_wrap=True)
    return Group(*head, plot, *notes)
