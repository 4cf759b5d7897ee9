"""Writing results and sessions (issue 10, items 13-16): only regular files are
replaced, every output is checked before any training, a kill during a save leaves
no temporary file, and whatever can be saved loads back (one set of limits)."""

from __future__ import annotations

import os
import signal
import stat
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from hfdlab.core import limits
from hfdlab.core.demonstrations import Demonstration
from hfdlab.core.experiment import Experiment, run_experiment
from hfdlab.core.params import Params
from hfdlab.core.results import TargetError, atomic_write, check_target, same_target
from hfdlab.saves import container
from hfdlab.saves.rerun import rerun
from hfdlab.saves.session import (
    Session,
    UnsavableSession,
    load_session,
    save_session,
    session_problem,
)
from hfdlab.sim.lab import Lab
from hfdlab.sim.maps import MAX_KIND_CHARS, MAX_MAP_BYTES, MAX_NAME_CHARS, Map, Rect
from hfdlab.tui.cli import main

from .conftest import make_lab
from .hostile import one_line, snapshot

# -- item 13: nothing but a regular file is ever replaced --------------------------


@pytest.fixture
def targets(tmp_path):
    """A folder of things that are not a regular file to write, and one that is."""
    (tmp_path / "folder").mkdir()
    os.mkfifo(tmp_path / "fifo")
    (tmp_path / "real.csv").write_text("keep me\n")
    (tmp_path / "link.csv").symlink_to(tmp_path / "real.csv")
    (tmp_path / "dangling.csv").symlink_to(tmp_path / "nowhere.csv")
    (tmp_path / "to-null").symlink_to("/dev/null")
    (tmp_path / "file").write_text("a file, not a folder\n")
    return tmp_path


@pytest.mark.parametrize("name, words", [
    ("folder", "is a directory, not a file"),
    ("fifo", "is a FIFO (named pipe), not a file"),
    ("link.csv", "is a symbolic link"),
    ("dangling.csv", "is a symbolic link"),
    ("to-null", "is a symbolic link"),
    ("folder/", "names a folder"),
    ("missing/r.csv", "no such folder"),
    ("file/r.csv", "a part of the path is not a folder"),
    ("x" * 256 + ".csv", "file name too long (260 bytes, at most 255)"),
    ("/dev/full", "is a character device, not a file"),
    ("/dev/stdout", "is a symbolic link"),
    ("/proc/r.csv", "cannot write in /proc"),
    ("/sys/r.csv", "cannot write in /sys"),
    ("", "no file name given"),
])  # fmt: skip
def test_a_target_that_is_not_a_regular_file_is_refused_untouched(targets, name, words):
    path = name if name.startswith("/") or not name else f"{targets}/{name}"
    before = snapshot(targets)
    with pytest.raises(TargetError) as info:
        check_target(path)
    assert words in str(info.value) and "\n" not in str(info.value)
    with pytest.raises(OSError):  # a TargetError, or the system's own refusal
        atomic_write(path, lambda f: f.write(b"overwritten"))
    assert snapshot(targets) == before
    assert stat.S_ISCHR(os.stat("/dev/full").st_mode)


def test_a_regular_file_or_a_new_one_is_written_whole(tmp_path):
    for name in ("new.csv", "é" * 100 + ".csv", "y" * 255):  # 255 bytes: the longest name
        target = check_target(tmp_path / name)
        atomic_write(target, lambda f: f.write(b"one\n"))
        atomic_write(target, lambda f: f.write(b"two\n"))
        assert target.read_bytes() == b"two\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(
        ["new.csv", "é" * 100 + ".csv", "y" * 255])  # no temporary file left


def test_the_same_file_by_other_spellings(tmp_path):
    (tmp_path / "real").mkdir()
    (tmp_path / "alias").symlink_to(tmp_path / "real")
    a = tmp_path / "real" / "r.csv"
    for b in (tmp_path / "real" / ".." / "real" / "r.csv", tmp_path / "alias" / "r.csv"):
        assert same_target(a, b)
    assert not same_target(a, tmp_path / "real" / "s.csv")


# -- item 14: every output of `hfdlab train` is checked before it trains -------------


def train(capsys, *argv):
    code = main(["train", "--episodes", "2", "--sessions", "1", "--quiet", "--no-plots",
                 "--max-steps", "2000", *argv])  # fmt: skip
    out, err = capsys.readouterr()
    return code, out, err


