"""The app in front of a class (issue 10), driven through a Pilot as a teacher meets it:
paths with markup and overlong names in ctrl+s and ctrl+o, a file the screens could
not show, floods of every key that triggers work, F5/F6 storms, resize storms on
every screen and results tab, and the autosave that a lost connection must not beat.
What a process does in a terminal (ctrl+q while training, SIGHUP) is in
test_classroom_process.py."""

from __future__ import annotations

import asyncio
import contextlib
import os
import random

import numpy as np
import pytest
from textual import events
from textual.widgets._toast import Toast
from textual.worker import WorkerCancelled

from hfdlab.core.demo_sets import default_set
from hfdlab.core.experiment import Experiment, run_experiment
from hfdlab.core.heuristics import spread
from hfdlab.core.params import Params
from hfdlab.saves.session import load_session
from hfdlab.tui import teleop
from hfdlab.tui.app import HfdLabApp
from hfdlab.tui.cli import main
from hfdlab.tui.screens.dialogs import RestoreScreen
from hfdlab.tui.screens.lab import ETA_STEP, HEADINGS, TAU_STEP
from hfdlab.tui.screens.replay import ReplayScreen
from hfdlab.tui.screens.training import RunState
from hfdlab.tui.widgets.results_view import ResultsView

from .hostile import member_swap, rewrite, snapshot
from .test_app import settle, start_pose
from .test_replay import answer, replaying, same_demonstrations
from .test_training import open_training, type_value
from .test_training import trained as training_settled

FLOOD = 2000  # key presses at once, as an SSH session's key repeat delivers them
# The corners of 40 × 12 … 200 × 60 and the layouts' edges between (tmux tries the rest).
SIZES = [(40, 12), (200, 60), (80, 24), (200, 12), (40, 60), (119, 35)]


def run(coroutine):
    return asyncio.run(coroutine)


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """A session saved by `hfdlab train --save`: 2 sessions × 3 episodes."""
    path = tmp_path_factory.mktemp("train") / "small.hfd"
    assert main(["train", "--episodes", "3", "--sessions", "2", "--quiet", "--no-plots",
                 "--max-steps", "20000", "--save", str(path)]) == 0  # fmt: skip
    return path


def toasts(app) -> list[str]:
    """The notifications on screen, as the terminal shows them (title and message)."""
    return [toast.render().plain for toast in app.screen.query(Toast)]


def screen_text(app) -> str:
    """Every row of the terminal as it is drawn now."""
    return "\n".join(strip.text for strip in app.screen._compositor.render_strips())


def on_screen(text: str, app) -> bool:
    """Whether `text` is drawn, perhaps wrapped over rows (whitespace is not compared)."""
    return "".join(text.split()) in "".join(screen_text(app).split())


def logged(text: str, app) -> bool:
    """Whether the lab's log holds `text` (perhaps wrapped over rows)."""
    lines = "".join(strip.text for strip in app.lab_screen.query_one("#log").lines)
    return "".join(text.split()) in "".join(lines.split())


def post_keys(app, keys) -> None:
    """Keys as a terminal delivers them in a burst: all queued before any is handled."""
    for key in keys:
        character = {"comma": ",", "full_stop": ".", "minus": "-", "plus": "+"}.get(key, key)
        app.post_message(events.Key(key, character if len(character) == 1 else None))


async def drawn(pilot, done, what: str, pauses: int = 1000) -> None:
    """Pause until `done()` holds, at most `pauses` times."""
    for _ in range(pauses):
        await pilot.pause(0.01)
        if done():
            return
    raise AssertionError(f"{what}: not within {pauses} pauses")


# -- items 2 and 3: what a path may hold, shown as it is -----------------------------


MARKUP = ["[/]", "[bold red]", "[goal]", "[[obstacle]]", "[low, high]", "[link=x]y[/link]"]


