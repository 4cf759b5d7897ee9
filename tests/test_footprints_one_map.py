"""Figure 5 on one map: the three first episodes on one room, each path its own glyph,
shared cells saying how many (and which, where a cell has two characters), a legend
naming each algorithm with its steps and robot time; the view Figure 5 opens with at
120 × 40 with the lesson open, a key (o) at 80 × 24, and it reads under NO_COLOR."""

import asyncio
import os
from pathlib import Path

import pytest

from hfdlab.core import stats
from hfdlab.core.params import ALGORITHMS
from hfdlab.saves.session import load_session
from hfdlab.tui import footprints, glyphs
from hfdlab.tui.app import HfdLabApp
from hfdlab.tui.lessons import load_lesson
from hfdlab.tui.screens.training import TrainingScreen

from .test_figures_app import STORM, open_results, session_file  # noqa: F401 (a fixture)
from .test_lesson_app import quiet, to_chapter
from .test_training import trained

# HFDLAB_SHOTS=DIR: the 120 × 40 view saved as DIR/figure5-one-map-120x40.svg (the
# screenshot under docs/ is made so, then rsvg-convert).
SHOTS = os.environ.get("HFDLAB_SHOTS")


def run(coroutine):
    return asyncio.run(coroutine)


def check_one_map(view, results, session: int = 0) -> None:
    """The cells the one map marks for each algorithm are the cells of its recorded
    first episode, read back from the text on screen; the legend names all three."""
    fp = view.footprints
    assert fp.combined
    lines = fp.text().splitlines()
    lab = fp.lab
    marked = footprints.read_one_map(lab, lines, fp._width)
    cells = [footprints.path_cells(lab, results.paths[(a, session)])
             for a in range(len(results.experiment.algorithms))]  # fmt: skip
    owners: dict = {}
    for a, mine in enumerate(cells):
        for c in mine:
            owners.setdefault(c, set()).add(a)
    assert set(marked) == set(owners), "a cell marked off every path, or a path cell unmarked"
    square = footprints.one_map_cell(fp._width, lab.nx) == 2
    for c, said in marked.items():
        if square or len(owners[c]) != 2:
            assert said == owners[c], (c, said, owners[c])
        else:
            assert said == {-2}  # one character a cell: "2", two paths
    legend = " ".join(lines[: len(lines) - lab.ny - 1]) + lines[-1]  # above it, and under
    seconds = results.field("robot_seconds")
    for a, name in enumerate(results.experiment.algorithms):
        steps = len(results.paths[(a, session)]) - 1
        assert (f"{glyphs.PATH_GLYPHS[a]}" in legend
                and f"{ALGORITHMS[name]} {steps:,} steps, "
                    f"{stats.format_duration(float(seconds[a, session, 0]))}" in legend), legend
    assert "all three" in legend and "two paths" in legend and "robot time" in legend


@pytest.mark.parametrize("no_color", [False, True], ids=["colour", "NO_COLOR"])
def test_at_120x40_with_the_lesson_open_figure_5_opens_on_one_map(lab, monkeypatch, no_color):
    if no_color:
        monkeypatch.setenv("NO_COLOR", "1")
        monkeypatch.setenv("TERM", "xterm")

    async def scenario():
        app = HfdLabApp(lab=lab, speed=32.0, lesson=load_lesson())
        async with app.run_test(size=(120, 40)) as pilot:
            await quiet(pilot)
            await to_chapter(pilot, 6)  # chapter 7: the experiment, on the training screen
            screen = app.screen
            assert isinstance(screen, TrainingScreen)
            if screen.results is None:
                await pilot.press("f5")
            await trained(pilot, screen)
            await pilot.press("3")
            await quiet(pilot)
            view = screen.view
            assert view.figure == "footprint"
            check_one_map(view, app.model.results)
            hint = str(view.query_one("#results-footprint-info").content.renderables[-1])
            assert "o a room each" in hint
            # o: one room each (the old view), o again: the one map.
            await pilot.press("o")
            await quiet(pilot)
            assert not view.footprints.combined and "o one map" in str(
                view.query_one("#results-footprint-info").content.renderables[-1])
            await pilot.press("o")
            await quiet(pilot)
            check_one_map(view, app.model.results)
            if SHOTS and not no_color:
                app.save_screenshot("figure5-one-map-120x40.svg", path=str(Path(SHOTS)))
            for size in STORM:  # a resize storm on the one map never ends the app
                await pilot.resize_terminal(*size)
                await pilot.pause()
                assert app.is_running and view.footprints.error == ""
            await quiet(pilot)
            check_one_map(view, app.model.results)

    run(scenario())


def test_at_80x24_o_puts_the_three_paths_on_one_map(session_file):  # noqa: F811
    session = load_session(session_file)

    async def scenario():
        app = HfdLabApp(lab=session.lab, session=session, session_path=session_file)
        async with app.run_test(size=(80, 24)) as pilot:
            view = await open_results(pilot)
            await pilot.press("3")
            await pilot.pause()
            assert not view.footprints.combined, "at 80 columns it opens on a room each"
            await pilot.press("o")
            await pilot.pause()
            check_one_map(view, session.results)
            hint = str(view.query_one("#results-footprint-info").content.renderables[-1])
            assert "o a room each" in hint
            await pilot.press("right_square_bracket")  # the next session, still one map
            await pilot.pause()
            check_one_map(view, session.results, session=1)

    run(scenario())