@pytest.mark.parametrize("argv, words", [
    (["--save", "/dev/full"], "--save /dev/full: is a character device"),
    (["--csv", "/dev/stdout"], "--csv /dev/stdout: is a symbolic link"),
    (["--csv", "{t}/link.csv"], "is a symbolic link"),
    (["--csv", "{t}/folder"], "is a directory"),
    (["--csv", "{t}/fifo"], "is a FIFO"),
    (["--csv", "/proc/r.csv"], "cannot write in /proc"),
    (["--csv", "/sys/r.csv"], "cannot write in /sys"),
    (["--csv", "{t}/missing/r.csv"], "no such folder"),
    (["--csv", ""], "--csv no file name given"),
    (["--save", "{t}/" + "s" * 300], "file name too long"),
    (["--csv", "{t}/x", "--save", "{t}/x"], "name the same file"),
    (["--csv", "{t}/x", "--save", "{t}/folder/../x"], "name the same file"),
    (["--csv", "{t}/real.csv", "--save", "{t}/link.csv"], "is a symbolic link"),
])  # fmt: skip
def test_train_refuses_a_bad_output_before_it_trains(targets, capsys, argv, words):
    argv = [a.replace("{t}", str(targets)) for a in argv]
    before = snapshot(targets)
    code, out, err = train(capsys, *argv)
    assert code == 2 and words in one_line(err)
    assert not out  # nothing trained, nothing printed
    assert snapshot(targets) == before


def test_train_refuses_one_file_twice_through_a_linked_folder(tmp_path, capsys):
    (tmp_path / "real").mkdir()
    (tmp_path / "alias").symlink_to(tmp_path / "real")
    code, _, err = train(capsys, "--csv", str(tmp_path / "real" / "r"),
                         "--save", str(tmp_path / "alias" / "r"))  # fmt: skip
    assert code == 2 and "name the same file" in one_line(err)
    assert not any((tmp_path / "real").iterdir())


# -- item 16: a save killed half-way leaves the old file and nothing else -------------


KILLED = textwrap.dedent("""
    import sys, time
    from pathlib import Path
    from hfdlab.core import results
    from hfdlab.tui.cli import Interrupts
    if sys.argv[2] == "named":  # the fallback: a named temporary file beside the target
        results._TMPFILE = 0

    def write(f):
        f.write(b"half" * 2**18)
        f.flush()
        print("writing", flush=True)
        time.sleep(60)

    with Interrupts():
        results.atomic_write(Path(sys.argv[1]), write)
""")


