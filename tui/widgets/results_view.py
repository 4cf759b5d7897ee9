"""The paper's figures of one experiment, drawn from its Results (nothing is re-run):
Figure 3 the learning curves, Figure 4 the t against HfDAQL (core.stats' default test,
the paired t; the figure names it), Figure 5 the first episode of each algorithm on the
room, and the summary table of `hfdlab train` with its intervals and tests.

    view = ResultsView(lab)          # shows "no results yet"
    view.show(results)               # any core Results, finished or stopped

A stopped run's figures come from the sessions in which every algorithm finished
(or, if none did, from the episodes that every session reached), and say so.
Extra panes (TabPane) given to the constructor become more tabs. Every figure is
drawn again from the data whenever its size changes, and a drawing that fails is a
line in its pane. The figures and the summary's statistics are worked out in
thread workers (a live redraw cost the event loop half a second): each pane shows
what it had until its new content lands; `settled` says when all of it has. `f`
saves the figure shown (once it is drawn): the screen as SVG and, with matplotlib
(the `figures` extra), the publication figure as PNG and PDF.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
from rich import box
from rich.console import Group
from rich.text import Text
from textual import work
from textual.app import ComposeResult
from textual.containers import ScrollableContainer, Vertical, VerticalScroll
from textual.message import Message
from textual.widget import Widget
from textual.widgets import Static, TabbedContent, TabPane

from hfdlab.core import stats
from hfdlab.core.demo_sets import describe_sets
from hfdlab.core.experiment import Results
from hfdlab.core.figures import (
    PAPER_FIRST_EPISODE,
    SHORT,
    finished_part,
    visits,
)
from hfdlab.sim.lab import Lab

from .. import figures
from ..keys import RESULTS_BINDINGS, SCROLLS
from ..lesson_mode import lesson_takes
from ..safe_text import printable
from ..train_view import statistics_lines, summary_cells, summary_table
from ..workers import Latest
from .figure_plot import BUILDING, FigurePlot
from .footprints_view import FootprintsView

__all__ = ["FIGURES", "FIGURE_FILES", "ResultsView", "finished_part", "visits"]

FIGURES = ("curves", "t", "footprint", "summary")
# The figures and the files they are saved to (without the suffix); the publication
# figure of each, by its number in the paper.
FIGURE_FILES = {"curves": "fig3-learning-curves", "t": "fig4-t-statistics",
                "footprint": "fig5-first-episodes", "summary": "summary", "policy": "policy"}
PUBLISHED = {"curves": 3, "t": 4, "footprint": 5}

class ResultsView(Widget):
    """Figures 3, 4 and 5 and the summary of a :class:`Results`."""

    BINDINGS = RESULTS_BINDINGS  # their help: the hosts' help screens

    def __init__(self, lab: Lab, *panes: TabPane, **kwargs):
        super().__init__(**kwargs)
        self.lab = lab
        self._panes = panes
        self.results: Results | None = None  # as given to show()
        self.shown: Results | None = None  # the part the figures show
        self.note = ""
        # The summary table shown, for whoever needs the numbers (tests).
        self.headers: tuple[str, ...] = ()
        self.rows: list[tuple[str, ...]] = []
        self._summaries = Latest(self, self._summarise, group="results-summary")
        self._summary_asked = self._summary_landed = 0  # requests made, and landed
        self._summary_floor = 0  # summaries asked for up to this one are thrown away
        self._save_waits = False  # `f` waits for the figure on view to be drawn
        # Figure 3 opens with the moving mean (its window in the title): raw means of
        # 10 sessions jump by an order of magnitude from episode to episode; m shows them.
        self.curves_view = figures.CurvesView(smooth=True)
        self.algorithm = 0
        self.session = 0
        self.save_folder: Path | None = None  # where `f` saves (None: the current folder)
        self.saved: list[Path] = []  # the files the last save wrote

    def compose(self) -> ComposeResult:
        yield Static("no results yet", id="results-none")
        with TabbedContent(id="results-tabs"):
            with TabPane("Fig. 3 curves", id="results-curves"):
                yield FigurePlot(id="results-curves-plot")
            with TabPane("Fig. 4 t test", id="results-t"):
                yield FigurePlot(id="results-t-plot")
            with (TabPane("Fig. 5 first episodes", id="results-footprint"),
                  Vertical(id="results-footprint-box")):  # fmt: skip
                yield FootprintsView(self.lab, id="results-footprints")
                yield Static(id="results-footprint-info")
            with TabPane("summary", id="results-summary"), VerticalScroll(id="results-summary-box"):
                yield Static(id="results-summary-table")
            yield from self._panes

    def on_mount(self) -> None:
        self._show_placeholder()

    # -- what the host calls ----------------------------------------------------------------

    def show(self, results: Results | None, live: bool = False) -> None:
        """Draw every figure of `results` (None: back to "no results yet"); `live`: the
        records so far of a run under way."""
        self.results = results
        self.shown, self.note = (finished_part(results, live) if results is not None
                                 else (None, ""))  # fmt: skip
        if self.shown is None:
            self._show_placeholder(self.note)
            return
        self.query_one("#results-none").display = False
        self.query_one("#results-tabs").display = True
        algorithms = self.shown.experiment.algorithms
        self.algorithm = min(self.algorithm, len(algorithms) - 1)
        self.session = min(self.session, results.experiment.sessions - 1)
        self._draw_curves()
        self._draw_t()
        self._draw_footprint()
        self._draw_summary()

    # What the figures show, for whoever needs the numbers (tests): what the drawing on
    # screen (or about to be, once built) put on the plot.

    def _drawn(self, name: str):
        return self.query_one(f"#results-{name}-plot", FigurePlot).drawn if self.shown else None

    @property
    def curves(self) -> dict[str, np.ndarray]:
        """Figure 3: the curves drawn."""
        drawn = self._drawn("curves")
        return drawn.values if drawn else {}

    @property
    def t(self) -> dict[str, np.ndarray]:
        """Figure 4: t of each algorithm against HfDAQL."""
        drawn = self._drawn("t")
        return drawn.values if drawn else {}

    @property
    def critical(self) -> float | None:
        drawn = self._drawn("t")
        return drawn.critical if drawn else None

    @property
    def counts(self) -> str:
        """Figure 4: the counts under it, in words."""
        drawn = self._drawn("t")
        return drawn.notes[0] if drawn and drawn.critical is not None else ""

    @property
    def settled(self) -> bool:
        """Every figure and the summary show what was last asked of them."""
        return (self._summary_landed == self._summary_asked
                and all(plot.settled for plot in self.query(FigurePlot)))  # fmt: skip

    @property
    def figure(self) -> str:
        """The tab on view."""
        return self.query_one(TabbedContent).active.removeprefix("results-")

    @property
    def footprints(self) -> FootprintsView:
        return self.query_one(FootprintsView)

    def focus_figure(self) -> None:
        """Give the keys to the figures (their tabs), as a host does when they are chosen."""
        self.query_one("#results-tabs Tabs").focus()

    # -- actions (bound here, and by hosts that want the keys whatever has focus) ------------

    def action_figure(self, name: str) -> None:
        self.query_one(TabbedContent).active = f"results-{name}"

    def action_spread(self) -> None:
        """No band, then each algorithm's band in turn."""
        bands = [None, *(self.shown.experiment.algorithms if self.shown else ())]
        now = bands.index(self.curves_view.band) if self.curves_view.band in bands else 0
        self._curves_as(band=bands[(now + 1) % len(bands)])

    def action_smooth(self) -> None:
        self._curves_as(smooth=not self.curves_view.smooth)

    def action_zoom(self) -> None:
        self._curves_as(zoom=not self.curves_view.zoom)
        if self.shown is not None:
            self._draw_t()
        if self.figure not in ("curves", "t"):
            self.action_figure("curves")

    def _curves_as(self, **changes) -> None:
        self.curves_view = replace(self.curves_view, **changes)
        if self.shown is not None:
            self._draw_curves()
        if "zoom" not in changes:
            self.action_figure("curves")

    def action_play(self) -> None:
        self.action_figure("footprint")
        self.footprints.play()
        self._footprint_info()

    def action_one_map(self) -> None:
        self.action_figure("footprint")
        self.footprints.toggle_one_map()
        self._footprint_info()

    def action_algorithm(self, step: int) -> None:
        if self.shown is not None:
            if self.footprints.combined:  # the next algorithm is a room of its own
                self.footprints.one_map = False
            self.algorithm = (self.algorithm + step) % len(self.shown.experiment.algorithms)
            self.footprints.scroll_to_panel(self.algorithm)
        self.action_figure("footprint")

    def action_session(self, step: int) -> None:
        if self.results is not None:
            self.session = (self.session + step) % self.results.experiment.sessions
            self._draw_footprint()
        self.action_figure("footprint")

    def action_scroll(self, key: str) -> None:
        """Scroll what the tab on view shows (a map, a table), if it does not fit."""
        pane = self.query_one(TabbedContent).active_pane
        if pane is None:
            return
        scrollers = [w for w in pane.query(ScrollableContainer) if w.display]
        scrollers.sort(key=lambda w: (w.max_scroll_y == 0 and w.max_scroll_x == 0))
        if scrollers:
            getattr(scrollers[0], SCROLLS[key])(animate=False)

    def check_action(self, action: str, parameters: tuple[object, ...]) -> bool | None:
        if action in ("save_figure", "play") and self.shown is None:
            return None
        return True

    def on_lab_map_cell_clicked(self, message) -> None:
        message.stop()  # a click on a figure starts nothing in the lab

    # -- saving the figure shown ---------------------------------------------------------------

    def action_save_figure(self) -> None:
        """The screen as SVG now; the publication figure (PNG, PDF) in a worker."""
        from hfdlab.core.results import atomic_write
        from hfdlab.saves import figures as publication

        if self.shown is None:
            return
        figure = self.figure
        if figure in ("curves", "t"):
            plot = self.query_one(f"#results-{figure}-plot", FigurePlot)
            if not plot.current:  # its figure is on its way: saved once it is on screen
                self._save_waits = True
                return
        self._save_waits = False
        number = PUBLISHED.get(figure)
        stem = self._free_stem(FIGURE_FILES.get(figure, figure))
        svg = stem.with_suffix(".svg")
        text = self.app.export_screenshot(title=f"hfdlab: {stem.name}").encode()
        try:
            atomic_write(svg, lambda f: f.write(text))
        except OSError as exc:
            self.notify(Text(f"cannot save {svg}: {exc.strerror or exc}"), severity="error")
            return
        self.saved = [svg]
        if number is None:
            self.notify(Text(f"saved {svg}"))
        elif not publication.available():
            self.notify(Text(f"saved {svg}; PNG and PDF need matplotlib: "
                             f"{publication.INSTALL}"))  # fmt: skip
        else:
            self.notify(Text(f"saved {svg}; drawing the publication figure …"))
            self._publish(number, stem, self.results, self.session)

    def on_figure_plot_updated(self, message: FigurePlot.Updated) -> None:
        message.stop()
        if (self._save_waits and self.shown is not None and message.plot.current
                and message.plot.id == f"results-{self.figure}-plot"):  # fmt: skip
            self._save_waits = False
            self.call_after_refresh(self.action_save_figure)

    def _free_stem(self, name: str) -> Path:
        """folder/name, or name-2, name-3 ... : the first whose files are all new."""
        folder = self.save_folder or Path.cwd()
        for n in range(1, 10_000):
            stem = folder / (name if n == 1 else f"{name}-{n}")
            if not any(stem.with_suffix(s).exists() for s in (".svg", ".png", ".pdf")):
                return stem
        return folder / name

    @work(thread=True, group="save-figure")
    def _publish(self, number: int, stem: Path, results: Results, session: int) -> None:
        from hfdlab.core.results import atomic_write
        from hfdlab.saves import figures as publication

        try:
            drawn = publication.figure_of(number, self.lab, results, session)
            if drawn is None:
                message, severity = f"Figure {number} cannot be drawn for these results", "warning"
            else:
                written = []
                for fmt in publication.FORMATS:
                    data = publication.render(drawn, fmt)
                    target = stem.with_suffix(f".{fmt}")
                    atomic_write(target, lambda f, data=data: f.write(data))
                    written.append(target)
                self.saved = [stem.with_suffix(".svg"), *written]
                message, severity = f"saved {', '.join(str(p) for p in written)}", "information"
        except OSError as exc:
            message, severity = f"cannot save {stem}: {exc.strerror or exc}", "error"
        self.app.call_from_thread(self.notify, Text(message), severity=severity)

    # -- drawing ------------------------------------------------------------------------------

    def _show_placeholder(self, note: str = "") -> None:
        self.headers, self.rows = (), []
        self._summary_floor = self._summary_asked
        self._save_waits = False
        self.footprints.show(None)
        none = self.query_one("#results-none", Static)
        none.update("no results yet" + (f"\n{note}" if note else ""))
        none.display = True
        self.query_one("#results-tabs").display = False

    def _draw_curves(self) -> None:
        shown, view = self.shown, self.curves_view

        def draw(p, width: int, height: int) -> figures.Drawn:
            drawn = figures.plot_learning_curves(p, shown, view, width=width)
            keys = "b band · m moving mean · z zoom · f save"
            drawn.notes.append(keys)
            return drawn

        self.query_one("#results-curves-plot", FigurePlot).draw_with(draw)

    def _draw_t(self) -> None:
        shown, zoom = self.shown, self.curves_view.zoom

        def draw(p, width: int, height: int) -> figures.Drawn:
            drawn = figures.plot_t_statistics(p, shown, zoom=zoom, height=height)
            drawn.notes.append("z zoom · f save")
            return drawn

        self.query_one("#results-t-plot", FigurePlot).draw_with(draw)

    def _draw_footprint(self) -> None:
        self.footprints.set_lesson_open(lesson_takes(self.app, "pagedown"))
        self.footprints.show(self.results, self.session)
        self._footprint_info()

    def on_resize(self) -> None:
        # The lesson pane opening or closing resizes the view, and changes which keys
        # the hint may offer (PgUp PgDn are the lesson's while it is open), and
        # whether Figure 5 opens on one map.
        self.footprints.set_lesson_open(lesson_takes(self.app, "pagedown"))
        if self.results is not None and self.figure == "footprint":
            self._footprint_info()

    def _footprint_info(self) -> None:
        results = self.results
        exp = results.experiment
        seconds = results.field("robot_seconds")
        mean = Text(f"session {self.session + 1} of {exp.sessions} · episode 1, robot time "
                    "(mean over sessions): ")  # fmt: skip
        for n, name in enumerate(exp.algorithms):
            done = results.done[n] > 0
            value = float(seconds[n, done, 0].mean()) if done.any() else float("nan")
            mean.append(f"{SHORT.get(name, name)} {stats.format_duration(value)} "
                        f"(paper {PAPER_FIRST_EPISODE[name]})  ")  # fmt: skip
        play = "p stop" if self.footprints.playing else "p play the first episodes"
        # With the lesson open PgUp PgDn turn its chapters: only the arrows scroll.
        scroll = "↑ ↓" if lesson_takes(self.app, "pagedown") else "↑ ↓ PgUp PgDn"
        # o: named where the one map is shown or is the lesson's view; elsewhere (the
        # help screens list it) the hint stays as it was, which the snapshots hold.
        one = ""
        if self.footprints.combined:
            one = "o a room each · "
        elif lesson_takes(self.app, "pagedown"):
            one = "o one map · "
        keys = Text(f"[ ] session · {play} · {one}{scroll} scroll · f save", style="dim")
        self.query_one("#results-footprint-info", Static).update(Group(mean, keys))

    def on_footprints_view_stopped(self, message: FootprintsView.Stopped) -> None:
        message.stop()
        self._footprint_info()

    def on_footprints_view_switched(self, message: FootprintsView.Switched) -> None:
        message.stop()
        if self.results is not None:
            self._footprint_info()

    @dataclass
    class Summarised(Message):
        """From the summary's worker: the table's cells and what the pane shows."""

        asked: int
        headers: tuple[str, ...]
        rows: list[tuple[str, ...]]
        shown: Group

    def _draw_summary(self) -> None:
        self._summary_asked += 1
        self._summaries.request(self._summary_asked, self.shown, self.note)

    def _summarise(self, asked: int, results: Results, note: str) -> None:
        """In a thread worker: the summary table, its tests and intervals (scipy); a
        failure is a line in the pane, as a figure's is."""
        try:
            with BUILDING:  # one at a time with the figures' builds
                headers, rows, shown = _summary(results, note)
        except Exception as exc:
            self.log.error(f"summary: {type(exc).__name__}: {exc}")
            headers, rows = (), []
            shown = Group(Text(f"the summary could not be worked out: {type(exc).__name__}: "
                               f"{exc}", style="bold red"))  # fmt: skip
        self.post_message(self.Summarised(asked, headers, rows, shown))

    def on_results_view_summarised(self, message: Summarised) -> None:
        message.stop()
        self._summary_landed = max(self._summary_landed, message.asked)
        # Requests land in order: each is newer than the table shown.
        if message.asked > self._summary_floor:
            self.headers, self.rows = message.headers, message.rows
            self.query_one("#results-summary-table", Static).update(message.shown)


def _summary(results: Results, note: str) -> tuple[tuple[str, ...], list, Group]:
    """The summary table's cells and what its pane shows."""
    headers, rows = summary_cells(results)
    table = summary_table(results, cells=(headers, rows))
    # No rules and no edges: every column fits 80 columns (76 inside the box).
    table.box, table.pad_edge, table.show_edge = box.SIMPLE_HEAD, False, False
    lines: list = [table]
    if note:
        lines.insert(0, Text(note, style="bold"))
    # The early tests with their ratio and effect size and intervals, and the episodes
    # significant raw and with the false discovery rate controlled (Benjamini-Hochberg).
    lines += [Text(line) for line in statistics_lines(results)]
    if results.demonstrations and "hfdaql" in results.experiment.algorithms:
        lines.append(Text(f"HfDAQL's heuristic: "  # a set's origin may come from a file
                          f"{printable(describe_sets(results.sets, results.experiment))}"))
    p = results.experiment.params
    lines.append(Text(f"α {p.alpha:g}  γ {p.gamma:g}  ε {p.epsilon:g}  ξ {p.xi:g}  "
                      f"τ {p.tau:g}  η {p.eta:g}  radius {p.radius}", style="dim"))
    return headers, rows, Group(*lines)
