"""The lesson pane at 80 × 24: it scrolls from the keyboard ({ }, said in its border),
and its equations wrap at an operator, never inside a number or a name."""

import asyncio
import re

from hfdlab.tui.app import HfdLabApp
from hfdlab.tui.lessons import load_lesson
from hfdlab.tui.widgets.lesson_pane import OPERATORS, LessonPane, wrap_equation

from .test_app import settle
from .test_lesson_app import quiet

EQ1 = "eq. (1)  Q(s,a) ← Q(s,a) + 0.2·[r + 0.9·max Q(s′,·) − Q(s,a)]"


def _breaks_at_operators(lines):
    for before, after in zip(lines, lines[1:], strict=False):
        after = after.lstrip()
        assert before.rstrip()[-1] in OPERATORS or after[0] in OPERATORS, (before, after)


def test_an_equation_wraps_only_beside_an_operator():
    for width in range(12, 70):
        lines = wrap_equation(EQ1, width)
        assert "".join(lines).replace(" ", "") == EQ1.replace(" ", "")  # nothing lost
        _breaks_at_operators(lines)
        assert all("max Q(s′,·)" in x or "max" not in x for x in lines)  # a name whole
        assert all(re.search(r"0\.[29]", x) or "0." not in x for x in lines)  # numbers whole
    assert wrap_equation(EQ1, 200) == [EQ1]


def test_the_pane_scrolls_from_the_keyboard_at_80_by_24_and_says_how():
    async def scenario():
        app = HfdLabApp(lab=load_lab(), start=None, speed=32.0, lesson=load_lesson())
        async with app.run_test(size=(80, 24)) as pilot:
            await settle(pilot)
            while app.lesson.state.chapter_index != 2:  # chapter 3: eq. (1), long text
                await pilot.press("pagedown")
                await quiet(pilot)
            (pane,) = app.screen.query(LessonPane)
            assert "{ } scroll" in str(pane.border_subtitle)
            assert pane.max_scroll_y > 0, "chapter 3 fits: nothing to scroll"
            assert pane.scroll_y == 0
            await pilot.press("right_curly_bracket")
            await pilot.pause()
            assert pane.scroll_y > 0
            for _ in range(20):
                await pilot.press("right_curly_bracket")
            await pilot.pause()
            assert pane.scroll_y == pane.max_scroll_y
            await pilot.press("left_curly_bracket")
            await pilot.pause()
            assert pane.scroll_y < pane.max_scroll_y
            assert app.lesson.state.chapter_index == 2  # scrolling is not turning

    asyncio.run(scenario())


def load_lab():
    from hfdlab.sim.lab import Lab

    return Lab.load()