def test_markup_in_the_paths_of_ctrl_s_and_ctrl_o_is_shown_literally(lab, tmp_path):
    folder = tmp_path / "class[/]notes"
    folder.mkdir(parents=True)  # "class[" holding "]notes"
    name = "[bold red]week 1.hfd"
    missing = tmp_path / "x[/]" / "a.hfd"
    corrupt = tmp_path / "odd" / "[bold red]bad.hfd"
    corrupt.parent.mkdir()
    corrupt.write_bytes(b"PK\x03\x04 not a zip [/] at all")

    async def scenario():
        app = HfdLabApp(lab=lab, start=start_pose(lab), seed=3, speed=32.0)
        async with app.run_test(size=(120, 40), notifications=True) as pilot:
            await settle(pilot)
            await pilot.press("t")
            await settle(pilot)
            # A save into a folder with markup in its name, under a name with markup.
            await pilot.press("ctrl+s")
            await answer(pilot, str(folder / name))
            await settle(pilot)
            saved = load_session(folder / name)
            assert len(saved.demonstrations) == 5
            assert any(f"{name}: 5 demonstrations saved" in t for t in toasts(app))
            assert logged(f"saved the session to {folder / name}", app)
            app.clear_notifications()
            # A save into a folder that does not exist: one line, the path as typed.
            await pilot.press("ctrl+s")
            await answer(pilot, str(missing))
            await settle(pilot)
            (shown,) = toasts(app)
            assert str(missing.parent) in shown and "no such folder" in shown
            assert not missing.parent.exists()
            app.clear_notifications()
            # Opening a corrupt file under a name with markup: one line, the path whole.
            await pilot.press("ctrl+o")
            await answer(pilot, str(corrupt))
            await settle(pilot)
            (shown,) = toasts(app)
            assert str(corrupt) in shown and "not an hfdlab session" in shown
            assert app.screen is app.lab_screen and len(app.model.demonstrations) == 5
            app.clear_notifications()
            # And the good file opens: replay mode names it as it is.
            await pilot.press("ctrl+o")
            await answer(pilot, str(folder / name))
            screen = await replaying(pilot)
            assert name in screen.sub_title and on_screen(name, app)
            assert same_demonstrations(screen.session.demonstrations, saved.demonstrations)

    run(scenario())


@pytest.mark.parametrize("text", MARKUP)
def test_a_notification_or_a_log_line_quoting_markup_shows_it_as_it_is(lab, tmp_path, text):
    path = tmp_path / f"a{text}b.hfd"

    async def scenario():
        app = HfdLabApp(lab=lab, start=start_pose(lab), speed=32.0)
        async with app.run_test(size=(120, 40), notifications=True) as pilot:
            await settle(pilot)
            await pilot.press("ctrl+o")
            await answer(pilot, str(path))
            await settle(pilot)
            (shown,) = toasts(app)
            assert f"a{text}b.hfd" in shown and "no such file" in shown
            assert logged(f"cannot open: {path}", app)

    run(scenario())


def test_ctrl_s_with_a_file_name_over_255_bytes_is_one_line_and_writes_nothing(lab, tmp_path):
    long = tmp_path / ("é" * 130 + ".hfd")  # 264 bytes in UTF-8, 134 characters

    async def scenario():
        app = HfdLabApp(lab=lab, start=start_pose(lab), seed=3, speed=32.0)
        async with app.run_test(size=(120, 40), notifications=True) as pilot:
            await settle(pilot)
            await pilot.press("t")
            await settle(pilot)
            await pilot.press("ctrl+s")
            await answer(pilot, str(long))
            await settle(pilot)
            (shown,) = toasts(app)
            assert "file name too long" in shown and "255" in shown
            assert os.listdir(tmp_path) == []
            # The app goes on: the same session saves under a shorter name.
            await pilot.press("ctrl+s")
            await answer(pilot, str(tmp_path / "short.hfd"))
            await settle(pilot)
            assert len(load_session(tmp_path / "short.hfd").demonstrations) == 5

    run(scenario())


# -- item 4: a file the screens could not show is one line before the screen changes ----


