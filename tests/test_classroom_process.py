"""`hfdlab` as a process in a terminal (issue 10): ctrl+q ends it, with exit status 0,
while a training runs and behind a flood of keys; a hang-up (SIGHUP, a lost SSH
connection) or SIGTERM writes the autosave, and the next start restores it. The app
runs in a pseudo-terminal of its own; every wait is bounded. How long ctrl+q takes
is measured by benchmarks/quit.py."""

from __future__ import annotations

import asyncio
import os
import random
import signal
import sys
from pathlib import Path

import pytest

from hfdlab.core.demo_sets import default_set
from hfdlab.core.params import Params
from hfdlab.saves.session import load_session
from hfdlab.tui.app import HfdLabApp
from hfdlab.tui.screens.dialogs import RestoreScreen

from .terminal import Terminal
from .test_app import settle
from .test_replay import same_demonstrations

pytestmark = pytest.mark.process

HFDLAB = Path(sys.executable).with_name("hfdlab")
READY = 600.0  # seconds for the lab to be ready: a fresh machine compiles numba first
QUIT_WAIT = 10.0  # seconds ctrl+q may take here (the benchmark measures it)
CTRL_Q = b"\x11"


@pytest.fixture
def terminal(tmp_path):
    """`hfdlab` in a 120 × 40 pseudo-terminal, autosaving to tmp_path/autosave."""
    env = dict(os.environ, TERM="xterm-256color", HFDLAB_AUTOSAVE=str(tmp_path / "autosave"))
    env.pop("NO_COLOR", None)
    term = Terminal([str(HFDLAB)], env, size=(120, 40), cwd=tmp_path)
    yield term
    term.kill()


def lab_ready(term: Terminal) -> None:
    assert term.read_until(b"lab ready", READY), "the lab never said it was ready"


def training(term: Terminal) -> None:
    """Open the training screen and start a run far too long to end by itself."""
    term.send(b"T")
    assert term.read_until(b"Training settings", 60), term.shown()
    term.send(b"r")  # F5's letter
    assert term.read_until(b"F6 stops", 60), "the training never started:\n" + term.shown()


def test_ctrl_q_ends_the_app_with_status_0_while_training_runs(terminal):
    lab_ready(terminal)
    training(terminal)
    terminal.send(CTRL_Q)
    assert terminal.wait(QUIT_WAIT) == 0


def test_ctrl_q_ends_the_app_behind_a_flood_of_keys(terminal):
    lab_ready(terminal)
    terminal.send(b"t")
    assert terminal.read_until(b"5 demonstrations of", 60)
    flood = random.Random(5).choices(b"123456o,.sp-+", k=2000)
    for n in range(0, len(flood), 100):  # as key repeat delivers them: in bursts
        terminal.send(bytes(flood[n:n + 100]))
    terminal.send(CTRL_Q)
    assert terminal.wait(QUIT_WAIT) == 0


@pytest.mark.parametrize("signum", [signal.SIGHUP, signal.SIGTERM], ids=["SIGHUP", "SIGTERM"])
def test_a_hang_up_keeps_the_demonstrations_and_the_next_start_restores_them(
    terminal, tmp_path, lab, signum
):
    lab_ready(terminal)
    terminal.send(b"t")
    assert terminal.read_until(b"5 demonstrations of", 60)
    terminal.kill_with(signum)  # at once: before the autosave's own delay is up
    assert terminal.wait(QUIT_WAIT) == 128 + signum
    folder = tmp_path / "autosave"
    (kept,) = folder.glob("autosave-*.hfd")
    teacher = default_set(lab, Params(), 0).demonstrations  # the app's seed is 0
    assert same_demonstrations(load_session(kept).demonstrations, teacher)
    assert not list(folder.glob("*.partial*")), "a half-written autosave was left"

    assert same_demonstrations(restored_at_next_start(lab, folder), teacher)


def restored_at_next_start(lab, folder) -> list:
    """The demonstrations the next start of the lab has once it offered the autosave
    in `folder` and `r` restored it."""

    async def next_start():
        app = HfdLabApp(lab=lab, autosave=folder)
        async with app.run_test(size=(120, 40)) as pilot:
            for _ in range(3000):
                await pilot.pause(0.01)
                if isinstance(app.screen, RestoreScreen):
                    break
            assert isinstance(app.screen, RestoreScreen), "no offer to restore"
            await pilot.press("r")
            await settle(pilot)
            return [r.demonstration for r in app.model.demonstrations], app

    demos, app = asyncio.run(next_start())
    app.end_autosave()
    return demos
