"""Where the app saves and opens sessions (saves/folder.py): the file a dialog's answer
names, what the dialogs offer, how a file is named to the user, and a served lab's save
folder that nothing leaves, each refusal one line naming the path."""

import asyncio
from pathlib import Path

import pytest

from hfdlab.saves.folder import (
    AUTOSAVE_FOLDER,
    DEFAULT_SESSION,
    OutsideFolder,
    PathRefused,
    SaveFolder,
)
from hfdlab.tui.app import HfdLabApp

from .test_app import settle, start_pose
from .test_replay import answer, notifications

NO_USER = "~no-such-user-of-hfdlab"


@pytest.fixture
def folders(tmp_path, monkeypatch):
    """The save folder (with a subfolder, a link out, a dangling link out and a loop of
    links), a folder beside it, and a home folder there too."""
    saves, outside = tmp_path / "saves", tmp_path / "outside"
    (saves / "sub").mkdir(parents=True)
    outside.mkdir()
    (saves / "out").symlink_to(outside, target_is_directory=True)
    (saves / "escape.hfd").symlink_to(outside / "escape.hfd")
    (saves / "loop-a").symlink_to(saves / "loop-b")
    (saves / "loop-b").symlink_to(saves / "loop-a")
    monkeypatch.setenv("HOME", str(outside))
    monkeypatch.chdir(outside)  # the process's folder counts for nothing in a save folder
    return saves, outside


def refusal(folder: SaveFolder, answer: str, *, saving: bool) -> str:
    """The line `folder` refuses `answer` with (it fails if `answer` is taken)."""
    with pytest.raises(PathRefused) as caught:
        folder.file(answer, saving=saving)
    line = str(caught.value)
    assert line.startswith((answer, repr(answer))), (answer, line)
    return line


def test_the_terminal_lab_takes_any_path_and_names_a_save_hfd(folders):
    saves, outside = folders
    anywhere = SaveFolder.of(None)
    assert anywhere.root is None and anywhere.autosaves is None
    assert anywhere.file("lecture", saving=True).name == "lecture.hfd"
    assert anywhere.file("lecture", saving=False).name == "lecture"  # opened as named
    assert anywhere.file("notes.txt", saving=True).name == "notes.txt"
    assert anywhere.file("../elsewhere.hfd", saving=True) == Path("../elsewhere.hfd")
    assert anywhere.file("~/mine.hfd", saving=True) == outside / "mine.hfd"
    assert anywhere.file(str(saves / "out" / "a.hfd"), saving=True) == saves / "out" / "a.hfd"


@pytest.mark.parametrize("served", [False, True], ids=["terminal", "served"])
def test_a_name_that_is_no_file_is_one_line_naming_it(folders, served):
    saves, _ = folders
    folder = SaveFolder.of(saves if served else None)
    for name in ("", ".", "..", "sub/..", "./.."):
        for saving in (True, False):
            assert "is a folder, not a file" in refusal(folder, name, saving=saving), name
    for name in ("sub/", "new/"):
        assert "names a folder, not a file" in refusal(folder, name, saving=True)
    for name in ("nul\x00.hfd", "~nul\x00"):
        for saving in (True, False):
            assert "not a usable file name" in refusal(folder, name, saving=saving)
    for saving in (True, False):
        line = refusal(folder, f"{NO_USER}/a.hfd", saving=saving)
        assert "home folder of no user" in line
    for exc in (PathRefused("x"), OutsideFolder("x")):
        assert isinstance(exc, ValueError)


def test_a_served_lab_reads_every_path_inside_its_folder(folders):
    saves, _ = folders
    folder = SaveFolder.of(saves)
    real = saves.resolve()
    assert folder.root == real and folder.autosaves == real / AUTOSAVE_FOLDER
    assert folder.file("a", saving=True) == real / "a.hfd"
    assert folder.file("sub/b.hfd", saving=False) == real / "sub" / "b.hfd"
    assert folder.file("sub/../c", saving=True) == real / "c.hfd"
    assert folder.file(str(saves / "d.hfd"), saving=True) == real / "d.hfd"
    # The tab works in its save folder, but a relative path is the folder's, not the cwd's.
    assert folder.file("e.hfd", saving=False) == real / "e.hfd"
    # A link that stays inside is fine: the file is where it really goes.
    (saves / "here").symlink_to(saves / "sub", target_is_directory=True)
    assert folder.file("here/f.hfd", saving=True) == real / "sub" / "f.hfd"
    # Hostile but harmless names are names: escapes, spaces, a leading dash.
    for name in ("\x1b[31mred.hfd", " spaced .hfd", "-rf.hfd", "ü.hfd"):
        assert folder.file(name, saving=True) == real / name


def test_a_served_lab_refuses_every_path_that_leads_out_in_one_line(folders):
    saves, outside = folders
    folder = SaveFolder.of(saves)
    for name in ("../outside/a.hfd", str(outside / "b.hfd"), "out/c.hfd", "escape.hfd",
                 "sub/../../outside/d.hfd", "~/e.hfd", "/etc/passwd", "../saves",
                 str(saves)):  # fmt: skip
        for saving in (True, False):
            with pytest.raises(OutsideFolder) as caught:
                folder.file(name, saving=saving)
            line = str(caught.value)
            assert "outside the save folder" in line and "\n" not in line, (name, line)
    # A loop of links inside is inside: opening it fails later, as one line, in the worker.
    assert folder.file("loop-a", saving=False).is_relative_to(folder.root)
    assert list(outside.iterdir()) == []


def test_the_dialogs_offer_the_last_file_within_the_folder(folders):
    saves, outside = folders
    real = saves.resolve()
    anywhere, served = SaveFolder.of(None), SaveFolder.of(saves)
    assert anywhere.default(None) == served.default(None) == DEFAULT_SESSION == "session.hfd"
    assert anywhere.default(outside / "lecture.hfd") == str(outside / "lecture.hfd")
    assert served.default(real / "sub" / "mine.hfd") == "sub/mine.hfd"
    # A session the server was started with may lie elsewhere: its name, in the folder.
    assert served.default(outside / "lecture.hfd") == "lecture.hfd"
    assert served.default(saves / "out" / "theirs.hfd") == "theirs.hfd"
    assert served.shown(real / "sub" / "mine.hfd") == "sub/mine.hfd"
    assert served.shown(outside / "x.hfd") == str(outside / "x.hfd")
    assert anywhere.shown(real / "sub" / "mine.hfd") == str(real / "sub" / "mine.hfd")


def test_a_home_of_no_user_is_one_line_and_the_app_runs_on(lab, tmp_path, monkeypatch):
    """ctrl+s (and ctrl+o) to ~nobody/...: pathlib cannot expand it; the app said nothing
    and ended with a traceback before saves/folder.py caught it."""
    monkeypatch.chdir(tmp_path)

    async def scenario():
        app = HfdLabApp(lab=lab, start=start_pose(lab), seed=3, speed=32.0)
        async with app.run_test(size=(120, 40)) as pilot:
            await settle(pilot)
            for key in ("ctrl+s", "ctrl+o"):
                await pilot.press(key)
                await answer(pilot, f"{NO_USER}/a.hfd")
                await settle(pilot)
                assert app.is_running and app.screen is app.lab_screen
                assert "home folder of no user" in notifications(app)[-1]
        return app

    app = asyncio.run(scenario())
    assert app.return_code in (0, None) and list(tmp_path.iterdir()) == []
