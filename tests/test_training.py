"""The training screen as a teacher uses it: settings typed and stepped, a training run
whose figures must be exactly what core computes for the same experiment and
demonstrations, a stop mid-run and a new start, keys that answer while it trains,
and the greedy robot that ends in the goal, loops, or is cut."""

import asyncio
import contextlib
from dataclasses import replace

import numpy as np
import pytest
from textual import events
from textual.worker import WorkerCancelled

from hfdlab.core import policy, stats
from hfdlab.core.demo_sets import default_set
from hfdlab.core.experiment import Experiment, run_experiment
from hfdlab.core.figures import finished_part, visit_buckets, visits
from hfdlab.core.params import Params
from hfdlab.tui import footprints, glyphs
from hfdlab.tui.app import HfdLabApp
from hfdlab.tui.screens.training import TrainingScreen
from hfdlab.tui.train_view import summary_cells
from hfdlab.tui.widgets.policy_view import PolicyView
from hfdlab.tui.widgets.results_view import ResultsView
from hfdlab.tui.widgets.settings_panel import SETTINGS, SettingsPanel, stepped

from .test_app import settle, start_pose

ROW = {s.key: n for n, s in enumerate(SETTINGS)}


def run(coroutine):
    return asyncio.run(coroutine)


async def open_training(pilot) -> TrainingScreen:
    await settle(pilot)
    await pilot.press("T")
    await pilot.pause()
    screen = pilot.app.screen
    assert isinstance(screen, TrainingScreen)
    return screen


async def type_value(pilot, key: str, text: str) -> None:
    """Move the settings cursor to `key`, press Enter, type `text`, Enter."""
    panel = pilot.app.screen.query_one(SettingsPanel)
    while panel.cursor != ROW[key]:
        await pilot.press("down" if panel.cursor < ROW[key] else "up")
    await pilot.press("enter", *text, "enter")


async def trained(pilot, screen: TrainingScreen) -> None:
    """Wait until the training, the Q tables and the greedy robot have all finished."""
    for _ in range(3000):
        with contextlib.suppress(WorkerCancelled):  # a stopped training
            await pilot.app.workers.wait_for_complete()
        await pilot.pause()
        if screen.settled:
            return
        await pilot.pause(0.01)
    raise AssertionError("the training screen never settled")


async def press_while_training(pilot, key: str, done) -> None:
    """Send a key as the terminal does and wait until `done()` holds. (Pilot.press waits
    until the app is idle, which it is not while the worker reports progress.)"""
    character = {"question_mark": "?", "down": None, "f5": None, "f6": None}.get(key, key)
    pilot.app.post_message(events.Key(key, character))
    for _ in range(1000):
        await asyncio.sleep(0.005)
        if done():
            return
    raise AssertionError(f"{key} had no effect")


def drawn_means(view: ResultsView, results) -> np.ndarray:
    """Figure 3's curves as core computes them: the mean steps per episode, through
    core's moving mean while the figure shows it (it opens so; `m` the raw means)."""
    curves = stats.mean_curve(results)
    if view.curves_view.smooth:
        from hfdlab.core.figures import moving_mean

        curves = np.array([moving_mean(c) for c in curves])
    return curves


def assert_shows(view: ResultsView, results) -> None:
    """The figures and the table hold exactly what core computes from `results`."""
    exp = results.experiment
    curves = drawn_means(view, results)
    assert list(view.curves) == list(exp.algorithms)
    for a, name in enumerate(exp.algorithms):
        np.testing.assert_array_equal(view.curves[name], curves[a])
    t = stats.t_curves(results)  # the paired t, as Figure 4's title says
    assert view.t.keys() == t.keys()
    for name in t:
        np.testing.assert_array_equal(view.t[name], t[name])
    from scipy import stats as sp

    assert view.critical == (pytest.approx(sp.t.ppf(0.975, exp.runs - 1)) if t else None)
    assert (view.headers, view.rows) == summary_cells(results)


def footprint_buckets(view, lab, a: int) -> np.ndarray:
    """(ny, nx) the visit bucket that Figure 5 shows in each cell of panel `a` (-1: none),
    read back from the text on screen."""
    shape = footprints.layout(view._width, len(view.episodes), lab.nx)
    assert shape.side_by_side and shape.cell == 1
    left = a * (shape.panel_width(lab.nx) + shape.gap) + (1 if shape.walls else 0)
    lines = view.text().splitlines()
    out = np.full((lab.ny, lab.nx), -1)
    for row in range(lab.ny):
        text = lines[1 + row][left:left + lab.nx]
        for i, ch in enumerate(text):
            if ch in glyphs.VISIT_GLYPHS:
                out[lab.ny - 1 - row, i] = glyphs.VISIT_GLYPHS.index(ch)
    return out


