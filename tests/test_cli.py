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
    assert "Fig. 3: steps per episode" in out and "Fig. 4: paired t" in out
    critical = scipy.stats.t.ppf(0.975, 1)  # two paired sessions: 1 degree of freedom
    assert f"±t* = {critical:.2f} (df 1)" in out and "t > t* in" in out
    assert "after Benjamini-Hochberg" in " ".join(out.split())
    # The paper's Student's t on request: two sessions of two groups, 2 degrees of freedom.
    code, out, err = run(capsys, "train", "--episodes", "4", "--sessions", "2", "--seed", "3",
                         "--quiet", "--max-steps", "20000", "--test", "student")  # fmt: skip
    assert code == 0, err
    critical = scipy.stats.t.ppf(0.975, 2)
    assert "Fig. 4: Student's t" in out and f"±t* = {critical:.2f} (df 2)" in out
    rows = list(csv.DictReader(target.open()))
    assert len(rows) == 3 * 2 * 4
    assert set(rows[0]) == {"algorithm", "demo_set", "session", "episode", "steps", "return",
                            "backoffs", "robot_seconds", "truncated"}


@pytest.mark.parametrize("argv, words", [
    (["train", "--episodes", "0"], "episodes = 0"),
    (["train", "--episodes", "ten"], "invalid int value: 'ten'"),
    (["train", "--algorithms", "q,sarsa"], "unknown algorithm 'sarsa'"),
    (["train", "--gamma", "1.5"], "gamma = 1.5 is outside"),
    (["train", "--engine", "warp"], "invalid choice: 'warp'"),
    (["train", "--csv", "/no/such/dir/r.csv"], "no such folder /no/such/dir"),
    (["train", "--map", "/no/such/map.toml"], "/no/such/map.toml: no such map file"),
    (["--frobnicate"], "unrecognized arguments"),
    (["train", "--demos-from", "xyz:abc"], "unknown source 'xyz'"),
    (["train", "--demos-from", "/no/such.hfd"], "/no/such.hfd: no such file"),
    (["train", "--demo-sets", "2", "--demos-from", "a.hfd"], "--demo-sets must be 1"),
    (["train", "--spread-rule", "sideways"], "invalid choice: 'sideways'"),
    (["train", "--test", "sign"], "invalid choice: 'sign'"),
    (["train", "--target-coverage", "lots"], "'lots' is not a share"),
    (["train", "--target-coverage", "2"], "target_coverage = 2.0 must lie in (0, 1]"),
    (["train", "--eval-csv", "e.csv"], "--eval-csv needs --eval-every"),
    (["train", "--demos", "1", "--target-coverage", "0.99", "--coverage-tolerance", "0"],
     "of the first 2,000 teacher sets of 1 demonstrations cover 99%"),
    (["reproduce", "--demo-sets", "1"], "1 is not between 2 and 1,000"),
    (["reproduce", "--study-sets", "1"], "--study-sets 1 is too few"),
    (["reproduce", "--markdown", "/no/such/dir/r.md"], "/no/such/dir"),
    (["study", "--sets", "1"], "1 is not between 2 and 1,000"),
])  # fmt: skip
def test_mistakes_are_one_line_and_exit_2(capsys, argv, words):
    code, out, err = run(capsys, *argv)
    assert code == 2
    assert words in err
    assert len(err.strip().splitlines()) == 1
    assert "Traceback" not in err


def _commands() -> list[tuple[str, list[str]]]:
    """Every command (and every command of a command: `class report`), with what it
    requires: a word for each positional and flag."""

    def walk(parser, prefix: str) -> list[tuple[str, list[str]]]:
        out = []
        for group in parser._actions:
            if not isinstance(group, argparse._SubParsersAction):
                continue
            for name, sub in group.choices.items():
                full = f"{prefix} {name}".strip()
                if any(isinstance(a, argparse._SubParsersAction) for a in sub._actions):
                    out += walk(sub, full)
                    continue
                words = []
                for a in sub._actions:
                    if not a.option_strings and a.nargs not in ("?", "*"):
                        words.append("x.hfd")
                    elif a.option_strings and a.required:
                        words += [a.option_strings[0], "x"]
                out.append((full, words))
        return out

    return walk(build_parser(), "")


