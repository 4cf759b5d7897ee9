"""Saved sessions in the app and replay mode: ctrl+s and ctrl+o as a teacher uses them,
the physics engine re-animating the recorded tracks, and re-runs that say whether a
file reproduces; plus the plain re-animation and `hfdlab replay` on a bad file."""

import asyncio
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from textual.widgets import Input

from hfdlab.core.demo_sets import default_set
from hfdlab.core.demonstrations import teacher_demonstrations
from hfdlab.core.learning import path_actions
from hfdlab.core.params import Params
from hfdlab.saves.replay import Reanimation, tracks
from hfdlab.saves.session import load_session, save_session
from hfdlab.sim.physics import PhysicsEngine
from hfdlab.sim.robot import Action
from hfdlab.tui.app import HfdLabApp
from hfdlab.tui.cli import _session_file_as_command, main
from hfdlab.tui.screens.dialogs import ConfirmScreen, PathScreen
from hfdlab.tui.screens.replay import SPEEDS, ReplayScreen

from .test_app import settle, start_pose

CCW = int(Action.TURN_CCW)


def run(coroutine):
    return asyncio.run(coroutine)


@pytest.fixture(scope="module")
def trained(tmp_path_factory) -> Path:
    """A session saved by `hfdlab train --save`: 2 sessions × 3 episodes."""
    path = tmp_path_factory.mktemp("train") / "small.hfd"
    code = main(["train", "--episodes", "3", "--sessions", "2", "--quiet", "--no-plots",
                 "--max-steps", "20000", "--save", str(path)])  # fmt: skip
    assert code == 0
    return path


async def replaying(pilot) -> ReplayScreen:
    """Wait until replay mode is open and everything has settled."""
    app = pilot.app
    for _ in range(1000):
        await app.workers.wait_for_complete()
        await pilot.pause()
        if isinstance(app.screen, ReplayScreen) and app.settled:
            return app.screen
        await pilot.pause(0.005)
    raise AssertionError("replay mode never opened")


async def reran(pilot) -> ReplayScreen:
    """In replay mode, r, and wait until the re-run has said whether it reproduces."""
    await replaying(pilot)
    await pilot.press("r")
    return await replaying(pilot)


async def answer(pilot, text: str | None) -> None:
    """Type `text` into the path dialog now open and press Enter (None: keep the default)."""
    await pilot.pause()
    assert isinstance(pilot.app.screen, PathScreen)
    if text is not None:
        pilot.app.screen.query_one(Input).value = text
    await pilot.press("enter")
    await pilot.pause()


def notifications(app) -> list[str]:
    return [n.message for n in app._notifications]


def same_demonstrations(a, b) -> bool:
    return len(a) == len(b) and all(
        np.array_equal(x.states, y.states) and np.array_equal(x.actions, y.actions)
        and np.array_equal(x.poses, y.poses) and x.source == y.source
        for x, y in zip(a, b, strict=True)
    )  # fmt: skip


# -- saving and opening in the app -----------------------------------------------------------


def test_ctrl_s_saves_the_teacher_demonstrations_and_ctrl_o_opens_them_again(
    lab, tmp_path, monkeypatch
):
    monkeypatch.chdir(tmp_path)  # ctrl+s offers session.hfd in the current folder
    teacher = default_set(lab, Params(), 3).demonstrations  # what the lab's t loads

    async def scenario():
        app = HfdLabApp(lab=lab, start=start_pose(lab), seed=3, speed=32.0)
        async with app.run_test(size=(120, 40)) as pilot:
            await settle(pilot)
            await pilot.press("t", "2", "4")  # the teacher; τ and η up
            await settle(pilot)
            await pilot.press("ctrl+s")
            await answer(pilot, None)
            await settle(pilot)
            saved = load_session(tmp_path / "session.hfd")
            assert same_demonstrations(saved.demonstrations, teacher)
            assert saved.experiment.params == app.model.params and saved.experiment.seed == 3
            assert saved.results is None and saved.lab.map.to_toml() == lab.map.to_toml()
            # Saving over it asks first; "n" keeps the file as it was.
            before = (tmp_path / "session.hfd").read_bytes()
            await pilot.press("1", "ctrl+s")  # τ down: the next save would differ
            await answer(pilot, None)
            assert isinstance(app.screen, ConfirmScreen)
            await pilot.press("n")
            await settle(pilot)
            assert (tmp_path / "session.hfd").read_bytes() == before
            await pilot.press("ctrl+s")
            await answer(pilot, None)
            await pilot.press("y")
            await settle(pilot)
            assert load_session(tmp_path / "session.hfd").experiment.params == app.model.params
            # A new demonstration under way and a deleted one: ctrl+o brings the file back.
            await pilot.press("m", "delete", "escape", "up")
            await settle(pilot)
            assert len(app.model.demonstrations) == 4
            await pilot.press("ctrl+o")
            await answer(pilot, str(tmp_path / "session.hfd"))
            screen = await replaying(pilot)
            assert same_demonstrations([r.demonstration for r in app.model.demonstrations], teacher)
            assert [t.kind for t in screen.tracks] == ["demonstration"] * 5
            assert app.model.params == load_session(tmp_path / "session.hfd").experiment.params
            await pilot.press("escape")
            await settle(pilot)
            assert app.screen is app.screen_stack[0] and app.lab_screen.recorder.actions == []

    run(scenario())