def assert_same_results(shown, expected) -> None:
    assert shown.experiment == expected.experiment
    np.testing.assert_array_equal(shown.records, expected.records)
    np.testing.assert_array_equal(shown.done, expected.done)
    assert shown.paths.keys() == expected.paths.keys()
    for key in expected.paths:
        np.testing.assert_array_equal(shown.paths[key], expected.paths[key])
    np.testing.assert_array_equal(shown.heuristic, expected.heuristic)


def test_the_figures_and_the_table_are_exactly_the_experiments_results(lab, monkeypatch):
    import hfdlab.core.experiment as experiment

    # Count the actions the compiled loop really runs: every session once, none twice
    # for a preview of the curves.
    actions = []
    compiled = experiment.run_episodes

    def counted(*args):
        compiled(*args)
        actions.append(int(args[11][:, 0].sum()))  # the chunk's records: steps

    monkeypatch.setattr(experiment, "run_episodes", counted)

    async def scenario():
        app = HfdLabApp(lab=lab, start=start_pose(lab), seed=4, speed=32.0)
        async with app.run_test(size=(120, 40)) as pilot:
            await settle(pilot)
            await pilot.press("t")  # the teacher's demonstrations, recorded in the lab
            screen = await open_training(pilot)
            assert screen.view.results is None
            assert "no results yet" in str(screen.view.query_one("#results-none").render())
            await type_value(pilot, "episodes", "5")
            await type_value(pilot, "sessions", "4")
            await type_value(pilot, "alpha", "0.3")
            assert screen.experiment is not None, screen.problem
            await pilot.press("f5")
            await trained(pilot, screen)
            assert not screen.stopped

            demos = default_set(lab, Params(), 4).demonstrations  # the lab's t, seed 4
            exp = Experiment(episodes=5, sessions=4, params=Params(alpha=0.3))
            trained_actions = sum(actions)
            expected = run_experiment(lab, exp, demos)
            assert trained_actions == expected.field("steps").sum()
            assert_same_results(app.model.results, expected)
            assert [len(d) for d in app.model.results.demonstrations] == [len(d) for d in demos]
            assert_shows(screen.view, expected)
            # Figure 5: each algorithm's first episode of session 2, as core recorded it,
            # side by side: the settings' column makes room for them.
            await pilot.press("3", "right_square_bracket")
            await pilot.pause()
            await pilot.pause()
            view = screen.view
            assert view.figure == "footprint" and view.session == 1
            assert not screen.query_one("#train-side").display
            for a in range(3):
                shown = footprint_buckets(view.footprints, lab, a)
                path = expected.paths[(a, 1)]
                counted = visit_buckets(visits(lab, path))
                marked = {lab.cell_of(*path[0, :2])[::-1], lab.cell_of(*path[-1, :2])[::-1]}
                for j, i in np.ndindex(counted.shape):
                    if (j, i) not in marked:
                        assert shown[j, i] == counted[j, i], (a, i, j)
            # The band of one algorithm after another; the mean stays the same.
            await pilot.press("b")
            assert view.curves_view.band == "q" and view.figure == "curves"
            assert screen.query_one("#train-side").display, "the settings come back"
            np.testing.assert_array_equal(view.curves["hfdaql"], drawn_means(view, expected)[2])
            await pilot.press("b", "b", "b")
            assert view.curves_view.band is None

    run(scenario())


def test_without_recorded_demonstrations_hfdaql_uses_cores_teacher_and_says_so(lab):
    async def scenario():
        app = HfdLabApp(lab=lab, start=start_pose(lab), speed=32.0)
        async with app.run_test(size=(80, 24)) as pilot:
            screen = await open_training(pilot)
            assert "scripted teacher" in str(screen.query_one("#train-demos").render())
            await type_value(pilot, "episodes", "3")
            await type_value(pilot, "sessions", "2")
            await pilot.press("f5")
            await trained(pilot, screen)
            expected = run_experiment(lab, Experiment(episodes=3, sessions=2))
            assert_same_results(app.model.results, expected)
            assert_shows(screen.view, expected)
            (chosen,) = expected.sets  # the default set, named with its coverage
            status = str(screen.query_one("#train-status").render())
            assert f"teacher set {chosen.index}: 5 demonstrations" in status
            assert f"coverage {chosen.coverage:.1%}" in status

    run(scenario())


