"""A lesson names keys through the key map, {key:name}: the built-in lesson says F5 in
a terminal and r in a browser, every name stands for a real binding in both, and an
unknown key name is refused at load."""

import asyncio
import re

import pytest

from hfdlab.tui import keys
from hfdlab.tui.app import HfdLabApp
from hfdlab.tui.lessons import KEY_PLACEHOLDERS, LessonError, fill, load_lesson, parse_lesson
from hfdlab.tui.screens.inspector import InspectorScreen
from hfdlab.tui.screens.training import TrainingScreen

from .test_app import settle, start_pose
from .test_lesson_app import pane_text, quiet

ALL_BINDINGS = [*keys.BINDINGS, *TrainingScreen.BINDINGS, *InspectorScreen.BINDINGS]
SHOWN = {**keys.KEY_NAMES, "pagedown": "PgDn", "pageup": "PgUp"}


def _bound(action: str, label: str) -> bool:
    """Some binding of `action` has a key the footer names `label` (", ." for the pair
    of heading keys)."""
    for b in ALL_BINDINGS:
        if b.action != action:
            continue
        names = {SHOWN.get(k, k.upper() if re.fullmatch(r"f\d+", k) else k)
                 for k in b.key.split(",")} | {b.key_display}  # fmt: skip
        if label in names or (label == ", ." and "." in names):
            return True
    return False


def test_every_key_name_is_a_binding_in_a_terminal_and_in_a_browser():
    assert set(KEY_PLACEHOLDERS) == set(keys.LESSON_KEYS)
    for browser in (False, True):
        for name, label in keys.lesson_key_values(browser).items():
            ids = keys.LESSON_KEYS[name[4:]]  # a binding's id, or a pair of them
            action = keys.BY_ID[ids if isinstance(ids, str) else ids[-1]].action
            assert _bound(action, label), (name, label, browser)


def _texts(lesson):
    for c in lesson.chapters:
        yield c.text
        yield from c.equations
        if c.tried:
            yield c.tried.say
            yield c.tried.noticed


def test_the_built_in_lesson_names_the_keys_of_the_key_set_in_use():
    lesson = load_lesson()
    raw = "\n".join(_texts(lesson))
    assert "{key:train}" in raw and "{key:step}" in raw and "{key:overlay}" in raw
    # No key named by hand where a browser has another: the F-keys go through the map.
    assert not re.search(r"\bF\d\b", raw), re.findall(r".{20}\bF\d\b.{20}", raw)
    terminal = "\n".join(fill(t, keys.lesson_key_values(False)) for t in _texts(lesson))
    browser = "\n".join(fill(t, keys.lesson_key_values(True)) for t in _texts(lesson))
    assert "F5 to train" in terminal and "r to train" in browser
    assert not re.search(r"\bF\d\b", browser)
    assert "{key:" not in terminal + browser
    seven = " ".join(fill(lesson.chapters[6].text, keys.lesson_key_values(False)).split())
    assert all(f"{k} {w}" in seven for k, w in (("m", "switches"), ("z", "zooms"), ("b", "shows")))


@pytest.mark.parametrize("browser, says", [(False, "F5 to train"), (True, "r to train")])
def test_the_pane_of_chapter_6_says_the_key_of_its_app(lab, browser, says):
    async def scenario():
        app = HfdLabApp(lab=lab, start=start_pose(lab), speed=32.0, lesson=load_lesson(),
                        browser=browser)  # fmt: skip
        async with app.run_test(size=(120, 40)) as pilot:
            await settle(pilot)
            while app.lesson.state.chapter_index != 5:
                await pilot.press("pagedown")
                await quiet(pilot)
            text = " ".join(pane_text(app).split())
            assert says in text
            assert "v paints where H decides" in text and "p to let it run" in text

    asyncio.run(scenario())


def test_an_unknown_key_name_is_refused_like_an_unknown_placeholder():
    bad = b'[lesson]\ntitle = "t"\nformat = 1\n[[chapter]]\ntitle = "c"\ntext = "press {key:fly}"\n'
    with pytest.raises(LessonError) as caught:
        parse_lesson(bad, "mine.toml")
    message = str(caught.value)
    assert message.startswith("mine.toml: chapter 1") and "unknown key name {key:fly}" in message
    assert "\n" not in message and "train" in message
    good = bad.replace(b"{key:fly}", b"{key:train}")
    assert fill(parse_lesson(good, "mine.toml").chapters[0].text,
                keys.lesson_key_values(True)) == "press r"  # fmt: skip


def test_figure_5_offers_no_key_the_lesson_takes(lab):
    """Figure 5's key hint offers PgUp PgDn to scroll, except with the lesson open,
    where they turn the chapters."""
    from .test_lesson_app import text_of
    from .test_training import open_training, trained, type_value

    async def scenario():
        app = HfdLabApp(lab=lab, start=start_pose(lab), speed=32.0, lesson=load_lesson())
        async with app.run_test(size=(120, 40)) as pilot:
            screen = await open_training(pilot)
            await type_value(pilot, "episodes", "3")
            await type_value(pilot, "sessions", "2")
            await pilot.press("f5")
            await trained(pilot, screen)
            await pilot.press("3")
            await trained(pilot, screen)
            info = screen.query_one("#results-footprint-info")
            assert app.lesson.pane_open and "PgDn" not in text_of(info)
            assert "↑ ↓ scroll" in text_of(info)
            await pilot.press("L")  # the pane closes: the view resizes, the hint is redrawn
            await trained(pilot, screen)
            info = app.screen.query_one("#results-footprint-info")
            assert not app.lesson.pane_open and "PgUp PgDn scroll" in text_of(info)

    asyncio.run(scenario())


def test_chapters_3_and_5_say_what_the_code_does_and_what_is_the_papers(lab):
    """Chapter 3 says the code tests q < ε (it does) where the paper writes q ≤ ε, and
    why the two agree at ε = 0.2; it offers N for later episodes. Chapter 5 names the
    paper's parts, the lab's reading and the alternatives with their measured effect."""
    from fractions import Fraction

    from hfdlab.core.inspector import Inspector
    from hfdlab.core.params import Experiment

    lesson = load_lesson()
    three = " ".join(fill(lesson.chapters[2].text, keys.lesson_key_values(False)).split())
    assert "q ≤ ε" in three and "q < ε" in three and "N first learns ten episodes" in three
    ins = Inspector.for_session(lab, Experiment(), "q", 1, [])
    for _ in range(300):
        r = ins.step()
        assert r.explored == (r.draw < r.epsilon)
    assert (Fraction(0.2) * 2**53).denominator != 1  # no 53-bit draw equals ε = 0.2
    five = "\n".join(lesson.chapters[4].equations)
    assert "--spread-rule turn_back" in five and "--radius" in five and "×0.85" in five
    assert "the paper's: η, τ, eq. (3)" in five and "same action" in five
