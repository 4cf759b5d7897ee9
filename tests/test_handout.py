"""hfdlab lesson --handout DIR: the lesson as a printable page, its numbers from a
seeded session, one real episode's step blocks as `hfdlab explain` prints them, the
three figures as SVG, a time per chapter; a bad DIR is one line, exit 2, nothing
written."""

import re

import pytest

from hfdlab.tui.cli import main
from hfdlab.tui.lessons import LessonError, load_lesson, parse_lesson


def test_the_handout_holds_every_chapter_filled_in_the_figures_and_a_real_episode(
        tmp_path, capsys):  # fmt: skip
    out = tmp_path / "handout"
    assert main(["lesson", "--handout", str(out)]) == 0
    names = sorted(p.name for p in out.iterdir())
    assert names == ["fig3-learning-curves.svg", "fig4-t-statistics.svg",
                     "fig5-first-episodes.svg", "handout.html", "handout.md"]  # fmt: skip
    page = (out / "handout.html").read_text()
    md = (out / "handout.md").read_text()
    lesson = load_lesson()
    for n, c in enumerate(lesson.chapters, start=1):
        assert f"## {n}. {c.title} (about {c.minutes} min)" in md
    assert "Suggested time: 90 minutes." in md and "90 minutes" in page
    assert "—" not in md.split("## Figures")[0], "a value the seeded session should give"
    assert "{" not in md.split("## Figures")[0] and "F5 to train" in md
    for svg in names[:3]:
        assert f'<img src="{svg}"' in page and (out / svg).read_text().startswith("<svg")
    # The step blocks are explain's, for the same seed, step for step.
    blocks = md.split("## One real episode, step by step")[1]
    steps = len(re.findall(r"^── episode 1, step \d+", blocks, re.M))
    assert steps > 10
    capsys.readouterr()
    assert main(["explain", "--algorithm", "hfdaql", "--steps", str(steps), "--seed", "0"]) == 0
    explained = capsys.readouterr().out
    first = explained[explained.index("── episode 1, step 1 "):].rstrip().splitlines()
    shown = blocks[blocks.index("── episode 1, step 1 "):].split("```")[0].rstrip().splitlines()
    assert shown == first[: len(shown)] and len(shown) > 10 * steps


@pytest.mark.parametrize("where, words", [
    ("file", "not a folder"),
    ("no/such/parent/dir", "does not exist"),
])  # fmt: skip
def test_a_bad_handout_folder_is_one_line_exit_2_and_nothing_written(tmp_path, capsys,
                                                                     where, words):
    (tmp_path / "file").write_text("kept")
    before = sorted(p.name for p in tmp_path.rglob("*"))
    code = main(["lesson", "--handout", str(tmp_path / where)])
    out, err = capsys.readouterr()
    assert code == 2 and words in err and "--handout" in err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert sorted(p.name for p in tmp_path.rglob("*")) == before
    assert (tmp_path / "file").read_text() == "kept"


def test_minutes_is_an_optional_whole_number_per_chapter():
    base = '[lesson]\ntitle = "t"\nformat = 1\n[[chapter]]\ntitle = "c"\ntext = "x"\n'
    assert parse_lesson(base.encode(), "a.toml").chapters[0].minutes is None
    assert parse_lesson((base + "minutes = 12\n").encode(), "a.toml").chapters[0].minutes == 12
    for bad, words in (("minutes = 0", "between 1 and 600"), ('minutes = "ten"', "whole number"),
                       ("minutes = true", "whole number"), ("minutes = 2.5", "whole number")):
        with pytest.raises(LessonError) as caught:
            parse_lesson((base + bad + "\n").encode(), "a.toml")
        assert words in str(caught.value) and str(caught.value).startswith("a.toml: chapter 1")
