"""The paper's figures of one experiment, drawn from its Results (nothing is re-run):
Figure 3 the learning curves, Figure 4 Student's t against HfDAQL, Figure 5 the
footprint of each algorithm's first episode on the map, and the summary table of
`hfdlab train`.

    view = ResultsView(lab)          # shows "no results yet"
    view.show(results)               # any core Results, finished or stopped

A stopped run's figures come from the sessions in which every algorithm finished
(or, if none did, from the episodes that every session reached), and say so.
Extra panes (TabPane) given to the constructor become more tabs.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from rich import box
from rich.console import Group
from rich.text import Text
from textual.app import ComposeResult
from textual.binding import Binding
from textual.containers import Vertical, VerticalScroll
from textual.widget import Widget
from textual.widgets import Static, TabbedContent, TabPane
from textual_plotext import PlotextPlot

from hfdlab.core import stats
from hfdlab.core.experiment import Results
from hfdlab.core.params import ALGORITHMS
from hfdlab.sim.lab import Lab

from .. import figures
from ..safe_text import printable
from ..train_view import summary_cells, summary_table
from .legend import Legend
from .map_view import LabMap, Robot

FIGURES = ("curves", "t", "footprint", "summary")
# The paper's robot time of the first episode (its section 6).
PAPER_FIRST_EPISODE = {"q": "3.5 h", "haql": "33 min", "hfdaql": "< 5 min"}


def finished_part(results: Results) -> tuple[Results | None, str]:
    """The part of `results` that the figures can show, and a note when it is not all:
    all of a finished run; of a stopped one, the sessions that every algorithm
    finished, else the episodes that every session reached, else nothing."""
    if results.complete:
        return results, ""
    exp, done = results.experiment, results.done
    ran = f"stopped after {int(done.sum()):,} of {done.size * exp.episodes:,} episodes"
    whole = np.flatnonzero((done == exp.episodes).all(axis=0))
    if len(whole):
        part = replace(results, experiment=replace(exp, sessions=len(whole)),
                       records=results.records[:, whole], done=done[:, whole])  # fmt: skip
        return part, f"{ran}: figures of the {len(whole)} sessions that finished"
    reached = int(done.min())
    if reached:
        part = replace(results, experiment=replace(exp, episodes=reached),
                       records=results.records[:, :, :reached],
                       done=np.minimum(done, reached))  # fmt: skip
        return part, f"{ran}: figures of the first {reached} episodes, which every session ran"
    return None, f"{ran}: no session finished an episode yet"


def visits(lab: Lab, path: np.ndarray) -> np.ndarray:
    """(ny, nx) how many actions the robot took from each cell along `path`."""
    counts = np.zeros((lab.ny, lab.nx))
    i = np.clip(np.floor(path[:-1, 0] / lab.cell).astype(np.int64), 0, lab.nx - 1)
    j = np.clip(np.floor(path[:-1, 1] / lab.cell).astype(np.int64), 0, lab.ny - 1)
    np.add.at(counts, (j, i), 1.0)
    return counts


class ResultsView(Widget):
    """Figures 3, 4 and 5 and the summary of a :class:`Results`."""

    BINDINGS = [
        Binding("1", "figure('curves')", "Fig. 3"),
        Binding("2", "figure('t')", "Fig. 4"),
        Binding("3", "figure('footprint')", "Fig. 5"),
        Binding("4", "figure('summary')", "summary"),
        Binding("b", "spread", "band", show=False),
        Binding("a", "algorithm(1)", "algorithm", show=False),
        Binding("left_square_bracket", "session(-1)", "previous session", show=False),
        Binding("right_square_bracket", "session(1)", "next session", show=False),
    ]

    def __init__(self, lab: Lab, *panes: TabPane, **kwargs):
        super().__init__(**kwargs)
        self.lab = lab
        self._panes = panes
        self.results: Results | None = None  # as given to show()
        self.shown: Results | None = None  # the part the figures show
        self.note = ""
        # What the figures show, for whoever needs the numbers (tests, saving).
        self.curves: dict[str, np.ndarray] = {}  # Figure 3: mean steps per episode
        self.t: dict[str, np.ndarray] = {}  # Figure 4: t of each algorithm against HfDAQL
        self.critical: float | None = None
        self.headers: tuple[str, ...] = ()
        self.rows: list[tuple[str, ...]] = []  # the summary table
        self.footprint: tuple[int, int] | None = None  # (algorithm, session) of Figure 5
        self.spread = "mean"
        self.algorithm = 0
        self.session = 0

    def compose(self) -> ComposeResult:
        yield Static("no results yet", id="results-none")
        with TabbedContent(id="results-tabs"):
            with TabPane("Fig. 3 curves", id="results-curves"):
                yield PlotextPlot(id="results-curves-plot")
            with TabPane("Fig. 4 t test", id="results-t"):
                yield PlotextPlot(id="results-t-plot")
            with (TabPane("Fig. 5 first episode", id="results-footprint"),
                  Vertical(id="results-footprint-box")):  # fmt: skip
                yield LabMap(self.lab.map, id="results-footprint-map")
                yield Legend(id="results-footprint-legend")
                yield Static(id="results-footprint-info")
            with TabPane("summary", id="results-summary"), VerticalScroll(id="results-summary-box"):
                yield Static(id="results-summary-table")
            yield from self._panes

    def on_mount(self) -> None:
        self.query_one("#results-footprint-map", LabMap).show_lab(self.lab.free,
                                                                  self.lab.reachable)  # fmt: skip
        self._show_placeholder()

    # -- what the host calls ----------------------------------------------------------------

    def show(self, results: Results | None) -> None:
        """Draw every figure of `results` (None: back to "no results yet")."""
        self.results = results
        self.shown, self.note = finished_part(results) if results is not None else (None, "")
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

    @property
    def figure(self) -> str:
        """The tab on view."""
        return self.query_one(TabbedContent).active.removeprefix("results-")

    # -- actions (bound here, and by hosts that want the keys whatever has focus) ------------

    def action_figure(self, name: str) -> None:
        self.query_one(TabbedContent).active = f"results-{name}"

    def action_spread(self) -> None:
        self.spread = figures.SPREADS[(figures.SPREADS.index(self.spread) + 1) % 3]
        if self.shown is not None:
            self._draw_curves()
        self.action_figure("curves")

    def action_algorithm(self, step: int) -> None:
        if self.shown is not None:
            self.algorithm = (self.algorithm + step) % len(self.shown.experiment.algorithms)
            self._draw_footprint()
        self.action_figure("footprint")

    def action_session(self, step: int) -> None:
        if self.results is not None:
            self.session = (self.session + step) % self.results.experiment.sessions
            self._draw_footprint()
        self.action_figure("footprint")

    def on_lab_map_cell_clicked(self, message: LabMap.CellClicked) -> None:
        message.stop()  # a click on a figure starts nothing in the lab

    # -- drawing ------------------------------------------------------------------------------

    def _show_placeholder(self, note: str = "") -> None:
        self.curves, self.t, self.critical, self.headers, self.rows = {}, {}, None, (), []
        self.footprint = None
        none = self.query_one("#results-none", Static)
        none.update("no results yet" + (f"\n{note}" if note else ""))
        none.display = True
        self.query_one("#results-tabs").display = False

    def _draw_curves(self) -> None:
        widget = self.query_one("#results-curves-plot", PlotextPlot)
        plt = widget.plt
        plt.clear_figure()
        spread = {"mean": "", "band": ", least and most", "sessions": ", every session"}[
            self.spread]
        plt.title(f"Fig. 3: mean steps per episode over sessions (log){spread}")
        self.curves = figures.plot_learning_curves(plt, self.shown, self.spread)
        widget.refresh()

    def _draw_t(self) -> None:
        widget = self.query_one("#results-t-plot", PlotextPlot)
        plt = widget.plt
        plt.clear_figure()
        drawn = figures.plot_t_statistics(plt, self.shown)
        if drawn is None:
            self.t, self.critical = {}, None
            why = ("it needs HfDAQL" if "hfdaql" not in self.shown.experiment.algorithms
                   else "it needs at least 2 sessions")  # fmt: skip
            plt.title(f"Fig. 4: Student's t against HfDAQL: {why}")
        else:
            self.t, self.critical = drawn
            plt.title(f"Fig. 4: t against HfDAQL (> 0: HfDAQL better); |t| > "
                      f"{self.critical:.2f}: significant at 5%")  # fmt: skip
        widget.refresh()

    def _draw_footprint(self) -> None:
        results = self.results
        exp = results.experiment
        view = self.query_one("#results-footprint-map", LabMap)
        legend = self.query_one("#results-footprint-legend", Legend)
        info = self.query_one("#results-footprint-info", Static)
        a, s = self.algorithm, self.session
        name = exp.algorithms[a]
        path = results.paths.get((a, s))
        self.footprint = (a, s) if path is not None else None
        head = Text(f"{ALGORITHMS[name]} · session {s + 1} of {exp.sessions} · ", style="bold")
        if path is None:
            view.show_heat(None, 1.0)
            view.show_robot(None)
            legend.heat = ""
            info.update(head + Text("its first episode did not run"))
            return
        counts = visits(self.lab, path)
        top = float(counts.max()) or 1.0
        view.follow = False
        view.show_heat(counts, top)
        x, y, k = path[0]
        view.show_robot(Robot(float(x), float(y), float(k) * np.pi / 8))
        legend.symbol, legend.eta = "actions", top
        legend.heat = "from each cell; the arrow: the start"
        seconds = results.field("robot_seconds")
        steps = len(path) - 1
        ended = "reached the goal" if not results.field("truncated")[a, s, 0] else "was cut"
        head.append(f"first episode: {steps:,} actions, "
                    f"{stats.format_duration(float(seconds[a, s, 0]))} of robot time, "
                    f"{ended}", style="")  # fmt: skip
        mean = Text("episode 1, mean robot time over sessions: ")
        for n, other in enumerate(exp.algorithms):
            done = results.done[n] > 0
            value = float(seconds[n, done, 0].mean()) if done.any() else float("nan")
            mean.append(f"{ALGORITHMS[other]} {stats.format_duration(value)} "
                        f"(paper {PAPER_FIRST_EPISODE[other]})  ")  # fmt: skip
        keys = Text("a: next algorithm · [ ]: previous / next session", style="dim")
        info.update(Group(head, mean, keys))

    def _draw_summary(self) -> None:
        results = self.shown
        self.headers, self.rows = summary_cells(results)
        table = summary_table(results)
        table.box, table.pad_edge = box.SIMPLE_HEAD, False  # no rules: it fits 80 columns
        lines: list = [table]
        if self.note:
            lines.insert(0, Text(self.note, style="bold"))
        for test in stats.early_tests(results):
            verdict = "significant" if test.significant else "not significant"
            lines.append(Text(f"first {test.episodes} episodes, {ALGORITHMS[test.algorithm]} "
                              f"vs HfDAQL: t = {test.t:.2f}, p = {test.p:.3g} ({verdict} at "
                              f"5%)"))  # fmt: skip
        if results.demonstrations and "hfdaql" in results.experiment.algorithms:
            demos = results.demonstrations
            sources = printable(", ".join(sorted({d.source for d in demos})))  # from a file
            lines.append(Text(f"HfDAQL's heuristic: {len(demos)} demonstrations ({sources}) of "
                              f"{', '.join(str(len(d)) for d in demos)} actions, covering "
                              f"{results.coverage:.0%} of the free cells"))  # fmt: skip
        p = results.experiment.params
        lines.append(Text(f"α {p.alpha:g}  γ {p.gamma:g}  ε {p.epsilon:g}  ξ {p.xi:g}  "
                          f"τ {p.tau:g}  η {p.eta:g}  radius {p.radius}", style="dim"))
        self.query_one("#results-summary-table", Static).update(Group(*lines))