def test_ctrl_o_on_a_first_episode_path_without_poses_is_one_line_in_the_lab(
    lab, tmp_path, trained
):
    bad = rewrite(trained, tmp_path / "no-poses.hfd",
                  member_swap("results/paths/0/0.npy", np.zeros((0, 3))))  # fmt: skip

    async def scenario():
        app = HfdLabApp(lab=lab, start=start_pose(lab), seed=3, speed=32.0)
        async with app.run_test(size=(120, 40), notifications=True) as pilot:
            await settle(pilot)
            await pilot.press("t")
            await settle(pilot)
            demos = app.model.demonstrations
            await pilot.press("ctrl+o")
            await answer(pilot, str(bad))
            await settle(pilot)
            (shown,) = toasts(app)
            title, message = shown.split("\n", 1)
            assert title == "cannot open" and "\n" not in message
            assert message.startswith(str(bad)) and "holds no pose" in message
            assert app.screen is app.lab_screen and app.model.demonstrations == demos
            assert app.model.results is None
            # The good file still opens.
            await pilot.press("ctrl+o")
            await answer(pilot, str(trained))
            await replaying(pilot)

    run(scenario())


# -- items 8 and 9: ctrl+o on what is not a regular file ------------------------------


def test_ctrl_o_on_a_fifo_dev_zero_or_a_link_to_a_fifo_is_one_line_and_the_keys_still_work(
    lab, tmp_path, trained
):
    fifo = tmp_path / "pipe.hfd"
    os.mkfifo(fifo)
    link = tmp_path / "link.hfd"
    link.symlink_to(fifo)
    saved = tmp_path / "after.hfd"
    bad = {fifo: "is a FIFO", "/dev/zero": "is a character device", link: "is a FIFO"}

    async def scenario():
        app = HfdLabApp(lab=lab, start=start_pose(lab), seed=3, speed=32.0)
        async with app.run_test(size=(120, 40), notifications=True) as pilot:
            await settle(pilot)
            await pilot.press("t")
            await settle(pilot)
            demos = app.model.demonstrations
            before = snapshot(tmp_path)
            for path, problem in bad.items():
                await pilot.press("ctrl+o")
                await answer(pilot, str(path))
                # Waited for by pauses, not for the workers: a read that hangs fails here.
                await drawn(pilot, lambda: toasts(app) and not app.session_busy, str(path))
                (shown,) = toasts(app)
                title, message = shown.split("\n", 1)
                assert title == "cannot open" and "\n" not in message
                assert message.startswith(str(path)) and problem in message, message
                assert logged(f"cannot open: {path}", app)
                assert not any(w.is_running for w in app.workers if w.group == "session")
                assert app.screen is app.lab_screen and app.model.demonstrations == demos
                assert app.check_action("open_session", ()) and app.check_action(
                    "save_session", ())  # fmt: skip
                app.clear_notifications()
            assert snapshot(tmp_path) == before and fifo.is_fifo() and link.is_symlink()
            # ctrl+s and ctrl+o work as before: the demonstrations save, a session opens.
            await pilot.press("ctrl+s")
            await answer(pilot, str(saved))
            await settle(pilot)
            assert same_demonstrations(load_session(saved).demonstrations,
                                       [r.demonstration for r in demos])  # fmt: skip
            await pilot.press("ctrl+o")
            await answer(pilot, str(trained))
            screen = await replaying(pilot)
            assert screen.session.results is not None

    run(asyncio.wait_for(scenario(), 300))  # bounded: a hang is a failure, not a stall


# -- item 5: floods of every key that triggers work -----------------------------------


def _param_after(params, key: str):
    """What one press of 1-6 makes of (τ, η, radius), as the lab steps and bounds them."""
    tau, eta, radius = params
    step = 1 if int(key) % 2 == 0 else -1
    if key in "12":
        tau = round(min(max(tau + step * TAU_STEP, TAU_STEP), 1.0), 2)
    elif key in "34":
        eta = min(max(eta + step * ETA_STEP, 1.0), 100.0)
    else:
        radius = min(max(radius + step, 0), 40)
    return tau, eta, radius