def test_a_bad_value_is_one_line_and_start_is_off_until_it_is_good(lab):
    async def scenario():
        app = HfdLabApp(lab=lab, start=start_pose(lab), speed=32.0)
        async with app.run_test(size=(120, 40)) as pilot:
            screen = await open_training(pilot)
            await type_value(pilot, "alpha", "1.5")
            assert screen.problem == "alpha = 1.5 is outside (0, 1]"
            assert "alpha = 1.5" in str(screen.query_one("#train-error").render())
            assert screen.check_action("start", ()) is None
            await pilot.press("f5", "r")
            assert not screen.running and app.model.results is None
            await type_value(pilot, "alpha", "0.2")
            assert screen.problem == "" and screen.check_action("start", ()) is True
            # -/+ step a value, and may step it out of range: the check says so.
            await type_value(pilot, "sessions", "1")
            await pilot.press("minus")
            assert screen.problem == "sessions = 0 must be between 1 and 10,000"
            await pilot.press("plus", "plus")
            assert screen.problem == "" and screen.experiment.sessions == 2
            # Letters typed into a value never reach the screen's keys (r starts).
            await type_value(pilot, "seed", "1e")
            assert screen.problem.startswith("seed: '1e' is not a number")
            assert not screen.running
            # No algorithm at all is refused too.
            panel = screen.query_one(SettingsPanel)
            for key in ("q", "haql", "hfdaql"):
                while panel.cursor != ROW[key]:
                    await pilot.press("up")
                await pilot.press("space")
            assert screen.problem.startswith("no algorithm chosen")

    run(scenario())


def test_settings_at_which_no_teacher_set_covers_64_percent_are_one_line(lab):
    async def scenario():
        app = HfdLabApp(lab=lab, start=start_pose(lab), speed=32.0)
        async with app.run_test(size=(120, 40)) as pilot:
            screen = await open_training(pilot)
            await type_value(pilot, "episodes", "3")
            await type_value(pilot, "radius", "0")  # 5 demonstrations cover about 16 %
            await pilot.press("f5")
            await trained(pilot, screen)
            assert screen.problem.startswith("only 0 of the first 2,000 teacher sets of 5 "
                                             "demonstrations cover 64% ± 2%"), screen.problem
            assert not screen.running and app.model.results is None
            await type_value(pilot, "radius", "4")
            assert screen.problem == ""
            await pilot.press("f5")
            await trained(pilot, screen)
            assert app.model.results is not None and app.model.results.complete

    run(scenario())


def test_the_curves_grow_while_it_trains_from_the_sessions_that_finished(lab):
    """A run long enough to be drawn live (a minute's work): the live figures show the
    sessions that every algorithm finished, exactly as the run's own results hold them."""

    async def scenario():
        app = HfdLabApp(lab=lab, start=start_pose(lab), speed=32.0)
        async with app.run_test(size=(120, 40)) as pilot:
            screen = await open_training(pilot)
            await type_value(pilot, "episodes", "2000")
            await type_value(pilot, "sessions", "100")
            await press_while_training(pilot, "f5", lambda: screen.view.shown is not None)
            assert screen.running, "the run ended before any curve was drawn"
            live = screen.view.shown
            assert screen.view.note.startswith("so far ")
            assert 1 <= live.experiment.sessions < 100
            await press_while_training(pilot, "f6", lambda: not screen.running)
            await trained(pilot, screen)
            final = screen.results
            assert final is not None and not final.complete
            for n, session in enumerate(np.flatnonzero((live.done == 2000).all(axis=0))):
                np.testing.assert_array_equal(live.records[:, n], final.records[:, session])

    run(scenario())


def test_keys_answer_while_training_and_a_stop_ends_it_then_it_starts_again(lab):
    async def scenario():
        app = HfdLabApp(lab=lab, start=start_pose(lab), speed=32.0)
        async with app.run_test(size=(120, 40)) as pilot:
            screen = await open_training(pilot)
            await type_value(pilot, "episodes", "20000")
            await type_value(pilot, "sessions", "30")  # minutes of work: it must be stopped
            await pilot.press("f5")
            for _ in range(2000):
                await pilot.pause(0.005)
                if sum(screen.done.values()) > 0:
                    break
            assert screen.running
            # The screen answers while the sessions run in their threads.
            await press_while_training(pilot, "2", lambda: screen.view.figure == "t")
            panel = screen.query_one(SettingsPanel)
            cursor = panel.cursor
            await press_while_training(pilot, "down", lambda: panel.cursor == cursor + 1)
            await press_while_training(pilot, "question_mark",
                                       lambda: app.screen.__class__.__name__ == "HelpScreen")
            await press_while_training(pilot, "escape", lambda: app.screen is screen)
            assert screen.running
            assert screen.check_action("start", ()) is None  # one run at a time
            await press_while_training(pilot, "f6", lambda: not screen.running)
            await trained(pilot, screen)
            assert screen.stopped and not screen.running
            stopped = app.model.results
            assert stopped is not None
            assert not stopped.complete or stopped.experiment.sessions < 30
            part, note = finished_part(stopped)
            assert screen.view.note == note
            if part is not None:
                assert_shows(screen.view, part)
            # And again, smaller: it runs to the end.
            await type_value(pilot, "episodes", "4")
            await type_value(pilot, "sessions", "3")
            await pilot.press("f5")
            await trained(pilot, screen)
            assert not screen.stopped and app.model.results.complete
            expected = run_experiment(lab, Experiment(episodes=4, sessions=3))
            assert_same_results(app.model.results, expected)
            assert_shows(screen.view, expected)

    run(scenario())