@pytest.mark.parametrize("signum, temp", [
    (signal.SIGTERM, "unnamed"), (signal.SIGKILL, "unnamed"), (signal.SIGINT, "unnamed"),
    (signal.SIGTERM, "named"), (signal.SIGINT, "named"),
])  # fmt: skip
def test_a_save_killed_half_way_leaves_the_old_file_and_no_temporary_one(tmp_path, signum,
                                                                         temp):  # fmt: skip
    target = tmp_path / "session.hfd"
    target.write_bytes(b"the good old file")
    child = subprocess.Popen([sys.executable, "-c", KILLED, str(target), temp],
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert child.stdout.readline() == "writing\n"
        child.send_signal(signum)
        child.wait(timeout=30)
    finally:
        child.kill()
    assert child.returncode != 0
    assert target.read_bytes() == b"the good old file"
    assert [p.name for p in tmp_path.iterdir()] == ["session.hfd"]


# -- item 15: one set of limits; what can be saved loads back ---------------------------


def test_a_run_is_checked_against_what_a_session_file_may_hold():
    largest = Experiment(sessions=limits.MAX_SESSIONS, episodes=1_000, demos=1_000)
    size = 3 * largest.sessions * largest.episodes * 5 * 8
    assert size > limits.MAX_RECORD_BYTES
    with pytest.raises(ValueError, match="MiB of records"):
        largest.check()
    fits = Experiment(sessions=1_000, episodes=limits.MAX_RECORD_BYTES // (3 * 1_000 * 40))
    fits.check()
    # Its records, with the largest header numpy writes, fit a member of a session file.
    assert 3 * fits.sessions * fits.episodes * 40 + 128 <= container.MAX_MEMBER_BYTES
    with pytest.raises(ValueError, match="demos = 1001"):
        Experiment(demos=limits.MAX_DEMONSTRATIONS + 1).check()
    with pytest.raises(ValueError, match="seed"):
        Experiment(seed=2**63).check()
    # Every member a largest run writes has a place among the members a file may hold.
    assert (3 * limits.MAX_DEMONSTRATIONS + 3 * limits.MAX_SESSIONS + 5
            <= container.MAX_MEMBERS)  # fmt: skip


def _walk(room, n: int) -> Demonstration:
    """A demonstration of `n` turns in place (consistent: one heading bin each)."""
    x, y = room.centre(2, 2)
    k = np.arange(n + 1) % 16
    poses = np.column_stack([np.full(n + 1, x), np.full(n + 1, y), k]).astype(np.float64)
    states = np.array([room.state(2, 2, int(v)) for v in k[:-1]], dtype=np.int64)
    return Demonstration(states, np.full(n, 2, dtype=np.int64), poses, "keyboard")


def test_more_demonstrations_than_a_file_holds_are_refused_before_writing(tmp_path, lab):
    exp = Experiment(demos=0)
    target = tmp_path / "many.hfd"
    too_many = Session(lab, exp, [_walk(lab, 1)] * (limits.MAX_DEMONSTRATIONS + 1))
    assert "1,001 demonstrations" in session_problem(too_many)
    with pytest.raises(UnsavableSession) as info:
        save_session(target, too_many)
    assert str(info.value).startswith(str(target)) and "1,001 demonstrations" in str(info.value)
    assert isinstance(info.value, OSError)  # a failed save, as the app catches it
    assert not target.exists() and not list(tmp_path.iterdir())
    most = Session(lab, exp, [_walk(lab, 1)] * limits.MAX_DEMONSTRATIONS)
    save_session(target, most)
    assert len(load_session(target).demonstrations) == limits.MAX_DEMONSTRATIONS


def test_a_map_saves_if_its_text_loads_back_and_is_refused_before_writing_if_not(tmp_path):
    # Many obstacles with the longest kind (control characters, which the TOML and the
    # JSON escape) and the longest name: written as TOML, past what a map may be.
    kinds = "\x1b\x07" * (MAX_KIND_CHARS // 2)
    many = tuple(Rect(0.5, 0.75, 3.0, 3.25, kinds) for _ in range(3_000))
    goal = Rect(4.0, 5.0, 0.0, 1.0)
    crowded = Lab.from_map(Map("\x1b" * MAX_NAME_CHARS, 5.0, 4.0, 0.25, goal, many))
    assert len(crowded.map.to_toml()) > MAX_MAP_BYTES
    target = tmp_path / "crowded.hfd"
    with pytest.raises(UnsavableSession, match="its map, written as TOML, is longer than"):
        save_session(target, Session(crowded, Experiment(demos=0), [_walk(crowded, 3)]))
    assert not list(tmp_path.iterdir())
    fewer = Map("\x1b" * MAX_NAME_CHARS, 5.0, 4.0, 0.25, goal, many[:1_500])
    room = make_lab(fewer.to_toml())
    save_session(target, Session(room, Experiment(demos=0), [_walk(room, 3)]))
    assert load_session(target).lab.map.to_toml() == fewer.to_toml()


def test_long_first_episodes_keep_a_bounded_share_of_their_poses(tmp_path, lab, monkeypatch):
    monkeypatch.setattr(limits, "MAX_PATH_POSES", 240)
    exp = Experiment(episodes=3, sessions=2, demos=2, seed=3, params=Params(max_steps=20_000))
    share = limits.first_path_poses(3, 2, 20_000)
    assert share == 40
    results = run_experiment(lab, exp)
    steps = results.field("steps")[:, :, 0]
    assert any(steps[a, s] + 1 > share for a, s in results.paths)
    for (a, s), path in results.paths.items():
        assert len(path) == min(steps[a, s] + 1, share)
    target = tmp_path / "capped.hfd"
    save_session(target, Session.from_results(lab, results))
    loaded = load_session(target)
    assert rerun(loaded).identical


def test_a_growing_path_buffer_gives_the_same_run_bit_for_bit(lab, monkeypatch):
    from hfdlab.core import experiment

    exp = Experiment(episodes=4, sessions=2, demos=2, seed=8, params=Params(max_steps=20_000))
    roomy = run_experiment(lab, exp)
    monkeypatch.setattr(experiment, "FIRST_PATH_ROWS", 8)  # every first episode outgrows it
    tight = run_experiment(lab, exp)
    assert all(len(p) > 8 for p in roomy.paths.values())
    assert np.array_equal(roomy.records, tight.records)
    assert roomy.paths.keys() == tight.paths.keys()
    assert all(np.array_equal(roomy.paths[k], tight.paths[k]) for k in roomy.paths)
