"""The app as `hfdlab serve` runs it for a browser tab: sessions saved and opened in its
save folder and nowhere else, the letters a browser leaves to the page in the footer
and the help, and a layout for a browser window's default size."""

import asyncio
import os

import pytest
from textual.widgets import Footer

from hfdlab.core.demonstrations import teacher_demonstrations
from hfdlab.saves.folder import OutsideFolder, inside
from hfdlab.saves.session import load_session
from hfdlab.tui.app import HfdLabApp
from hfdlab.tui.keys import BROWSER_NOTE
from hfdlab.tui.screens.dialogs import ConfirmScreen, PathScreen
from hfdlab.tui.screens.help import HelpScreen
from hfdlab.tui.widgets.map_view import LabMap

from .test_app import settle, start_pose
from .test_replay import answer, notifications, replaying


def run(coroutine):
    return asyncio.run(coroutine)


@pytest.fixture
def folders(tmp_path):
    """The save folder, a folder beside it, and links from inside to outside."""
    saves, outside = tmp_path / "saves", tmp_path / "outside"
    saves.mkdir()
    outside.mkdir()
    (saves / "sub").mkdir()
    (saves / "out").symlink_to(outside, target_is_directory=True)
    (saves / "escape.hfd").symlink_to(outside / "escape.hfd")  # dangling: it would create it
    return saves, outside


def served(lab, saves, **kwargs) -> HfdLabApp:
    return HfdLabApp(lab=lab, start=start_pose(lab), seed=3, speed=32.0, save_dir=saves,
                     browser=True, **kwargs)  # fmt: skip


def _outside_names(saves, outside) -> list[str]:
    return ["../outside/a.hfd", str(outside / "b.hfd"), "out/c.hfd", "escape.hfd",
            "sub/../../outside/d.hfd", "~/e.hfd", "nul\x00.hfd", ".", "sub/.."]  # fmt: skip


def test_a_served_lab_saves_into_its_folder_and_nowhere_else(lab, folders, monkeypatch):
    saves, outside = folders
    monkeypatch.chdir(outside)  # the process's folder is no excuse either
    monkeypatch.setenv("HOME", str(outside))

    async def scenario():
        app = served(lab, saves)
        async with app.run_test(size=(120, 40)) as pilot:
            await settle(pilot)
            await pilot.press("t")
            await settle(pilot)
            for name in _outside_names(saves, outside):
                await pilot.press("S")  # the browser's save key
                await answer(pilot, name)
                await settle(pilot)
                assert not isinstance(app.screen, (PathScreen, ConfirmScreen)), name
                last = notifications(app)[-1]
                assert any(words in last for words in ("outside the save folder",
                           "not a usable file name", "is a folder")), (name, last)  # fmt: skip
            assert list(outside.iterdir()) == []
            # Inside it: the default, a subfolder, and its own absolute path.
            await pilot.press("S")
            await pilot.pause()
            assert app.screen.query_one("#dialog-input").value == "session.hfd"
            await answer(pilot, None)
            await settle(pilot)
            await pilot.press("ctrl+s")
            await answer(pilot, "sub/mine")
            await settle(pilot)
            await pilot.press("ctrl+s")
            await answer(pilot, str(saves / "whole.hfd"))
            await settle(pilot)
        return app

    app = run(scenario())
    assert sorted(p.name for p in saves.rglob("*.hfd") if not p.is_symlink()) == [
        "mine.hfd", "session.hfd", "whole.hfd"]  # fmt: skip
    assert (saves / "sub" / "mine.hfd").is_file()
    saved = load_session(saves / "session.hfd")
    assert len(saved.demonstrations) == 5
    assert list(outside.iterdir()) == [] and app.model.path == saves / "whole.hfd"


def test_a_served_lab_opens_only_from_its_folder(lab, folders, tmp_path):
    saves, outside = folders
    from hfdlab.saves.session import save_session

    async def make_sessions():
        # The same session outside and inside: only the inside one may open.
        app = HfdLabApp(lab=lab, start=start_pose(lab), seed=3, speed=32.0)
        async with app.run_test(size=(120, 40)) as pilot:
            await settle(pilot)
            await pilot.press("t")
            await settle(pilot)
            session, _ = app.model.current_session()
        save_session(outside / "theirs.hfd", session)
        save_session(saves / "ours.hfd", session)

    run(make_sessions())
    teacher = teacher_demonstrations(lab, 5, 3)

    async def scenario():
        app = served(lab, saves)
        async with app.run_test(size=(120, 40)) as pilot:
            await settle(pilot)
            for name in ("../outside/theirs.hfd", str(outside / "theirs.hfd"),
                         "out/theirs.hfd"):  # fmt: skip
                await pilot.press("O")
                await answer(pilot, name)
                await settle(pilot)
                assert "outside the save folder" in notifications(app)[-1], name
                assert app.model.demonstrations == () and app.screen is app.lab_screen
            await pilot.press("O")
            await answer(pilot, "ours.hfd")
            await replaying(pilot)
            assert len(app.model.demonstrations) == len(teacher)

    run(scenario())


def test_a_served_session_from_elsewhere_is_saved_under_its_name_in_the_folder(
    lab, folders
):
    saves, outside = folders
    from hfdlab.saves.session import save_session

    async def scenario():
        source = HfdLabApp(lab=lab, start=start_pose(lab), seed=3, speed=32.0)
        async with source.run_test(size=(120, 40)) as pilot:
            await settle(pilot)
            await pilot.press("t")
            await settle(pilot)
            session, _ = source.model.current_session()
        save_session(outside / "lecture.hfd", session)
        # `hfdlab serve lecture.hfd`: the tab opens it, and saves offer lecture.hfd here.
        app = served(lab, saves, session=load_session(outside / "lecture.hfd"),
                     session_path=outside / "lecture.hfd")  # fmt: skip
        async with app.run_test(size=(120, 40)) as pilot:
            await replaying(pilot)
            await pilot.press("S")
            await pilot.pause()
            assert app.screen.query_one("#dialog-input").value == "lecture.hfd"

    run(scenario())


