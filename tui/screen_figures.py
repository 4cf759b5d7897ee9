"""What the screen shows, as SVG: the results view of a session drawn by a headless app
at a fixed terminal size, one screenshot per figure (Textual's own SVG export).

    svgs = screen_figures(lab, results, size=(120, 40))   # {"fig3-learning-curves.svg": ...}
"""

from __future__ import annotations

from textual.app import App, ComposeResult
from textual.pilot import Pilot

from hfdlab.core.experiment import Results
from hfdlab.sim.lab import Lab

from .widgets.results_view import ResultsView

# The results view's figures and the files they are saved to, without the suffix.
FIGURE_FILES = {
    "curves": "fig3-learning-curves",
    "t": "fig4-t-statistics",
    "footprint": "fig5-first-episodes",
    "summary": "summary",
}
WIDE = (110, 36)  # the app's own threshold for its compact layout (tui/app.py)
SIZE = (120, 40)


class FiguresApp(App):
    """The results view alone, in the app's stylesheet, for screenshots."""

    CSS_PATH = "app.tcss"
    TITLE = "hfdlab"

    def __init__(self, lab: Lab, results: Results, session: int = 0):
        super().__init__()
        self.lab, self.results, self.session = lab, results, session
        self.animation_level = "none"  # no tab underline caught half-way
        self.svgs: dict[str, str] = {}

    def compose(self) -> ComposeResult:
        yield ResultsView(self.lab, id="figures-view")

    def on_mount(self) -> None:
        width, height = self.size
        self.set_class(width < WIDE[0] or height < WIDE[1], "compact")
        view = self.query_one(ResultsView)
        view.session = self.session
        view.show(self.results)


def screen_figures(lab: Lab, results: Results, size: tuple[int, int] = SIZE,
                   session: int = 0) -> dict[str, str]:  # fmt: skip
    """{file name: SVG text} of each figure of the results view at `size` (columns,
    rows); Figure 5 shows session `session` (from 0)."""
    app = FiguresApp(lab, results, session)

    async def shoot(pilot: Pilot) -> None:
        view = app.query_one(ResultsView)
        for figure, name in FIGURE_FILES.items():
            view.action_figure(figure)
            await pilot.pause()
            await pilot.pause()
            for _ in range(6000):  # the figure is built in a worker: at most a minute
                if view.settled:
                    break
                await pilot.pause(0.01)
            await pilot.pause()
            app.svgs[f"{name}.svg"] = app.export_screenshot(title=f"hfdlab: {name}")
        app.exit()

    app.run(headless=True, size=size, auto_pilot=shoot)
    return app.svgs