@pytest.mark.parametrize("name, words", _commands())
def test_an_unknown_flag_is_named_by_the_command_it_was_given_to(capsys, name, words):
    # argparse leaves a subcommand's unknown flags to the top parser: "hfdlab: ..." did
    # not say which command's --help to read.
    code, out, err = run(capsys, *name.split(), *words, "--frobnicate")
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
    assert "teacher set" in out and "64% ± 2%" in out
    code, out, _ = run(capsys, "rerun", str(target))
    assert code == 0 and "reproduced" in out and "bit for bit" in out
    code, _, err = run(capsys, "info", str(tmp_path / "none.hfd"))
    assert code == 2 and "none.hfd: no such file" in err


def test_train_reports_intervals_fdr_counts_and_which_demonstrations(capsys, tmp_path,
                                                                    monkeypatch):
    from hfdlab.tui.commands import console

    monkeypatch.setattr(console, "width", 200)  # the table's cells unwrapped
    target = tmp_path / "r.csv"
    code, out, err = run(capsys, "train", "--episodes", "12", "--sessions", "3",
                         "--demo-sets", "2", "--quiet", "--no-plots", "--max-steps", "20000",
                         "--csv", str(target), "--eval-every", "6", "--eval-episodes", "2",
                         "--eval-csv", str(tmp_path / "e.csv"))  # fmt: skip
    assert code == 0, err
    assert "IQM [95% CI]" in out and "median [range]" in out
    assert "after Benjamini-Hochberg" in out and "paired t" in out
    assert "2 teacher sets" in out and "within 64% ± 2%" in out
    assert "Greedy evaluation" in out
    rows = list(csv.DictReader(target.open()))
    assert len(rows) == 3 * 2 * 3 * 12
    assert {r["demo_set"] for r in rows} == {"1", "2"} and {r["session"] for r in rows} == {
        "1", "2", "3"}  # fmt: skip
    evaluation = list(csv.DictReader((tmp_path / "e.csv").open()))
    assert len(evaluation) == 3 * 6 * 2 * 2 and {r["checkpoint"] for r in evaluation} == {
        "6", "12"}  # fmt: skip


def test_train_learns_from_a_saved_sessions_demonstrations(capsys, tmp_path, monkeypatch):
    from hfdlab.core.demonstrations import teacher_demonstrations
    from hfdlab.tui.commands import console

    monkeypatch.setattr(console, "width", 300)
    from hfdlab.core.params import Experiment
    from hfdlab.saves.session import Session, save_session
    from hfdlab.sim.lab import Lab

    lab = Lab.load()
    source = tmp_path / "lab's.hfd"
    save_session(source, Session(lab, Experiment(), teacher_demonstrations(lab, 3, 7)))
    code, out, err = run(capsys, "train", "--episodes", "2", "--sessions", "2", "--quiet",
                         "--no-plots", "--max-steps", "20000", "--demos-from", str(source),
                         "--test", "welch")  # fmt: skip
    assert code == 0, err
    assert f"{source}: 3 demonstrations" in out and "Welch's t" in out


def test_reproduce_prints_the_claims_and_writes_the_same_report(capsys, tmp_path, monkeypatch):
    from hfdlab.tui.commands import console

    monkeypatch.setattr(console, "width", 400)  # every claim on one line of its cell
    report = tmp_path / "report.md"
    code, out, err = run(capsys, "reproduce", "--demo-sets", "2", "--sessions", "3",
                         "--episodes", "20", "--choice-sets", "1", "--study-sets", "2",
                         "--quiet", "--markdown", str(report))  # fmt: skip
    assert code == 0, err
    text = report.read_text()
    for claim in ("fewer steps to learn than Q-learning", "fewer steps to learn than HAQL",
                  "more striking in the first episodes", "above the 5 % line",
                  "took 3.5 h", "took 33 min", "took < 5 min", "cover 64 %",
                  "quality (coverage)"):  # fmt: skip
        assert claim in out and claim in text
    claims = text.split("## The paper's claims beside ours")[1].split("\n## ")[0]
    rows = [line for line in claims.splitlines() if line.startswith("| ") and "**" in line]
    assert len(rows) >= 9
    for line in rows:  # a verdict under Q₀ = 0 and one under Q₀ = −10 in every row
        verdicts = line.split("**")[1::2]
        assert len(verdicts) == 2
        assert all(v in ("reproduced", "partly", "not reproduced", "by construction")
                   for v in verdicts)  # fmt: skip
    assert "[" in text and "Where we differ" in text and "γ = 0.9" in text
    assert "The open choices" in text and "--q0 -10" in text