@pytest.mark.parametrize("content, words", [
    (b"PK\x03\x04 this is no zip archive", "not an hfdlab session"),
    (None, "no such file"),
], ids=["corrupt", "missing"])  # fmt: skip
def test_ctrl_o_on_a_bad_file_notifies_one_line_and_keeps_the_session(
    lab, tmp_path, content, words
):
    bad = tmp_path / "bad.hfd"
    if content is not None:
        bad.write_bytes(content)

    async def scenario():
        app = HfdLabApp(lab=lab, start=start_pose(lab), seed=3, speed=32.0)
        async with app.run_test(size=(80, 24)) as pilot:
            await settle(pilot)
            await pilot.press("t")
            await settle(pilot)
            await pilot.press("left")  # a demonstration under way
            await settle(pilot)
            demos, params = app.model.demonstrations, app.model.params
            recorder = app.lab_screen.recorder
            pose = app.model.physics.pose
            await pilot.press("ctrl+o")
            await answer(pilot, str(bad))
            await settle(pilot)
            (message,) = [m for m in notifications(app) if str(bad) in m]
            assert words in message and "\n" not in message
            assert app.screen is app.screen_stack[0]
            assert app.model.demonstrations == demos and app.lab_screen.recorder is recorder
            assert recorder.actions == [CCW] and app.model.params == params
            assert app.model.physics.pose == pose and app.model.results is None
            await pilot.press("left")  # and the demonstration goes on
            await settle(pilot)
            assert recorder.actions == [CCW, CCW]

    run(scenario())


def test_ctrl_o_on_a_session_of_another_map_brings_that_map(lab, tmp_path):
    from hfdlab.core.experiment import Experiment
    from hfdlab.saves.session import Session

    from .conftest import ROOM, make_lab

    room = make_lab(ROOM)
    path = tmp_path / "room.hfd"
    save_session(path, Session(room, Experiment(), teacher_demonstrations(room, 2, 5)))

    async def scenario():
        app = HfdLabApp(lab=lab, start=start_pose(lab), speed=32.0)
        async with app.run_test(size=(120, 40)) as pilot:
            await settle(pilot)
            await pilot.press("ctrl+o")
            await answer(pilot, str(path))
            screen = await replaying(pilot)
            assert len(screen.tracks) == 2 and screen.query_one("#map").nx == room.nx
            await pilot.press("escape")
            await settle(pilot)
            assert app.model.lab.map.name == "test room" and app.lab_screen.map.nx == room.nx
            assert app.model.physics.lab is app.model.lab and len(app.model.demonstrations) == 2
            x, y, _ = app.model.physics.pose
            assert 0 < x < room.map.width and 0 < y < room.map.height
            await pilot.press("left")
            await settle(pilot)
            assert app.lab_screen.recorder.actions == [CCW]

    run(scenario())


# -- replay mode ---------------------------------------------------------------------------


def test_the_physics_engine_re_animates_every_track_of_a_trained_session(trained):
    session = load_session(trained)
    found = tracks(session)
    kinds = [t.kind for t in found]
    assert kinds == ["demonstration"] * 5 + ["episode"] * 6
    physics = PhysicsEngine(session.lab)
    for track in found:
        replay = Reanimation(physics, track)
        replay.seek(len(track))
        assert len(replay.checks) == len(track) and not replay.disagreements, track.label
        assert replay.worst < 1e-6
        end = track.poses[-1]
        assert np.hypot(*(np.array(replay.pose()[:2]) - end[:2])) < 1e-6
    # Back and forth: the same poses again.
    replay = Reanimation(physics, found[0])
    replay.seek(10)
    tenth = replay.pose()
    replay.seek(3)
    replay.seek(10)
    assert replay.pose() == tenth and replay.position == 10
    # The actions read back from an episode's headings are the ones it took.
    path = session.results.paths[(2, 0)]
    assert len(path_actions(path)) == len(path) - 1
    # A greedy run (poses before each action and the end, as a path) is a track too.
    session.greedy = path[:30].copy()
    (greedy,) = [t for t in tracks(session) if t.kind == "greedy"]
    replay = Reanimation(physics, greedy)
    replay.seek(len(greedy))
    assert len(greedy) == 29 and not replay.disagreements


