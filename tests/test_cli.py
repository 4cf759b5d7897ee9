"""The command line as a user meets it: real runs, and one line + exit 2 for mistakes."""

import argparse
import csv

import pytest
import scipy.stats

from hfdlab.tui.cli import build_parser, main


def run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_lab_draws_the_map_and_its_facts(capsys):
    code, out, err = run(capsys, "lab")
    assert code == 0 and not err
    assert "502 cells (43.3% of the room" in out
    assert "G" in out and "▒" in out


def test_train_prints_the_summary_and_writes_tidy_csv(capsys, tmp_path):
    target = tmp_path / "r.csv"
    code, out, err = run(capsys, "train", "--episodes", "4", "--sessions", "2", "--seed", "3",
                         "--csv", str(target), "--quiet", "--max-steps", "20000")
    assert code == 0, err
    assert "Q-learning" in out and "HAQL (ad hoc)" in out and "HfDAQL" in out
    assert "Fig. 3: steps per episode" in out and "Fig. 4: Student's t" in out
    critical = scipy.stats.t.ppf(0.975, 2)  # two sessions of two groups: 2 degrees of freedom
    assert f"±t* = {critical:.2f} (df 2)" in out and "t > t* in" in out
    rows = list(csv.DictReader(target.open()))
    assert len(rows) == 3 * 2 * 4
    assert set(rows[0]) == {"algorithm", "session", "episode", "steps", "return", "backoffs",
                            "robot_seconds", "truncated"}


@pytest.mark.parametrize("argv, words", [
    (["train", "--episodes", "0"], "episodes = 0"),
    (["train", "--episodes", "ten"], "invalid int value: 'ten'"),
    (["train", "--algorithms", "q,sarsa"], "unknown algorithm 'sarsa'"),
    (["train", "--gamma", "1.5"], "gamma = 1.5 is outside"),
    (["train", "--engine", "warp"], "invalid choice: 'warp'"),
    (["train", "--csv", "/no/such/dir/r.csv"], "no such folder /no/such/dir"),
    (["train", "--map", "/no/such/map.toml"], "/no/such/map.toml: no such map file"),
    (["--frobnicate"], "unrecognized arguments"),
])  # fmt: skip
def test_mistakes_are_one_line_and_exit_2(capsys, argv, words):
    code, out, err = run(capsys, *argv)
    assert code == 2
    assert words in err
    assert len(err.strip().splitlines()) == 1
    assert "Traceback" not in err


def _commands() -> list[tuple[str, list[str]]]:
    """Every command, with what it requires: a word for each positional and flag."""
    out = []
    for group in build_parser()._actions:
        if not isinstance(group, argparse._SubParsersAction):
            continue
        for name, sub in group.choices.items():
            words = []
            for a in sub._actions:
                if not a.option_strings and a.nargs not in ("?", "*"):
                    words.append("x.hfd")
                elif a.option_strings and a.required:
                    words += [a.option_strings[0], "x"]
            out.append((name, words))
    return out


@pytest.mark.parametrize("name, words", _commands())
def test_an_unknown_flag_is_named_by_the_command_it_was_given_to(capsys, name, words):
    # argparse leaves a subcommand's unknown flags to the top parser: "hfdlab: ..." did
    # not say which command's --help to read.
    code, out, err = run(capsys, name, *words, "--frobnicate")
    assert code == 2 and not out
    assert err.strip() == f"error: hfdlab {name}: unrecognized arguments: --frobnicate"


def test_an_unknown_flag_before_any_command_is_the_programs(capsys):
    code, _, err = run(capsys, "--frobnicate")
    assert code == 2 and err.strip() == "error: hfdlab: unrecognized arguments: --frobnicate"


def test_a_broken_map_file_names_itself(capsys, tmp_path):
    bad = tmp_path / "broken.toml"
    bad.write_text("width = [")
    code, _, err = run(capsys, "lab", "--map", str(bad))
    assert code == 2 and f"{bad}: not valid TOML" in err


def test_verify_reports_agreement_on_a_map(capsys):
    code, out, err = run(capsys, "verify", "--samples", "60")
    assert code == 0, err
    assert "next state agrees 100.00%" in out and "can be trusted" in out


def test_a_session_saved_by_train_can_be_described_and_rerun(capsys, tmp_path):
    target = tmp_path / "s.hfd"
    code, _, err = run(capsys, "train", "--episodes", "3", "--sessions", "2", "--quiet",
                       "--no-plots", "--save", str(target), "--max-steps", "20000")
    assert code == 0, err
    code, out, _ = run(capsys, "info", str(target))
    assert code == 0
    assert "5 (teacher)" in out and "2 sessions × 3 episodes, seed 0" in out
    code, out, _ = run(capsys, "rerun", str(target))
    assert code == 0 and "reproduced" in out and "bit for bit" in out
    code, _, err = run(capsys, "info", str(tmp_path / "none.hfd"))
    assert code == 2 and "none.hfd: no such file" in err
