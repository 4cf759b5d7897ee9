"""The figures on screen as a lecturer uses them: at 120 × 40 and under NO_COLOR each
shows its legend outside the data, Fig. 4 its ±t* line across the whole plot, Fig. 5
the three first episodes with the paper's times; resize storms on every results tab
never end the app, a drawing that fails is a line in its pane, the keys scroll, play
and save; and a few snapshots of the new figures."""

import asyncio
import threading
from pathlib import Path

import numpy as np
import pytest
from textual_plotext.plot import Plot

from hfdlab.core import stats
from hfdlab.core.experiment import Experiment, run_experiment
from hfdlab.core.figures import PAPER_FIRST_EPISODE, exceedance_sentence, fdr_sentence
from hfdlab.core.params import ALGORITHMS, Params
from hfdlab.saves.session import Session, load_session, save_session
from hfdlab.tui import figures
from hfdlab.tui.app import HfdLabApp
from hfdlab.tui.screen_figures import FiguresApp
from hfdlab.tui.widgets.figure_plot import BUILDING, FigurePlot
from hfdlab.tui.widgets.results_view import ResultsView

from .test_app import settle
from .test_replay import replaying
from .test_training import open_training, trained, type_value

STORM = [(40, 12), (200, 60), (80, 24), (57, 19), (120, 40), (41, 13), (160, 50), (120, 40)]


def run(coroutine):
    return asyncio.run(coroutine)


@pytest.fixture(scope="module")
def session_file(lab, tmp_path_factory) -> Path:
    """A trained session: 3 algorithms × 3 sessions × 12 episodes, seeded."""
    exp = Experiment(episodes=12, sessions=3, params=Params(max_steps=20_000))
    results = run_experiment(lab, exp)
    path = tmp_path_factory.mktemp("figures-app") / "small.hfd"
    save_session(path, Session.from_results(lab, results))
    return path


def plot_text(plot: FigurePlot) -> list[str]:
    """The lines a figure widget shows, as text."""
    return plot.text().splitlines()


async def open_results(pilot) -> ResultsView:
    screen = await replaying(pilot)
    await pilot.press("v")
    await pilot.pause()
    return screen.query_one(ResultsView)


@pytest.mark.parametrize("no_color", [False, True], ids=["colour", "NO_COLOR"])
def test_at_120x40_the_legends_lie_outside_the_data_and_t_star_spans_the_plot(
    session_file, monkeypatch, no_color
):
    if no_color:
        monkeypatch.setenv("NO_COLOR", "1")
    session = load_session(session_file)

    async def scenario():
        app = HfdLabApp(lab=session.lab, session=session, session_path=session_file)
        async with app.run_test(size=(120, 40)) as pilot:
            view = await open_results(pilot)
            for figure, plot_id in (("curves", "#results-curves-plot"), ("t", "#results-t-plot")):
                await pilot.press({"curves": "1", "t": "2"}[figure])
                await pilot.pause()
                plot = view.query_one(plot_id, FigurePlot)
                lines = plot_text(plot)
                top = next(n for n, line in enumerate(lines) if "┌" in line)
                bottom = next(n for n, line in enumerate(lines) if "└" in line)
                legend = next(n for n, line in enumerate(lines) if ALGORITHMS["q"] in line)
                assert legend < top, "the legend is above the plot's frame, not on the data"
                assert not any(ALGORITHMS["q"] in line for line in lines[top:bottom])
            # Fig. 4: ±t* drawn over the data from the left axis to the right one.
            results = session.results
            crit, df = stats.critical_line(results)  # the paired t over 3 sessions
            assert df == 2
            (row,) = [line for line in lines if line.lstrip().startswith(f"{crit:.2f}┤")]
            inside = row.split("┤", 1)[1].rstrip().rstrip("│")
            assert set(inside) == {figures.DASH}, row
            assert f"±t* = {crit:.2f} (df 2)" in " ".join(lines)
            counts = exceedance_sentence(stats.t_curves(results), crit, 12)
            assert counts in lines and view.counts == counts
            assert fdr_sentence(results) in lines  # and with the false discovery rate controlled
            # Fig. 5: three first episodes side by side, each with the paper's time.
            await pilot.press("3")
            await pilot.pause()
            text = view.footprints.text().splitlines()
            titles = [line for line in text if line.count("┌") == 3]
            assert len(titles) == 1, "the three rooms side by side"
            for a, name in enumerate(results.experiment.algorithms):
                steps = len(results.paths[(a, 0)]) - 1
                assert f"{ALGORITHMS[name]}: {steps:,} steps" in titles[0]
                assert any(f"paper {PAPER_FIRST_EPISODE[name]}" in line for line in text)

    run(scenario())