def test_a_recording_that_disagrees_is_reported_where_it_does(trained):
    session = load_session(trained)
    demo = session.demonstrations[0]
    poses = demo.poses.copy()
    poses[4, 0] += 0.03  # 3 cm off after the 4th action
    track = tracks(session)[0]
    replay = Reanimation(PhysicsEngine(session.lab), replace(track, poses=poses))
    replay.seek(len(track))
    (bad,) = replay.disagreements
    assert bad.action == 3 and abs(bad.distance - 0.03) < 1e-6
    assert "action 4: 3.0 cm apart" in bad.describe()


def test_replay_steps_through_a_demonstration_and_an_episode(trained, tmp_path):
    session = load_session(trained)

    async def scenario():
        app = HfdLabApp(lab=session.lab, session=session, session_path=trained, speed=32.0)
        async with app.run_test(size=(120, 40)) as pilot:
            screen = await replaying(pilot)
            demo = screen.tracks[0]
            for t in range(1, 6):  # five actions, one key each, every alternate
                await pilot.press(("right", "l", "full_stop")[t % 3])
                await settle(pilot)
                assert screen.reanimation.position == t
                x, y, k = screen.reanimation.pose()
                rx, ry, rk = demo.poses[t]
                assert np.hypot(x - rx, y - ry) < 0.01 and k == rk
            assert not screen.reanimation.disagreements
            await pilot.press("left", "h")
            await settle(pilot)
            assert screen.reanimation.position == 3
            assert "✓ physics = recording: 5 actions checked" in screen.check_text().plain
            # Jump to HfDAQL's first episode of session 1 in the list and play it fast.
            target = next(n for n, t in enumerate(screen.tracks) if t.short == "ep. 1 HfDAQL s1")
            for _ in range(target):
                await pilot.press("down")
            await pilot.press("enter")
            episode = screen.tracks[target]
            assert screen.reanimation.track is episode and screen.reanimation.position == 0
            while screen.speed < SPEEDS[-1]:
                await pilot.press("plus")
            await pilot.press("space")
            for _ in range(2000):
                await pilot.pause(0.01)
                if not screen.playing:
                    break
            replay = screen.reanimation
            assert replay.at_end and len(replay.checks) == len(episode) > 100
            assert not replay.disagreements and replay.worst < 0.01
            assert "■ at the end" in screen.status_text().plain
            # A hundred back, one forward: the same poses as before.
            before = replay.replayed[len(episode) - 99]
            await pilot.press("left_square_bracket", "right")
            await settle(pilot)
            assert replay.position == len(episode) - 99 and replay.pose() == before
            # ctrl+s in replay mode writes the same session again, results and all.
            await pilot.press("ctrl+s")
            await answer(pilot, str(tmp_path / "again"))  # .hfd is added
            await replaying(pilot)
            again = load_session(tmp_path / "again.hfd")
            assert np.array_equal(again.results.records, session.results.records)
            assert again.results.paths.keys() == session.results.paths.keys()
            assert all(np.array_equal(again.results.paths[k], session.results.paths[k])
                       for k in again.results.paths)  # fmt: skip
            assert same_demonstrations(again.demonstrations, session.demonstrations)
            assert again.experiment == session.experiment

    run(scenario())


def test_a_disagreement_is_shown_on_screen(trained, tmp_path):
    session = load_session(trained)
    demo = session.demonstrations[1]
    demo.poses[2, 1] += 0.02  # the recording says 2 cm further north after action 2
    path = tmp_path / "off.hfd"
    save_session(path, session)

    async def scenario():
        app = HfdLabApp(lab=session.lab, session=load_session(path), session_path=path,
                        speed=32.0)  # fmt: skip
        async with app.run_test(size=(80, 24)) as pilot:
            screen = await replaying(pilot)
            await pilot.press("down", "enter", "right", "right", "right")
            await settle(pilot)
            text = screen.check_text().plain
            assert "⚠ DIFFERS: 1 of 3 actions" in text and "action 2: 2.0 cm apart" in text
            assert screen.query_one("#replay-check").has_class("-differs")
            assert any("disagree at action 2" in m for m in notifications(app))

    run(scenario())


def test_rerun_reproduces_a_trained_file_and_not_one_whose_records_were_altered(
    trained, tmp_path
):
    altered = tmp_path / "altered.hfd"
    session = load_session(trained)
    session.results.records[1, 0, 2, 0] += 1  # one more step in one episode
    save_session(altered, session)

    async def scenario():
        good = load_session(trained)
        app = HfdLabApp(lab=good.lab, session=good, session_path=trained, speed=32.0)
        async with app.run_test(size=(120, 40)) as pilot:
            screen = await reran(pilot)
            assert screen.reproduction.identical
            assert screen.rerun_text().plain.startswith("✓ reproduced: the re-run equals")
            # ctrl+o in replay mode: the altered file in place of this one.
            await pilot.press("ctrl+o")
            await answer(pilot, str(altered))
            screen = await replaying(pilot)
            assert screen.path == altered and len(app.screen_stack) == 2
            screen = await reran(pilot)
            assert not screen.reproduction.identical
            text = screen.rerun_text().plain
            assert text.startswith("✗ not reproduced") and "1 per-episode figures differ" in text

    run(scenario())


