"""The command line against a hostile class (issue 10): markup and escape sequences in
what it prints, every numeric flag out of range, Ctrl-C and SIGTERM in the middle of
a training, and a long episode limit under a memory limit."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from hfdlab.core.limits import MAX_SEED
from hfdlab.tui.cli import main
from hfdlab.tui.safe_text import printable, safe_text

from .conftest import ROOM
from .hostile import GIB, MEMORY_LIMIT, _limit, hfdlab, one_line

CONTROL = re.compile("[\x00-\x09\x0b-\x1f\x7f-\x9f]")


def cli(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


# -- item 2: user text is never markup ------------------------------------------------


def test_text_from_a_file_or_a_user_is_made_safe_to_print():
    assert printable("a\x1b[2J\x1b]0;t\x07b") == "a\\x1b[2J\\x1b]0;t\\x07b"
    assert printable("\x9b\u202eevil\udcff") == "\\x9b\\u202eevil\\udcff"
    assert printable("one\ntwo") == "one\\x0atwo"
    assert printable("one\ntwo\x1b", lines=True) == "one\ntwo\\x1b"
    text = safe_text("[bold red]odd/[/]x")
    assert text.plain == "[bold red]odd/[/]x" and not text.spans


@pytest.mark.parametrize("argv, words", [
    (["info", "{t}/x[/]/a.hfd"], "{t}/x[/]/a.hfd: no such file"),
    (["replay", "{t}/[bold]a.hfd"], "{t}/[bold]a.hfd: no such file"),
    (["lab", "--map", "{t}/odd/[bold red]bad.toml"], "{t}/odd/[bold red]bad.toml: not valid TOML"),
    (["train", "--algorithms", "q,[/]"], "unknown algorithm '[/]'"),
    (["train", "--episodes", "[bold]"], "invalid int value: '[bold]'"),
    (["train", "--csv", "{t}/[/]x/r.csv"], "{t}/[/]x/r.csv: no such folder {t}/[/]x"),
    (["lab", "--map", "{t}/nogoal.toml"], "missing [goal] table"),
    (["lab", "--map", "{t}/obstacle.toml"], "must be an array of tables ([[obstacle]])"),
    (["lab", "--map", "{t}/span.toml"], "[goal]: x must be [low, high] in metres, not [4.0]"),
])  # fmt: skip
def test_markup_in_paths_flags_and_map_errors_is_printed_as_it_is(tmp_path, capsys, argv, words):
    (tmp_path / "odd").mkdir()
    (tmp_path / "odd" / "[bold red]bad.toml").write_text("width = [")
    (tmp_path / "nogoal.toml").write_text(ROOM.split("[goal]")[0])
    (tmp_path / "obstacle.toml").write_text(ROOM.replace("[goal]", "obstacle = 3\n[goal]"))
    (tmp_path / "span.toml").write_text(ROOM.replace("x = [4.0, 5.0]", "x = [4.0]"))
    argv = [a.replace("{t}", str(tmp_path)) for a in argv]
    code, out, err = cli(capsys, *argv)
    assert code == 2 and not out
    assert words.replace("{t}", str(tmp_path)) in one_line(err)


# -- item 10: escape sequences in what the command line prints -------------------------


def test_escape_sequences_in_a_path_are_shown_escaped(tmp_path, capsys):
    evil = tmp_path / "\x1b]0;pwned\x07\x1b[2J.toml"
    code, _, err = cli(capsys, "lab", "--map", str(evil))
    assert code == 2 and not CONTROL.search(err)
    assert "\\x1b]0;pwned\\x07\\x1b[2J.toml: no such map file" in one_line(err)
    code, _, err = cli(capsys, "train", "--algorithms", "q,\x1b[2J")
    assert code == 2 and "unknown algorithm '\\x1b[2J'" in one_line(err)


# -- items 12 and 16: every numeric flag of every command is checked -------------------


@pytest.mark.parametrize("argv, words", [
    (["--seed", "-1"], "--seed: -1 is not between 0 and 2**63 - 1"),
    (["--seed", str(2**64)], f"--seed: {2**64} is not between 0 and 2**63 - 1"),
    (["--seed", "1" * 5000], "--seed: 1111111111111111111111111111111111111... is not between"),
    (["study", "--seed", "-1"], "--seed: -1 is not between"),
    (["study", "--seed", str(MAX_SEED + 1)], "is not between 0 and 2**63 - 1"),
    (["study", "--max-demos", "0"], "--max-demos: 0 is not between 2 and 100"),
    (["study", "--teacher-seeds", "1001"], "--teacher-seeds: 1001 is not between 2 and 1,000"),
    (["study", "--sessions", "-5"], "--sessions: -5 is not between 1 and 1,000"),
    (["study", "--episodes", "10001"], "--episodes: 10001 is not between 1 and 10,000"),
    (["study", "--episodes", "1e3"], "'1e3' is not a whole number"),
    (["verify", "--samples", "100000000"], "--samples: 100000000 is not between 1 and 10,000,000"),
    (["verify", "--samples", "0"], "--samples: 0 is not between 1"),
    (["verify", "--seed", "-1"], "--seed: -1 is not between 0"),
    (["train", "--seed", "-1"], "seed = -1 must be between 0 and 2**63 - 1"),
    (["train", "--seed", str(2**63)], "must be between 0 and 2**63 - 1"),
    (["train", "--episodes", "0"], "episodes = 0 must be between 1 and 1,000,000"),
    (["train", "--sessions", "10001"], "sessions = 10001 must be between 1 and 10,000"),
    (["train", "--demos", "-1"], "demos = -1 must be between 0 and 1,000"),
    (["train", "--demos", "1001"], "demos = 1001 must be between 0 and 1,000"),
    (["train", "--max-steps", "0"], "max_steps = 0 must be between 1 and 100,000,000"),
    (["train", "--max-steps", "100000001"], "max_steps = 100000001 must be between"),
    (["train", "--radius", "-1"], "radius = -1 must be between 0 and 100"),
    (["train", "--tau", "nan"], "tau = nan is outside [0, 1]"),
    (["train", "--alpha", "0"], "alpha = 0.0 is outside (0, 1]"),
    (["train", "--gamma", "1"], "gamma = 1.0 is outside [0, 1)"),
    (["train", "--epsilon", "-0.1"], "epsilon = -0.1 is outside [0, 1]"),
    (["train", "--eta", "inf"], "eta = inf must be a finite number"),
    (["train", "--xi", "-1"], "xi = -1.0 must be a finite number ≥ 0"),
    (["train", "--sessions", "10000", "--episodes", "10000"], "MiB of records, at most 256"),
])  # fmt: skip
def test_every_numeric_flag_out_of_range_is_one_line_and_exit_2(capsys, argv, words):
    code, out, err = cli(capsys, *argv)
    assert code == 2 and not out
    assert words in one_line(err)


def test_version_and_help(capsys):
    code, out, _ = cli(capsys, "--version")
    assert code == 0 and re.fullmatch(r"hfdlab \S+\n", out)
    code, out, _ = cli(capsys, "--help")
    assert code == 0 and "--version" in out and "Thin" not in out


# -- item 12: a long episode limit under a memory limit ---------------------------------


def test_a_huge_max_steps_runs_in_bounded_memory(tmp_path):
    # An episode limit of 100,000,000 actions once took a (max_steps + 1) × 3 path
    # buffer per job up front: 2.4 GB each. Now the buffer grows with the episode.
    done = hfdlab("train", "--max-steps", "100000000", "--episodes", "2", "--sessions", "1",
                  "--quiet", "--no-plots", "--csv", str(tmp_path / "r.csv"),
                  memory=MEMORY_LIMIT, timeout=300)  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert len((tmp_path / "r.csv").read_text().splitlines()) == 1 + 3 * 2


# -- item 7: Ctrl-C and SIGTERM in the middle of a training -------------------------------


def _worker_seconds(pid: int) -> float:
    """CPU seconds used by the process's threads other than its main one: the jobs of a
    training (numpy's idle thread pool uses none)."""
    total = 0
    for task in Path(f"/proc/{pid}/task").iterdir():
        if task.name != str(pid):
            try:
                fields = (task / "stat").read_text().rsplit(")", 1)[1].split()
            except (FileNotFoundError, ProcessLookupError):
                continue
            total += int(fields[11]) + int(fields[12])  # utime, stime
    return total / os.sysconf("SC_CLK_TCK")


def _training(tmp_path: Path) -> subprocess.Popen:
    """`hfdlab train` of a protocol that runs for minutes (40 sessions of 500 episodes),
    returned once its jobs are running: threads other than the main one use the CPU."""
    child = subprocess.Popen(
        [sys.executable, "-m", "hfdlab.tui.cli", "train", "--sessions", "40", "--quiet",
         "--no-plots", "--csv", str(tmp_path / "r.csv"), "--save", str(tmp_path / "s.hfd")],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        preexec_fn=_limit(MEMORY_LIMIT),
    )  # fmt: skip
    for _ in range(6000):  # at most 5 minutes to start
        if child.poll() is not None or _worker_seconds(child.pid) > 0.5:
            break
        time.sleep(0.05)
    assert child.poll() is None, child.communicate()
    return child


@pytest.mark.parametrize("signals", [
    (signal.SIGINT,), (signal.SIGINT, signal.SIGINT), (signal.SIGTERM,),
])  # fmt: skip
def test_an_interrupted_training_stops_at_once_and_writes_nothing(tmp_path, signals):
    child = _training(tmp_path)
    try:
        for signum in signals:
            child.send_signal(signum)
            time.sleep(0.05)
        # The whole protocol takes minutes: this timeout is met only by a prompt stop.
        out, err = child.communicate(timeout=30)
    finally:
        child.kill()
    assert child.returncode == 128 + signals[0]
    line = one_line(err)
    assert line.startswith("interrupted (") and "no file was left half-written" in line
    assert not out
    assert not list(tmp_path.iterdir())  # no CSV, no session, no temporary file


def test_the_memory_limit_of_these_tests_is_one_that_bites():
    # A child that tries to hold 5 GiB under the limit fails: the limits above mean it.
    code = "import numpy as np; a = np.ones(5 * 2**30, dtype=np.uint8)"
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, timeout=120,
                          preexec_fn=_limit(MEMORY_LIMIT))  # fmt: skip
    assert done.returncode != 0 and b"MemoryError" in done.stderr
    assert MEMORY_LIMIT == 4 * GIB