def test_inside_follows_every_link_and_refuses_what_leads_out(folders):
    saves, outside = folders
    assert inside(saves, "a.hfd") == saves.resolve() / "a.hfd"
    assert inside(saves, saves / "sub" / "b.hfd") == saves.resolve() / "sub" / "b.hfd"
    assert inside(saves, "sub/../c.hfd") == saves.resolve() / "c.hfd"
    for name in _outside_names(saves, outside):
        if name.startswith("~"):
            continue  # a served lab never expands ~: it is a folder named "~" here
        with pytest.raises(OutsideFolder):
            inside(saves, name)
    # A link inside that stays inside is fine: it is where the file really goes.
    (saves / "here").symlink_to(saves / "sub", target_is_directory=True)
    assert inside(saves, "here/d.hfd") == saves.resolve() / "sub" / "d.hfd"


async def _footer_keys(pilot) -> str:
    """The footer's keys, once it has drawn them (it recomposes after the bindings
    change, later on a busy machine)."""
    for _ in range(200):
        footer = pilot.app.screen.query_one(Footer)
        shown = " ".join(f"{key.key_display} {key.description}" for key in footer.children
                         if hasattr(key, "key_display"))  # fmt: skip
        if shown:
            return shown
        await pilot.pause(0.02)
    raise AssertionError("the footer showed no key")


@pytest.mark.parametrize("browser", [True, False], ids=["browser", "terminal"])
def test_the_footer_shows_the_letters_a_browser_leaves_to_the_page(lab, browser, tmp_path):
    async def scenario():
        app = HfdLabApp(lab=lab, start=start_pose(lab), speed=32.0, save_dir=tmp_path,
                        browser=browser)  # fmt: skip
        async with app.run_test(size=(142, 34)) as pilot:
            await settle(pilot)
            shown = await _footer_keys(pilot)
            if browser:
                assert "Q quit" in shown and "S save" in shown and "O open" in shown
                assert "^" not in shown
            else:
                assert "^q quit" in shown and "^s save" in shown
            await pilot.press("T")  # the training screen: r starts, s stops in a browser
            await pilot.pause()
            shown = await _footer_keys(pilot)
            assert ("r start" in shown and "F5" not in shown) if browser else "F5 start" in shown
            await pilot.press("escape", "question_mark")
            await pilot.pause()
            assert isinstance(app.screen, HelpScreen)
            notes = [str(w.render()) for w in app.screen.query("#help-browser")]
            assert notes == ([BROWSER_NOTE] if browser else [])
            assert any(keys == "ctrl+s F2 S" for keys, _ in app.screen.rows)

    run(scenario())


def test_q_quits_only_after_a_yes(lab, tmp_path):
    async def scenario():
        app = served(lab, tmp_path)
        async with app.run_test(size=(120, 40)) as pilot:
            await settle(pilot)
            await pilot.press("Q")
            assert isinstance(app.screen, ConfirmScreen)
            await pilot.press("n")
            await pilot.pause()
            assert app.is_running and app.screen is app.lab_screen
            await pilot.press("Q", "y")
            await pilot.pause()
        return app

    app = run(scenario())
    assert app.return_code == 0


@pytest.mark.parametrize("size, layout, whole", [
    ((142, 34), "medium", True),   # a browser window at its default text size
    ((120, 32), "medium", False),  # the map beside the panel, scrolling one row
    ((120, 40), "wide", True),
    ((113, 38), "compact", True),  # too narrow for the map beside the panel
    ((80, 24), "compact", False),
])  # fmt: skip
def test_the_map_sits_beside_the_panel_whenever_there_is_room(lab, size, layout, whole):
    from hfdlab.tui.widgets.status_panel import StatusPanel

    async def scenario():
        app = HfdLabApp(lab=lab, start=start_pose(lab), speed=32.0)
        async with app.run_test(size=size) as pilot:
            await settle(pilot)
            shown = app.lab_screen.query_one(LabMap)
            panel = app.lab_screen.query_one(StatusPanel)
            classes = {"medium": app.has_class("medium"), "compact": app.has_class("compact")}
            assert classes == {"medium": layout == "medium", "compact": layout == "compact"}
            view = shown.content_region
            assert (view.height >= lab.ny and view.width >= 2 * lab.nx) is whole, view
            beside = panel.region.x >= shown.region.right
            assert beside is (layout != "compact"), (panel.region, shown.region)

    run(scenario())


def test_the_tab_process_hands_the_app_its_save_folder_and_browser_mode(tmp_path,
                                                                         monkeypatch):
    """What `hfdlab serve` passes a tab reaches the app it runs."""
    import hfdlab.tui.app as app_module
    from hfdlab.tui import tab

    captured = {}

    class Probe(HfdLabApp):
        def run(self, *args, **kwargs):
            captured.update(save_dir=self.save_dir, browser=self.browser, cwd=os.getcwd())

    monkeypatch.chdir(tmp_path.parent)  # restored after the test: the tab moves
    monkeypatch.setattr(app_module, "HfdLabApp", Probe)
    code = tab.main([f"--server-pid={os.getppid()}", f"--save-dir={tmp_path}"])
    assert code == 0
    assert captured == {"save_dir": tmp_path.resolve(), "browser": True, "cwd": str(tmp_path)}
