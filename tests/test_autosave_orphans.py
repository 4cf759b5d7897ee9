"""The autosaves a next start finds (issue 27.2): every readable one is offered, newest
first; one that cannot be read (damaged, cut short) is named with why and left where it
is, and never hides an older readable one."""

from __future__ import annotations

import asyncio
import os

from hfdlab.core.demonstrations import teacher_demonstrations
from hfdlab.core.experiment import Experiment
from hfdlab.saves.session import Session, save_session
from hfdlab.tui.app import HfdLabApp
from hfdlab.tui.screens.dialogs import RestoreScreen

from .test_app import settle
from .test_classroom import drawn, logged
from .test_replay import same_demonstrations


def orphan(folder, n: int, modified: float):
    """The path of an autosave left by app `n`, last written at `modified`."""
    path = folder / f"autosave-20260101-00000{n}-{1000 + n}.hfd"
    return path, lambda: os.utime(path, (modified, modified))


def saved(lab, folder, n, modified, count, seed):
    path, touch = orphan(folder, n, modified)
    demos = teacher_demonstrations(lab, count, seed)
    save_session(path, Session(lab, Experiment(), demos))
    touch()
    return path, demos


async def offered(pilot, app, path) -> None:
    await drawn(pilot, lambda: isinstance(app.screen, RestoreScreen)
                and str(path) in app.screen.question, f"the offer of {path.name}", 3000)


def test_an_unreadable_newest_autosave_does_not_hide_an_older_readable_one(lab, tmp_path):
    folder = tmp_path / "autosave"
    folder.mkdir()
    old, demos = saved(lab, folder, 1, 1_000_000.0, 2, 7)
    cut, touch = orphan(folder, 2, 2_000_000.0)
    cut.write_bytes(old.read_bytes()[:300])  # a session cut short
    touch()
    junk, touch = orphan(folder, 3, 3_000_000.0)
    junk.write_bytes(b"not a session at all\n" * 10)  # the newest, damaged
    touch()

    async def start():
        app = HfdLabApp(lab=lab, autosave=folder)
        async with app.run_test(size=(120, 40)) as pilot:
            await offered(pilot, app, old)
            for bad in (junk, cut):
                assert logged(f"the autosave {bad} cannot be read (", app), bad.name
            await pilot.press("r")
            await settle(pilot)
            return app, [r.demonstration for r in app.model.demonstrations]

    app, restored = asyncio.run(start())
    assert same_demonstrations(restored, demos)
    app.end_autosave()
    assert junk.exists() and cut.exists(), "an unreadable autosave was deleted"


def test_every_readable_autosave_is_offered_newest_first(lab, tmp_path):
    folder = tmp_path / "autosave"
    folder.mkdir()
    older, older_demos = saved(lab, folder, 1, 1_000_000.0, 3, 5)
    newer, _ = saved(lab, folder, 2, 2_000_000.0, 2, 7)

    async def start():
        app = HfdLabApp(lab=lab, autosave=folder)
        async with app.run_test(size=(120, 40)) as pilot:
            await offered(pilot, app, newer)
            await pilot.press("escape")  # later: keep it, and see the next
            await offered(pilot, app, older)
            await pilot.press("r")
            await settle(pilot)
            return app, [r.demonstration for r in app.model.demonstrations]

    app, restored = asyncio.run(start())
    assert same_demonstrations(restored, older_demos)
    app.end_autosave()
    assert newer.exists(), "the autosave put off for later was not kept"
