"""The whole command line fuzzed (issue 27): every flag of every subcommand, read from
the argparse parsers themselves (a new command or flag is fuzzed too), given hostile
values (empty, NaN, ±inf, huge, unicode, over-long, markup); the property is "exit 0,
or one line and exit 2, never a traceback". Runs are short (one episode, one session)
and in process, in a folder of their own; and `figures --out` with a folder name
longer than the system allows (27.9)."""

from __future__ import annotations

import argparse
from datetime import timedelta

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from hfdlab.tui.cli import build_parser, main

# The commands that are not fuzzed here, and why:
LEFT_OUT = {
    # They open the Textual app, which would take this test's terminal; the files they
    # read are checked before it starts (tests/test_lesson_files.py, test_replay.py).
    "lesson": "opens the app",
    "replay": "opens the app",
    # A server runs until it is stopped; its flags and what a page sends are fuzzed in
    # tests/test_serve_limits.py (and --host in test_a_host_name_the_resolver_refuses).
    "serve": "starts a server",
    "reproduce": "minutes of training at its smallest (its flags: tests/test_reproduce.py)",
    # Commands of its own (report, export) on a class store: tests/test_class_cli.py.
    "class": "nested commands on a class store",
}
# Flags left out: what they name is fuzzed where it is read.
FLAGS_LEFT_OUT = {
    "--demos-from": "minari:ID and dataset folders: tests/test_minari_hostile.py",
    "--scheduler": "a Dask address: tests/test_serve_limits.py, tests/test_sweep.py",
}

# What each command is given so that a run is short when the fuzzed flag is valid.
SHORT = ["--episodes", "1", "--sessions", "1", "--max-steps", "2000", "--demos", "1",
         "--target-coverage", "any", "--no-plots", "--quiet"]  # fmt: skip
BASE = {
    "lab": [],
    "train": SHORT,
    "explain": ["--steps", "2", "--demos", "1", "--target-coverage", "any"],
    "info": ["{session}"],
    "rerun": ["{session}"],
    "figures": ["{session}", "--out", "figures"],
    "study": ["--max-demos", "2", "--sets", "1", "--sessions", "1", "--episodes", "1"],
    "verify": ["--samples", "2"],
    "sweep": ["--grid", "tau=0.5", "--algorithms", "hfdaql", "--workers", "1", "--store",
              "store", "--episodes", "1", "--sessions", "1", "--demos", "1",
              "--target-coverage", "any", "--no-plots", "--quiet"],
    "export": ["{session}", "--minari", "hfdlab/fuzz-v0", "--path", "datasets"],
}

HOSTILE = ["", "nan", "NaN", "inf", "-inf", "+inf", "1e400", "-1e400", "9" * 400, "9" * 5000,
           "-1", "0", "-0", "0x10", "1_0", "é∞ü", "\u202e\u200b", "x" * 5000, "a/" * 3000,
           "[bold red]x[/]", "--", "-", " 1 ", "1,2", "%s%n", "\x1b[2J"]  # fmt: skip


def commands() -> dict[str, argparse.ArgumentParser]:
    parser = build_parser()
    (sub,) = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    return dict(sub.choices)


SLOW = {"sweep"}  # a run starts a pool of processes: fuzzed apart, with fewer examples


def cases(slow: bool = False) -> list[tuple[str, str | None, bool]]:
    """(command, flag or None for its positional, whether it takes a value), of the
    commands quick to run, or of the SLOW ones."""
    out = []
    for name, parser in commands().items():
        if name in LEFT_OUT or (name in SLOW) != slow:
            continue
        for action in parser._actions:
            if isinstance(action, argparse._HelpAction):
                continue
            if not action.option_strings:
                out.append((name, None, True))
                continue
            flag = action.option_strings[0]
            if flag not in FLAGS_LEFT_OUT:
                out.append((name, flag, action.nargs != 0))
    return out


CASES = cases()
SLOW_CASES = cases(slow=True)


def test_every_command_is_fuzzed_or_left_out_with_a_reason():
    named = set(commands())
    assert named == set(BASE) | set(LEFT_OUT), named ^ (set(BASE) | set(LEFT_OUT))


@pytest.fixture(scope="module")
def session(tmp_path_factory):
    path = tmp_path_factory.mktemp("fuzz") / "small.hfd"
    assert main(["train", *SHORT, "--save", str(path)]) == 0
    return path


def argv_for(command: str, flag: str | None, takes: bool, value: str, session) -> list[str]:
    base = [a.replace("{session}", str(session)) for a in BASE[command]]
    if flag is None:  # the positional: the file the command reads
        rest = base[1:] if base and base[0] == str(session) else base
        return [command, value, *rest]
    if flag in base:  # the fuzzed value in place of the short run's
        i = base.index(flag)
        base = base[:i] + base[i + 2:] if takes else base[:i] + base[i + 1:]
    return [command, *base, flag, *([value] if takes else [])]


def one_line_or_success(case, value, session, tmp_path, monkeypatch, capsys) -> None:
    monkeypatch.chdir(tmp_path)  # whatever a run writes, it writes here
    argv = argv_for(*case, value, session)
    code = main(argv)
    out, err = capsys.readouterr()
    assert "Traceback" not in out + err, (argv[:6], err[-800:])
    assert code in (0, 2), (argv[:6], code, err[-800:])
    if code == 2:
        lines = err.strip().splitlines()
        assert len(lines) == 1, (argv[:6], err[-800:])


FUZZ = {"deadline": timedelta(seconds=120),
        "suppress_health_check": [HealthCheck.function_scoped_fixture, HealthCheck.too_slow]}


@settings(max_examples=150, **FUZZ)
@given(case=st.sampled_from(CASES), value=st.sampled_from(HOSTILE))
def test_any_flag_with_any_value_is_exit_0_or_one_line_and_exit_2(
        case, value, session, tmp_path, monkeypatch, capsys):  # fmt: skip
    one_line_or_success(case, value, session, tmp_path, monkeypatch, capsys)


@settings(max_examples=20, **FUZZ)
@given(case=st.sampled_from(SLOW_CASES), value=st.sampled_from(HOSTILE))
def test_any_sweep_flag_with_any_value_is_exit_0_or_one_line_and_exit_2(
        case, value, session, tmp_path, monkeypatch, capsys):  # fmt: skip
    one_line_or_success(case, value, session, tmp_path, monkeypatch, capsys)


def test_figures_into_a_folder_name_too_long_for_the_system_is_one_line(session, tmp_path,
                                                                      capsys):  # fmt: skip
    for out in (tmp_path / ("d" * 5000), tmp_path / ("d/" * 3000)):
        code = main(["figures", str(session), "--out", str(out)])
        _, err = capsys.readouterr()
        assert code == 2 and len(err.strip().splitlines()) == 1, err[-500:]
        assert "--out" in err and "File name too long" in err and len(err) < 400, err[-500:]
