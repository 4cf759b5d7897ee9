"""Figure 5 on screen: the first episode of each algorithm in one session, side by side
when the pane is wide enough (else one under the other), or the three paths on one
map (`toggle_one_map`; the view it opens with while the lesson is open, where the
rooms do not fit side by side and the map has square cells), as `tui.footprints`
draws it; it scrolls with ↑ ↓ PageUp PageDown, and `play` animates the three
episodes together, step by step, with their step counters.

    view = FootprintsView(lab)
    view.show(results, session=0)
    view.play()                      # again: stop, back to the whole episodes
"""

from __future__ import annotations

from rich.text import Text
from textual.geometry import Size
from textual.message import Message
from textual.scroll_view import ScrollView
from textual.strip import Strip

from hfdlab.core.experiment import Results
from hfdlab.sim.lab import Lab

from .. import footprints

FPS = 20
PLAY_SECONDS = 20.0  # the longest first episode plays in about this long
MIN_RATE = 2  # but at least this many actions a frame


class FootprintsView(ScrollView, can_focus=True):
    """The first episodes of one session on the room, one panel per algorithm."""

    DEFAULT_CSS = """
    FootprintsView {
        height: 1fr;
        scrollbar-size: 1 1;
    }
    """

    class Stopped(Message):
        """The animation ended or was stopped."""

    class Switched(Message):
        """The view went from the one map to a room each, or back (the keys differ)."""

    def __init__(self, lab: Lab, **kwargs):
        super().__init__(**kwargs)
        self.lab = lab
        self.episodes: list[footprints.Episode] = []
        self.session = 0
        self.step: int | None = None  # None: the whole episodes; else the animation's step
        self.error = ""
        # The three paths on one map (True), one panel each (False), or None: the one
        # map while the lesson is open (its pane takes the width, and PgUp PgDn, which
        # a room each needs), where the rooms do not fit side by side but it has
        # square cells.
        self.one_map: bool | None = None
        self.lesson_open = False
        self.combined = False  # what is drawn now
        self._strips: list[Strip] = []
        self._width = 0
        self._drawn_for: tuple | None = None
        self._timer = None

    def on_mount(self) -> None:
        self._timer = self.set_interval(1 / FPS, self._tick, pause=True)

    # -- what the host calls ------------------------------------------------------------

    def show(self, results: Results | None, session: int = 0) -> None:
        self.stop()
        self.session = session
        self.episodes = footprints.first_episodes(results, session) if results else []
        self._invalidate()

    def set_lab(self, lab: Lab) -> None:
        self.lab = lab
        self._invalidate()

    @property
    def playing(self) -> bool:
        return self.step is not None

    @property
    def longest(self) -> int:
        return max((e.steps for e in self.episodes), default=0)

    def play(self) -> None:
        """Start the animation from the first action, or stop it if it runs."""
        if self.playing:
            self.stop()
            return
        if not self.longest:
            return
        self.step = 0
        self._invalidate()
        if self._timer is not None:
            self._timer.resume()

    def stop(self) -> None:
        if self._timer is not None:
            self._timer.pause()
        if self.step is not None:
            self.step = None
            self._invalidate()
            self.post_message(self.Stopped())

    def set_lesson_open(self, lesson_open: bool) -> None:
        if lesson_open != self.lesson_open:
            self.lesson_open = lesson_open
            self._invalidate()

    def toggle_one_map(self) -> None:
        """From the one map to a panel each, or back."""
        self._ensure()
        self.one_map = not self.combined
        self._invalidate()

    def scroll_to_panel(self, n: int) -> None:
        """Bring the n-th panel's top into view (one under the other; side by side they
        are all in view)."""
        self._ensure()
        shape = footprints.layout(self._width, len(self.episodes), self.lab.nx)
        if not shape.side_by_side and not self.combined:
            self.scroll_to(y=n * (self.lab.ny + 3), animate=False)

    @property
    def rate(self) -> int:
        """Actions a frame while playing."""
        return max(MIN_RATE, round(self.longest / (PLAY_SECONDS * FPS)))

    def _tick(self) -> None:
        if self.step is None:
            return
        self.step += self.rate
        if self.step >= self.longest:
            self.stop()
        else:
            self._invalidate()

    # -- drawing --------------------------------------------------------------------------

    def _invalidate(self) -> None:
        self._drawn_for = None
        # On screen it is drawn now (its size decides the scrolling); in a hidden tab
        # (a live redraw a second) only when it is shown.
        if self.region:
            self._ensure()
        self.refresh()

    def _ensure(self) -> None:
        # The whole width, scrollbar included: the layout must not depend on whether a
        # scrollbar shows, which depends on the layout. If the figure is taller than
        # the pane, the scrollbar takes its column and the figure is drawn narrower.
        full, rows = max(self.region.width, 1), self.region.height
        key = (full, rows, self.step, id(self.lab), len(self.episodes), self.one_map,
               self.lesson_open)  # fmt: skip
        if self._drawn_for == key:
            return
        self._drawn_for = key
        if not self.episodes:
            self._strips = []
        else:
            try:
                bar = self.styles.scrollbar_size_vertical
                one = full
                if footprints.one_map_height(self.lab, self.episodes, one) > rows:
                    one = max(full - bar, 1)
                combined = self.one_map
                if combined is None:
                    combined = self.lesson_open and footprints.prefers_one_map(
                        one, len(self.episodes), self.lab.nx)  # fmt: skip
                if combined != self.combined:
                    self.combined = combined
                    self.post_message(self.Switched())
                if combined:
                    width = one
                    self._strips = footprints.draw_one_map(self.lab, self.episodes, width,
                                                           self.step)  # fmt: skip
                else:
                    width = full
                    if footprints.height(self.lab, len(self.episodes), width) > rows:
                        width = max(full - bar, 1)
                    self._strips = footprints.draw(self.lab, self.episodes, width, self.step)
                self._width = width
                self.error = ""
            except Exception as exc:  # a figure must never take the app down with it
                self.error = f"{type(exc).__name__}: {exc}"
                self.log.error(f"Figure 5: {self.error}")
                line = Text(f"Figure 5 could not be drawn: {self.error}", style="bold red")
                self._strips = [Strip(line.render(self.app.console))]
        widest = max((s.cell_length for s in self._strips), default=0)
        self.virtual_size = Size(widest, len(self._strips))

    def on_resize(self) -> None:
        self._invalidate()

    def render_line(self, y: int) -> Strip:
        self._ensure()
        scroll_x, scroll_y = self.scroll_offset
        row = y + scroll_y
        width = self.size.width
        if not 0 <= row < len(self._strips):
            return Strip.blank(width, self.rich_style)
        strip = self._strips[row].apply_style(self.rich_style)  # the pane's background
        return strip.crop_extend(scroll_x, scroll_x + width, self.rich_style)

    def text(self) -> str:
        """The figure as plain text (for tests and for whoever reads the screen)."""
        self._ensure()
        return "\n".join(strip.text for strip in self._strips)