def test_the_greedy_robot_ends_in_the_goal_or_loops_or_is_cut(lab):
    async def scenario():
        app = HfdLabApp(lab=lab, start=start_pose(lab), speed=32.0)
        async with app.run_test(size=(120, 40)) as pilot:
            screen = await open_training(pilot)
            await type_value(pilot, "episodes", "5")
            await type_value(pilot, "sessions", "2")
            await pilot.press("f5")
            await trained(pilot, screen)
            assert screen.check_action("greedy", ()) is True
            await pilot.press("5", "a", "a")  # the policy of HfDAQL, session 1
            await trained(pilot, screen)
            view = screen.query_one(PolicyView)
            learned = view.learned[(id(app.model.results), 2, 0)]
            assert learned.reproduced and learned.episodes == 5
            np.testing.assert_array_equal(view.actions, policy.policy_at(lab, learned, 0))
            await pilot.press("full_stop", "v")  # heading 1, the policy without V
            assert view.heading == 1 and view.map.heat_values is None
            np.testing.assert_array_equal(view.actions, policy.policy_at(lab, learned, 1))
            await pilot.press("g")
            await trained(pilot, screen)
            poses = app.model.greedy
            assert poses.ndim == 2 and poses.shape[1] == 3 and poses.dtype == np.float64
            run = view.greedy
            np.testing.assert_array_equal(run.poses, poses)
            end = lab.cell_of(*poses[-1, :2])
            assert run.reached_goal == bool(lab.goal[end[1], end[0]])
            assert run.reached_goal or run.looped or run.steps == policy.GREEDY_CAP
            # A click on the policy map starts the robot in that cell, at the heading shown.
            i, j = 30, 4
            assert lab.reachable[j, i] and not lab.goal[j, i]
            await pilot.click("#policy-map", offset=(2 * i + 1, lab.ny - j))
            await trained(pilot, screen)
            assert tuple(app.model.greedy[0]) == (*lab.centre(i, j), 1.0)
            assert app.screen is screen, "a click on the policy starts no demonstration"

    run(scenario())


def test_stepping():
    episodes = SETTINGS[ROW["episodes"]]
    assert stepped(episodes, 500, 1) == 1000 and stepped(episodes, 500, -1) == 200
    assert stepped(episodes, 300, 1) == 500 and stepped(episodes, 1, -1) == 1
    assert stepped(SETTINGS[ROW["alpha"]], 0.2, 1) == 0.25


@pytest.mark.parametrize("sessions", [1, 3])
def test_a_stopped_run_shows_the_part_that_finished(lab, sessions):
    import threading

    exp = Experiment(episodes=50, sessions=sessions, algorithms=("q", "hfdaql"))
    whole = run_experiment(lab, exp)
    part = replace(whole, done=whole.done.copy())
    part.done[:, -1] = 25  # the last session stopped half way
    shown, note = finished_part(part)
    if sessions == 1:
        assert shown.experiment.episodes == 25 and "first 25 episodes" in note
    else:
        assert shown.experiment.sessions == sessions - 1 and "2 sessions" in note
    cancel = threading.Event()
    cancel.set()
    nothing = run_experiment(lab, exp, cancel=cancel)
    assert finished_part(nothing)[0] is None


def test_the_lab_and_back_keep_the_screen_and_a_training_goes_on_meanwhile(lab):
    async def scenario():
        app = HfdLabApp(lab=lab, start=start_pose(lab), speed=32.0)
        async with app.run_test(size=(120, 40)) as pilot:
            screen = await open_training(pilot)
            await type_value(pilot, "episodes", "50")
            await type_value(pilot, "sessions", "4")
            await pilot.press("f5", "escape")  # back to the lab while it trains
            assert app.screen is not screen
            await trained(pilot, screen)
            assert app.model.results is not None and app.model.results.complete
            assert "training finished" in "\n".join(str(line) for line in app.query_one(
                "#log").lines)  # fmt: skip
            await pilot.press("T")
            assert app.screen is screen and screen.view.results is app.model.results
            assert screen.query_one(SettingsPanel).values["sessions"] == 4
            expected = run_experiment(lab, Experiment(episodes=50, sessions=4))
            assert_same_results(app.model.results, expected)

    run(scenario())
