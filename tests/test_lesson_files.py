"""Hostile lesson files (issue 27.6 and 27.12): what made tracebacks (nesting 50,000
deep, integers of 400 and 5,000 digits, a list where a name belongs) is one line and
exit 2; what a lesson may hold is bounded (titles, texts, placeholders, equations), and
the pane is drawn again only when what it shows has changed."""

from __future__ import annotations

import asyncio

import pytest

from hfdlab.tui.app import HfdLabApp
from hfdlab.tui.cli import main
from hfdlab.tui.lessons import (
    MAX_EQUATION_CHARS,
    MAX_EQUATIONS,
    MAX_PLACEHOLDERS,
    MAX_SAY_CHARS,
    MAX_TEXT_CHARS,
    MAX_TITLE_CHARS,
    LessonError,
    load_lesson,
)
from hfdlab.tui.widgets.lesson_pane import LessonPane

from .test_app import settle, start_pose


def lesson(chapter: str, title: str = "t") -> str:
    return f'[lesson]\ntitle = "{title}"\nformat = 1\n[[chapter]]\n{chapter}\n'


PLAIN = 'title = "one"\ntext = "some text"\n'
TRY = PLAIN + '[chapter.try]\nsay = "s"\nnoticed = "n"\n'

BROKEN = {
    "arrays nested 50,000 deep": (PLAIN + "equations = " + "[" * 50_000 + "]" * 50_000,
                                  "nested too deep"),
    "a 400-digit integer": (TRY + f'when = "param"\nname = "tau"\nequals = {"9" * 400}',
                            "equals must be a finite number"),
    "a 5,000-digit integer": (TRY + f'when = "param"\nname = "tau"\nequals = {"9" * 5000}',
                              "an integer too long to read"),
    "when = a list": (TRY + 'when = ["key"]', "try: when = ['key']: choose from"),
    "when = a table": (TRY + "when = {a = 1}", "try: when = {'a': 1}: choose from"),
    "a title too long": (f'title = "{"x" * 200_000}"\ntext = "t"',
                         f"more than the {MAX_TITLE_CHARS} a lesson may have"),
    "a text too long": (f'title = "t"\ntext = "{"x" * 500_000}"',
                        f"more than the {MAX_TEXT_CHARS:,} a lesson may have"),
    "too many placeholders": ('title = "t"\ntext = "' + "{eta}" * 1000 + '"',
                              f"more than the {MAX_PLACEHOLDERS} a chapter may have"),
    "too many equations": (PLAIN + "equations = [" + '"e", ' * 1000 + "]",
                           f"more than the {MAX_EQUATIONS} a chapter may have"),
    "an equation too long": (PLAIN + f'equations = ["{"e" * 10_000}"]',
                             f"more than the {MAX_EQUATION_CHARS} a lesson may have"),
    "what to try too long": (TRY.replace('say = "s"', f'say = "{"s" * 100_000}"')
                             + 'when = "training"',
                             f"more than the {MAX_SAY_CHARS:,} a lesson may have"),
}


TRACEBACKS = list(BROKEN)[:5]  # what raised from the loader; the rest loaded, and were slow


@pytest.mark.parametrize("case", BROKEN)
def test_a_hostile_lesson_file_is_refused_in_one_line(tmp_path, case):
    chapter, words = BROKEN[case]
    path = tmp_path / "lesson.toml"
    path.write_text(lesson(chapter) if not case.startswith("a title") else
                    lesson(PLAIN, title="x" * 200_000))  # fmt: skip
    with pytest.raises(LessonError) as info:
        load_lesson(path)
    message = str(info.value)
    assert "\n" not in message and len(message) < 400, message[-400:]
    assert message.startswith(f"{path}: ") and words in message, message


@pytest.mark.parametrize("case", TRACEBACKS)
def test_what_was_a_traceback_is_one_line_and_exit_2(tmp_path, capsys, case):
    chapter, words = BROKEN[case]
    path = tmp_path / "lesson.toml"
    path.write_text(lesson(chapter))
    code = main(["lesson", str(path)])
    out, err = capsys.readouterr()
    assert code == 2 and not out, (code, err[-400:])
    assert len(err.strip().splitlines()) == 1 and len(err) < 500, err[-400:]
    assert str(path) in err and words in err, err


def test_a_lesson_at_every_bound_loads(tmp_path):
    chapter = (f'title = "{"t" * MAX_TITLE_CHARS}"\n'
               f'text = "{("{eta} " * MAX_PLACEHOLDERS).ljust(MAX_TEXT_CHARS, "x")}"\n'
               f'equations = [{", ".join([chr(34) + "e" * MAX_EQUATION_CHARS + chr(34)] * MAX_EQUATIONS)}]\n'  # noqa: E501
               )  # fmt: skip
    path = tmp_path / "big.toml"
    path.write_text(lesson(chapter, title="l" * MAX_TITLE_CHARS))
    loaded = load_lesson(path)
    assert len(loaded.chapters[0].text) == MAX_TEXT_CHARS
    assert len(loaded.chapters[0].equations) == MAX_EQUATIONS


def test_the_pane_is_drawn_again_only_when_what_it_shows_changed(lab):
    async def scenario():
        app = HfdLabApp(lab=lab, start=start_pose(lab), speed=32.0, lesson=load_lesson())
        async with app.run_test(size=(120, 40)) as pilot:
            await settle(pilot)
            (pane,) = app.screen.query(LessonPane)
            body = pane.query_one("#lesson-body")
            updates = []
            real = body.update
            body.update = lambda *a, **k: (updates.append(1), real(*a, **k))
            await pilot.press(*"zzzzzzzzzz")  # keys that change nothing the pane shows
            await settle(pilot)
            unchanged = len(updates)
            await pilot.press("pagedown")  # the next chapter: drawn
            await settle(pilot)
            return unchanged, len(updates)

    unchanged, after = asyncio.run(scenario())
    assert unchanged == 0, f"ten keys that changed nothing redrew the pane {unchanged} times"
    assert after >= 1, "the next chapter was not drawn"
