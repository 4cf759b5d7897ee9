"""A plotext figure that is drawn again from its data whenever its size changes: the
title, the legend and the y title above the plot, the notes below it, all outside
the data. A drawing that fails becomes one line in the pane, never an exit.

    plot = FigurePlot(id="curves")
    plot.draw_with(lambda p, width, height: figures.plot_learning_curves(p, results))
"""

from __future__ import annotations

from collections.abc import Callable

from rich.console import Group, RenderableType
from rich.text import Text
from textual_plotext import PlotextPlot

from ..figures import Drawn

Draw = Callable[[object, int, int], Drawn]  # (plt, width, height) -> what was drawn
MIN_PLOT_ROWS = 6


class FigurePlot(PlotextPlot):
    """A figure drawn by a function of (plt, width, height) at the widget's size."""

    DEFAULT_CSS = """
    FigurePlot {
        width: 1fr;
        height: 1fr;
    }
    """

    def __init__(self, draw: Draw | None = None, placeholder: str = "", **kwargs):
        super().__init__(**kwargs)
        self._draw = draw
        self.placeholder = placeholder
        self.drawn: Drawn | None = None  # what the last drawing put on the plot
        self.error = ""  # why the last drawing failed, "" when it did not
        self._cache: tuple[tuple, RenderableType] | None = None

    def on_unmount(self) -> None:
        # textual-plotext (1.0.1) subscribes every plot to the app's theme signal when it
        # is mounted and never unsubscribes. The signal's WeakKeyDictionary keeps the
        # plot's callback, and the callback keeps the plot: every figure of every screen
        # ever closed (its plotext figure, its data, its drawing) stayed for good.
        self.app.theme_changed_signal.unsubscribe(self)

    def draw_with(self, draw: Draw | None, placeholder: str = "") -> None:
        """Draw with `draw` from now on (None: show `placeholder`), at once."""
        self._draw, self.placeholder = draw, placeholder
        self._cache = None
        self.drawn, self.error = None, ""
        if draw is not None:  # what it shows is known before its first frame (or a hidden tab)
            try:
                self._plot.clear_figure()
                self.drawn = draw(self._plot, self.size.width or 100, self.size.height or 30)
            except Exception as exc:
                self.error = f"{type(exc).__name__}: {exc}"
        self.refresh()

    def render(self) -> RenderableType:
        width, height = self.size
        if self._draw is None:
            return Text(self.placeholder, style="dim")
        key = (width, height, self._get_plotext_theme_name(self.app.theme))
        if self._cache is not None and self._cache[0] == key:
            return self._cache[1]
        try:
            shown = self._figure(width, height, key[2])
            self.error = ""
        except Exception as exc:  # a figure must never take the app down with it
            self.error = f"{type(exc).__name__}: {exc}"
            self.log.error(f"figure {self.id}: {self.error}")
            shown = Text(f"this figure could not be drawn at {width} × {height}: {self.error}",
                         style="bold red")  # fmt: skip
        self._cache = (key, shown)
        return shown

    def _figure(self, width: int, height: int, theme: str) -> RenderableType:
        p = self._plot
        p.clear_figure()
        drawn = self._draw(p, width, height)
        self.drawn = drawn
        head = [Text(drawn.title, style="bold", no_wrap=True, overflow="ellipsis")]
        if drawn.keys:
            head.append(drawn.legend(width))
        if drawn.y_title:
            head.append(Text(f"▲ {drawn.y_title}", style="dim", no_wrap=True,
                             overflow="ellipsis"))  # fmt: skip
        notes = [Text(note) for note in drawn.notes if note]
        used = sum(len(t.wrap(self.app.console, width)) for t in head + notes)
        rows = height - used
        if rows < MIN_PLOT_ROWS:
            return Group(*head, Text(f"(the plot needs {MIN_PLOT_ROWS + used} rows: the pane "
                                     f"has {height})", style="dim"), *notes)  # fmt: skip
        p.plotsize(width, rows)
        p._set_size(width, rows)  # as textual-plotext does: the size sticks only so
        p.theme(theme)
        plot = Text.from_ansi(p.build().rstrip("\n"), no_wrap=True)
        return Group(*head, plot, *notes)