def test_resize_storms_on_every_results_tab_after_training_never_end_the_app(lab):
    async def scenario():
        app = HfdLabApp(lab=lab, seed=2, speed=32.0)
        async with app.run_test(size=(120, 40)) as pilot:
            screen = await open_training(pilot)
            await type_value(pilot, "episodes", "6")
            await type_value(pilot, "sessions", "3")
            await pilot.press("f5")
            await trained(pilot, screen)
            for key in ("1", "m", "z", "b", "2", "3", "p", "4", "5", "1"):
                await pilot.press(key)
                for size in STORM:
                    await pilot.resize_terminal(*size)
                    await pilot.pause()
                assert app.is_running and app.return_code is None
                for plot in screen.query(FigurePlot):
                    assert plot.error == "", plot.error
                assert screen.view.footprints.error == ""
            await trained(pilot, screen)
            # The figures still hold what core computes, whatever the size they were drawn at.
            curves = figures.plot_learning_curves(_Null(), app.model.results,
                                                  screen.view.curves_view).values  # fmt: skip
            for name, curve in curves.items():
                np.testing.assert_array_equal(screen.view.curves[name], curve)

    run(scenario())


class _Null:
    """Something to draw on that draws nothing: the numbers of a figure alone."""

    def __getattr__(self, name):
        return lambda *args, **kwargs: None


def test_a_figure_whose_drawing_fails_is_one_line_in_its_pane(session_file):
    session = load_session(session_file)

    def broken(p, width, height):
        raise IndexError("list index out of range")

    async def scenario():
        app = FiguresApp(session.lab, session.results)
        async with app.run_test(size=(100, 30)) as pilot:
            await pilot.pause()
            plot = app.query_one("#results-curves-plot", FigurePlot)
            plot.draw_with(broken)
            for size in STORM[:3]:
                await pilot.resize_terminal(*size)
                await pilot.pause()
            assert app.is_running
            assert plot.error == "IndexError: list index out of range"
            (line,) = [line for line in plot_text(plot) if line.strip()]
            assert "could not be drawn" in line and "list index out of range" in line

    run(scenario())


def test_figures_are_built_off_the_event_loop_and_the_last_one_stays_until_the_next(
    session_file, monkeypatch
):
    session = load_session(session_file)
    on_the_loop = []
    build = Plot.build

    def watched(self):
        on_the_loop.append(threading.current_thread() is threading.main_thread())
        return build(self)

    monkeypatch.setattr(Plot, "build", watched)

    async def scenario():
        app = FiguresApp(session.lab, session.results)
        async with app.run_test(size=(120, 40)) as pilot:
            view = app.query_one(ResultsView)
            view.focus_figure()
            await pilot.pause()
            assert view.settled
            plot = app.query_one("#results-curves-plot", FigurePlot)
            mean = plot.text()
            # Figure 3 opens with the moving mean, its window in the title; m: raw means.
            assert mean.splitlines()[0].startswith(
                "Fig. 3: steps per episode, moving mean over 10 episodes")
            BUILDING.acquire()  # the builder is slow (a loaded machine): nothing lands
            try:
                await pilot.press("m")  # Fig. 3 as the raw means
                for size in STORM[:4]:
                    await pilot.resize_terminal(*size)
                    await pilot.pause()
                await pilot.resize_terminal(120, 40)
                await pilot.pause()
                # The keys answer, and the figure shown is the last one built.
                assert not view.curves_view.smooth and not view.settled
                assert plot.text() == mean
                await pilot.press("2", "1")
                assert view.figure == "curves" and plot.text() == mean
            finally:
                BUILDING.release()
            for _ in range(3000):
                await pilot.pause(0.01)
                if view.settled:
                    break
            title = plot.text().splitlines()[0]
            assert title.startswith("Fig. 3: steps per episode, mean over 3 sessions")
            assert plot.current and plot.error == ""
            assert on_the_loop and not any(on_the_loop), "a figure was built on the event loop"

    run(scenario())


