"""`hfdlab lesson` as a process in a terminal (issue 27.1): the mode used in front of a
class autosaves as the lab does, so a lost SSH connection (SIGHUP) keeps the teacher's
demonstrations and the next start offers them. Every wait is bounded."""

from __future__ import annotations

import os
import signal

import pytest

from hfdlab.core.demo_sets import default_set
from hfdlab.core.params import Params
from hfdlab.saves.session import load_session

from .terminal import Terminal
from .test_classroom_process import HFDLAB, QUIT_WAIT, lab_ready, restored_at_next_start
from .test_replay import same_demonstrations

pytestmark = pytest.mark.process


def test_a_hang_up_in_lesson_mode_keeps_the_demonstrations_for_the_next_start(tmp_path, lab):
    folder = tmp_path / "autosave"
    env = dict(os.environ, TERM="xterm-256color", HFDLAB_AUTOSAVE=str(folder))
    env.pop("NO_COLOR", None)
    term = Terminal([str(HFDLAB), "lesson"], env, size=(120, 40), cwd=tmp_path)
    try:
        lab_ready(term)
        term.send(b"t")
        assert term.read_until(b"5 demonstrations of", 60), "the teacher key did nothing"
        term.kill_with(signal.SIGHUP)  # the SSH connection is gone, before the autosave's delay
        assert term.wait(QUIT_WAIT) == 128 + signal.SIGHUP
    finally:
        term.kill()
    kept = list(folder.glob("autosave-*.hfd"))
    assert len(kept) == 1, "lesson mode left no autosave"
    teacher = default_set(lab, Params(), 0).demonstrations  # the lesson's seed is 0
    assert same_demonstrations(load_session(kept[0]).demonstrations, teacher)

    assert same_demonstrations(restored_at_next_start(lab, folder), teacher)


def test_a_served_tab_closed_with_unsaved_work_keeps_it_in_its_save_folder(tmp_path, lab):
    """A page closed (the server ends its tab with SIGTERM) or a lost connection keeps a
    served tab's demonstrations in the save folder, as the terminal's lab keeps them."""
    import sys

    save_dir = tmp_path / "saves"
    save_dir.mkdir()
    env = dict(os.environ, TERM="xterm-256color")
    env.pop("NO_COLOR", None)
    env.pop("HFDLAB_AUTOSAVE", None)
    term = Terminal([sys.executable, "-m", "hfdlab.tui.tab", f"--server-pid={os.getpid()}",
                     f"--save-dir={save_dir}"], env, size=(120, 40), cwd=tmp_path)
    try:
        lab_ready(term)
        term.send(b"t")
        assert term.read_until(b"5 demonstrations of", 60), "the teacher key did nothing"
        term.kill_with(signal.SIGTERM)  # what the server sends when the page goes
        assert term.wait(QUIT_WAIT) is not None
    finally:
        term.kill()
    kept = list((save_dir / ".autosave").glob("autosave-*.hfd"))
    assert len(kept) == 1, "the served tab left no autosave in its save folder"
    teacher = default_set(lab, Params(), 0).demonstrations
    assert same_demonstrations(load_session(kept[0]).demonstrations, teacher)