def test_a_reruns_progress_counts_to_its_total_over_every_demonstration_set(tmp_path):
    """A file of two demonstration sets: the re-run's "… of N episodes" counts every
    set's runs, and its count ends at N (it went to 2N of N)."""
    path = tmp_path / "two-sets.hfd"
    assert main(["train", "--episodes", "3", "--sessions", "2", "--demo-sets", "2", "--quiet",
                 "--no-plots", "--max-steps", "20000", "--save", str(path)]) == 0

    async def scenario():
        session = load_session(path)
        app = HfdLabApp(lab=session.lab, session=session, session_path=path, speed=32.0)
        async with app.run_test(size=(120, 40)) as pilot:
            screen = await reran(pilot)
            assert screen.reproduction.identical
            # The count and total the progress line showed last, before "✓ reproduced".
            assert screen._rerun_progress == (3 * 2 * 2 * 3, 3 * 2 * 2 * 3)

    run(scenario())


# -- the command line ------------------------------------------------------------------------


def test_hfdlab_replay_on_a_bad_file_is_one_line_and_exit_2(capsys, tmp_path, trained):
    bad = tmp_path / "cut.hfd"
    bad.write_bytes(trained.read_bytes()[:500])
    for argv, words in (
        (["replay", str(bad)], "not an hfdlab session (not a zip archive, or cut short)"),
        ([str(bad)], "not an hfdlab session"),  # hfdlab FILE.hfd: the same
        (["replay", str(tmp_path / "none.hfd")], "none.hfd: no such file"),
        (["replay"], "the following arguments are required: FILE"),
    ):
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert words in err and len(err.strip().splitlines()) == 1 and "Traceback" not in err


def test_a_session_file_given_alone_means_replay():
    assert _session_file_as_command(["s.hfd"]) == ["replay", "s.hfd"]
    assert _session_file_as_command(["--seed", "3", "a/b.hfd"]) == ["--seed", "3", "replay",
                                                                   "a/b.hfd"]  # fmt: skip
    assert _session_file_as_command(["info", "s.hfd"]) == ["info", "s.hfd"]
    assert _session_file_as_command(["--map", "x.hfd"]) == ["--map", "x.hfd"]


def test_ctrl_o_takes_a_minari_dataset_as_the_labs_demonstrations(lab, tmp_path, monkeypatch):
    from hfdlab.core.demonstrations import teacher_demonstration
    from hfdlab.saves.minari import export_dataset

    from .conftest import ROOM, make_lab

    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "datasets"))
    teacher = teacher_demonstrations(lab, 3, 11)
    export_dataset(lab, teacher, "class/lab-v0")
    room = make_lab(ROOM)
    export_dataset(room, [teacher_demonstration(room, 4)], "class/room-v0")

    async def scenario():
        app = HfdLabApp(lab=lab, start=start_pose(lab), seed=5, speed=32.0)
        async with app.run_test(size=(120, 40)) as pilot:
            await settle(pilot)
            params = app.model.params
            await pilot.press("ctrl+o")
            await answer(pilot, "minari:class/lab-v0")
            screen = await replaying(pilot)
            assert [t.kind for t in screen.tracks] == ["demonstration"] * 3
            assert same_demonstrations([r.demonstration for r in app.model.demonstrations],
                                       teacher)  # fmt: skip
            assert app.model.params == params and app.model.seed == 5 and app.model.path is None
            await pilot.press("escape")
            await settle(pilot)
            # A dataset of another map brings that map, as a session file does.
            await pilot.press("ctrl+o")
            await answer(pilot, "minari:class/room-v0")
            await replaying(pilot)
            assert app.model.lab.map.name == "test room" and len(app.model.demonstrations) == 1
            await pilot.press("escape")
            await settle(pilot)
            demos = app.model.demonstrations
            await pilot.press("ctrl+o")
            await answer(pilot, "minari:class/[bold]none-v0")
            await settle(pilot)
            (note,) = [n for n in app._notifications if "none-v0" in n.message]
            assert "is not a Minari dataset id" in note.message and "[bold]" in note.message
            assert note.markup is False  # the id is shown as typed, not as markup
            await pilot.press("ctrl+o")
            await answer(pilot, "minari:class/none-v0")
            await settle(pilot)
            (message,) = [m for m in notifications(app) if "class/none-v0: no such" in m]
            assert app.model.demonstrations == demos and app.screen is app.screen_stack[0]

    run(scenario())