def test_at_80x24_the_keys_scroll_the_footprints_the_summary_the_policy_and_the_lab(
    session_file, lab
):
    session = load_session(session_file)

    async def scenario():
        app = HfdLabApp(lab=session.lab, session=session, session_path=session_file)
        async with app.run_test(size=(80, 24)) as pilot:
            view = await open_results(pilot)
            await pilot.press("3")
            await pilot.pause()
            footprints = view.footprints
            assert footprints.max_scroll_y > 0, "three rooms do not fit in 24 rows"
            await pilot.press("down", "down")
            assert footprints.scroll_y == 2
            await pilot.press("pagedown")
            assert footprints.scroll_y > 2
            await pilot.press("pageup")
            assert footprints.scroll_y == 2
            await pilot.press("up", "up")
            assert footprints.scroll_y == 0
            await pilot.press("a")  # the next algorithm's room comes into view
            assert footprints.scroll_y == lab.ny + 3
            await pilot.press("4")
            await pilot.pause()
            box = view.query_one("#results-summary-box")
            if box.max_scroll_y:
                await pilot.press("pagedown")
                assert box.scroll_y > 0
            # The lab's map follows the robot; PageUp / PageDown scroll it too. (Esc
            # goes from the results back to replay's tracks, and from there to the lab.)
            await pilot.press("escape")
            await settle(pilot)
            await pilot.press("escape")
            await settle(pilot)
            lab_map = app.lab_screen.map
            start = lab_map.scroll_y
            await pilot.press("pagedown" if start < lab_map.max_scroll_y else "pageup")
            assert lab_map.scroll_y != start

    run(scenario())


def test_p_plays_the_three_first_episodes_together_with_step_counters(session_file):
    session = load_session(session_file)

    async def scenario():
        app = FiguresApp(session.lab, session.results)
        async with app.run_test(size=(130, 45)) as pilot:
            view = app.query_one(ResultsView)
            view.focus_figure()
            await pilot.press("p")
            footprints = view.footprints
            assert view.figure == "footprint" and footprints.playing
            for _ in range(200):
                await pilot.pause(0.02)
                if footprints.step and footprints.step > footprints.rate:
                    break
            step = footprints.step
            text = footprints.text()
            for e in footprints.episodes:
                shown = min(step, e.steps)
                assert f"{ALGORITHMS[e.algorithm]}: step {shown:,} of {e.steps:,}" in text
            await pilot.press("p")
            assert not footprints.playing and "steps" in footprints.text()

    run(scenario())


def test_f_saves_the_figure_shown_as_svg_png_and_pdf(session_file, tmp_path):
    session = load_session(session_file)

    async def scenario():
        app = FiguresApp(session.lab, session.results)
        async with app.run_test(size=(120, 40)) as pilot:
            view = app.query_one(ResultsView)
            view.save_folder = tmp_path
            view.focus_figure()
            await pilot.press("2", "f")
            await app.workers.wait_for_complete()
            await pilot.pause()
            names = sorted(p.name for p in tmp_path.iterdir())
            assert names == ["fig4-t-statistics.pdf", "fig4-t-statistics.png",
                             "fig4-t-statistics.svg"]  # fmt: skip
            assert "±t*" in (tmp_path / "fig4-t-statistics.svg").read_text()
            assert (tmp_path / "fig4-t-statistics.png").read_bytes()[:4] == b"\x89PNG"
            await pilot.press("f")  # again: new names, nothing overwritten
            await app.workers.wait_for_complete()
            assert (tmp_path / "fig4-t-statistics-2.svg").exists()

    run(scenario())


def test_the_three_heat_maps_look_different():
    from hfdlab.tui import glyphs

    ramps = [set(glyphs.HEAT_GLYPHS), set(glyphs.VALUE_GLYPHS), set(glyphs.VISIT_GLYPHS)]
    for n, ramp in enumerate(ramps):
        for other in ramps[n + 1:]:
            assert not ramp & other, "two figures share a glyph of their ramps"


# -- snapshots --------------------------------------------------------------------------------


@pytest.mark.parametrize("keys, no_color", [
    # Figure 3 opens smoothed: m gives the raw means (the "fig3" snapshot).
    (("1", "m"), False), (("1", "z", "b"), False), (("2",), False), (("2",), True),
    (("3",), False), (("3",), True),
], ids=["fig3", "fig3-smooth-zoom-band", "fig4", "fig4-no-color", "fig5",
        "fig5-no-color"])  # fmt: skip
def test_snapshot(snap_compare, session_file, monkeypatch, keys, no_color):
    if no_color:
        monkeypatch.setenv("NO_COLOR", "1")
    session = load_session(session_file)

    async def run_before(pilot):
        pilot.app.query_one(ResultsView).focus_figure()
        for key in keys:
            await pilot.press(key)
        await pilot.pause()

    app = FiguresApp(session.lab, session.results)
    assert snap_compare(app, terminal_size=(120, 40), run_before=run_before)