def _view_after(view: dict, key: str) -> dict:
    """What one press of o , . s p - + makes of what the lab shows."""
    view = dict(view)
    order = [None, *range(HEADINGS)]
    speeds = teleop.SPEEDS
    if key == "o":
        view["overlay"] = not view["overlay"]
    elif key in ("comma", "full_stop") and view["overlay"]:  # off without the heat map
        step = 1 if key == "full_stop" else -1
        view["heading"] = order[(order.index(view["heading"]) + step) % len(order)]
    elif key == "s":
        view["sonar"] = not view["sonar"]
    elif key == "p":
        view["trails"] = not view["trails"]
    elif key in ("minus", "plus"):
        index = speeds.index(view["speed"]) + (1 if key == "plus" else -1)
        view["speed"] = speeds[min(max(index, 0), len(speeds) - 1)]
    return view


def _shown(screen) -> dict:
    return {"overlay": screen.overlay, "heading": screen.heat_heading, "sonar": screen.sonar,
            "trails": screen.trails, "speed": screen.teleop.speed}  # fmt: skip


@pytest.mark.parametrize("alphabet", [
    ["1", "2", "3", "4", "5", "6"],
    ["o", "comma", "full_stop"],
    ["s", "p", "minus", "plus"],
    ["1", "2", "3", "4", "5", "6", "o", "comma", "full_stop", "s", "p", "minus", "plus"],
], ids=["tau-eta-radius", "heat-map", "sonar-trails-speed", "all"])  # fmt: skip
def test_a_flood_of_keys_ends_as_the_last_press_leaves_it_and_the_lab_answers(lab, alphabet):
    presses = random.Random(len(alphabet)).choices(alphabet, k=FLOOD)

    async def scenario():
        app = HfdLabApp(lab=lab, start=start_pose(lab), seed=3, speed=32.0)
        async with app.run_test(size=(120, 40)) as pilot:
            await settle(pilot)
            await pilot.press("t")
            await settle(pilot)
            screen = app.lab_screen
            p = app.model.params
            params, view = (p.tau, p.eta, p.radius), _shown(screen)
            for key in presses:
                if key.isdigit():
                    params = _param_after(params, key)
                else:
                    view = _view_after(view, key)
            spreads, redraws = screen._spreader.runs, screen._redraw.calls
            post_keys(app, presses)
            await drawn(pilot, lambda: app.settled, "the lab settles after the flood", 1000)
            p = app.model.params
            assert (p.tau, p.eta, p.radius) == params
            assert _shown(screen) == view
            # The heat map is H spread with the last values; it was spread and the screen
            # drawn far fewer times than keys came (a spread, a frame, took several).
            np.testing.assert_array_equal(app.model.h, spread(lab, app.model.pairs(), p.eta,
                                                              p.tau, p.radius))  # fmt: skip
            digits = sum(k.isdigit() for k in presses)
            assert screen._spreader.runs - spreads <= max(3, digits // 10)
            assert screen._redraw.calls - redraws < FLOOD / 4
            # And the lab answers the next key at once.
            overlay = screen.overlay
            await pilot.press("o")
            await drawn(pilot, lambda: screen.overlay != overlay and app.settled,
                        "the heat map key after the flood", 50)  # fmt: skip

    run(scenario())


def test_a_flood_of_help_and_list_keys_leaves_what_the_last_press_asks(lab):
    async def scenario():
        app = HfdLabApp(lab=lab, start=start_pose(lab), seed=3, speed=32.0)
        async with app.run_test(size=(120, 40)) as pilot:
            await settle(pilot)
            await pilot.press("t")
            await settle(pilot)
            post_keys(app, ["question_mark"] * (FLOOD + 1))  # odd: help stays open
            await drawn(pilot, lambda: app.settled, "help after the flood", 300)
            assert app.screen.__class__.__name__ == "HelpScreen"
            assert len(app.screen_stack) == 2
            await pilot.press("escape")
            await drawn(pilot, lambda: app.screen is app.lab_screen, "help closes", 50)

    run(scenario())


# -- item 6: F5/F6 storms on the training screen --------------------------------------


@pytest.mark.parametrize("spaced", [False, True], ids=["burst", "spaced"])
def test_an_f5_f6_storm_never_leaves_training_stopping_and_f5_works_after(lab, spaced):
    async def scenario():
        app = HfdLabApp(lab=lab, start=start_pose(lab), speed=32.0)
        async with app.run_test(size=(120, 40)) as pilot:
            screen = await open_training(pilot)
            await type_value(pilot, "episodes", "40")  # two chunks a session: stops land
            await type_value(pilot, "sessions", "2")
            states = set()
            for n in range(20):
                post_keys(app, ["f5" if n % 2 == 0 else "f6"])
                if spaced:
                    await pilot.pause(0.02 * (n % 4))
                    states.add(screen.state)
            await drawn(pilot, lambda: screen.state is RunState.IDLE,
                        "back to idle after the storm", 6000)  # fmt: skip
            with contextlib.suppress(WorkerCancelled):
                await training_settled(pilot, screen)
            assert screen.state is RunState.IDLE and "stopping" not in str(
                screen.query_one("#train-status").render())  # fmt: skip
            assert screen.check_action("start", ()) is True
            # F5 works afterwards, and its run is the experiment, whole.
            await type_value(pilot, "episodes", "4")
            await type_value(pilot, "sessions", "2")
            runs = screen.run
            await pilot.press("f5")
            await training_settled(pilot, screen)
            assert screen.run == runs + 1
            assert screen.state is RunState.IDLE and not screen.stopped
            expected = run_experiment(lab, Experiment(episodes=4, sessions=2))
            np.testing.assert_array_equal(app.model.results.records, expected.records)
            assert "trained 3 × 2 sessions × 4 episodes" in str(
                screen.query_one("#train-status").render())  # fmt: skip

    run(scenario())


# -- resize storms on every screen and results tab ------------------------------------


async def resize_storm(pilot, what: str, sizes=SIZES) -> None:
    """Every size of `sizes` in turn, each drawn whole; the app must live through it."""
    app = pilot.app
    for width, height in sizes:
        await pilot.resize_terminal(width, height)
        await pilot.pause()
        assert app.is_running, f"{what}: the app ended at {width} × {height}"
        rows = screen_text(app).split("\n")
        assert len(rows) == height and all(len(row) == width for row in rows), what
    await pilot.resize_terminal(120, 40)
    await pilot.pause()


def test_resize_storms_on_the_lab_and_replay_playing_and_its_results(lab, trained):
    async def scenario():
        app = HfdLabApp(lab=lab, start=start_pose(lab), seed=3, speed=32.0)
        async with app.run_test(size=(120, 40)) as pilot:
            await settle(pilot)
            await pilot.press("t", "o", "s")
            await settle(pilot)
            await resize_storm(pilot, "lab")
            await pilot.press("ctrl+o")
            await answer(pilot, str(trained))
            replay = await replaying(pilot)
            await pilot.press("space")
            await resize_storm(pilot, "replay, playing")
            await pilot.press("v")
            await drawn(pilot, lambda: replay._view_wanted != "replay-pane" and app.settled,
                        "the results of the file", 100)  # fmt: skip
            await resize_storm(pilot, "replay, results")
            assert isinstance(app.screen, ReplayScreen)

    run(scenario())


def test_resize_storms_on_training_while_it_runs_and_on_every_figure(lab):
    async def scenario():
        app = HfdLabApp(lab=lab, start=start_pose(lab), seed=3, speed=32.0)
        async with app.run_test(size=(120, 40)) as pilot:
            screen = await open_training(pilot)
            await type_value(pilot, "episodes", "6")
            await type_value(pilot, "sessions", "2")
            await pilot.press("f5")
            await resize_storm(pilot, "training, while it trains")
            await training_settled(pilot, screen)
            view = screen.query_one(ResultsView)
            for key, figure in zip("12345", ("curves", "t", "footprint", "summary", "policy"),
                                   strict=True):  # fmt: skip
                await pilot.press(key)
                await training_settled(pilot, screen)
                assert view.figure == figure
                await resize_storm(pilot, f"training, figure {figure}", SIZES[:3])
            await pilot.press("e")
            await resize_storm(pilot, "training, settings hidden")
            assert app.screen is screen and app.model.results.complete

    run(scenario())


def test_resize_storms_on_the_inspectors_overlays_while_it_auto_steps(lab):
    """The lesson's chapter 6 inspector, playing flat out, through every overlay: each
    size drawn whole, and the overlay still the inspector's own after the storm."""
    from hfdlab.tui import inspector_overlay as overlay
    from hfdlab.tui.lessons import load_lesson
    from hfdlab.tui.screens.inspector import InspectorScreen

    async def scenario():
        app = HfdLabApp(lab=lab, start=start_pose(lab), seed=3, speed=32.0,
                        lesson=load_lesson())  # fmt: skip
        async with app.run_test(size=(120, 40)) as pilot:
            await settle(pilot)
            while app.lesson.state.chapter_index != 5:
                await pilot.press("pagedown")
                await settle(pilot)
            screen = app.screen
            assert isinstance(screen, InspectorScreen) and screen.algorithm == "hfdaql"
            await pilot.press("plus", "plus", "plus", "plus", "p")
            for _ in overlay.MODES[1:]:
                await pilot.press("v")
                await resize_storm(pilot, f"inspector, {screen.mode}, playing", SIZES[:4])
            await pilot.press("p")
            await pilot.pause()
            assert not screen.playing and screen.inspector.taken > 0
            assert app.screen is screen
            ins, p = screen.inspector, screen.experiment.params
            want = overlay.build(screen.mode, lab, ins.q, ins.h, p.xi, p.eta, ins.visits,
                                 screen.heading, (screen.record.state.i, screen.record.state.j))
            assert screen.map.overlay_cells == want.cells

    run(scenario())


# -- item 17: the autosave -------------------------------------------------------------


def test_the_autosave_holds_the_demonstrations_and_the_next_start_restores_them(lab, tmp_path):
    folder = tmp_path / "autosave"
    teacher = default_set(lab, Params(), 3).demonstrations

    async def first():
        app = HfdLabApp(lab=lab, start=start_pose(lab), seed=3, speed=32.0, autosave=folder)
        async with app.run_test(size=(120, 40)) as pilot:
            await settle(pilot)
            await pilot.press("t", "2")
            await settle(pilot)  # the autosave written too
            path = app.autosaver.path
            saved = load_session(path)
            assert same_demonstrations(saved.demonstrations, teacher)
            assert saved.experiment.params == app.model.params
            assert logged(f"autosaving this session to {path}", app)
        return app, path

    app, path = run(first())
    assert app.end_autosave() == path and path.exists()  # nothing was saved with ctrl+s

    async def second(choice: str):
        app = HfdLabApp(lab=lab, start=start_pose(lab), seed=4, speed=32.0, autosave=folder)
        async with app.run_test(size=(120, 40)) as pilot:
            await drawn(pilot, lambda: isinstance(app.screen, RestoreScreen),
                        "the offer to restore", 3000)  # fmt: skip
            await pilot.pause()
            assert on_screen("5 demonstrations", app), screen_text(app)
            await pilot.press(choice)
            await settle(pilot)
            demos = [r.demonstration for r in app.model.demonstrations]
        return app, demos

    app, demos = run(second("escape"))  # later: it is offered again
    assert demos == [] and path.exists()
    assert app.end_autosave() is None
    app, demos = run(second("r"))
    assert same_demonstrations(demos, teacher)
    restored = app.end_autosave()  # restored and not saved: still unsaved work, kept
    assert restored is not None and restored != path and not path.exists()
    assert same_demonstrations(load_session(restored).demonstrations, teacher)
