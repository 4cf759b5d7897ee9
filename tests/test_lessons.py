"""Lessons are files: the built-in lesson, and one clear line for a broken one."""

import pytest

from hfdlab.tui.lessons import (
    KEY_PLACEHOLDERS,
    PLACEHOLDERS,
    SCREENS,
    LessonError,
    fill,
    load_lesson,
    parse_lesson,
    placeholders,
)

GOOD = """
[lesson]
title = "A short lesson"
format = 1

[[chapter]]
title = "One"
text = "τ is {tau} and was {was_tau}; braces: {{x}}."
equations = ["H = {eta}·{tau}^(n+d)"]
[chapter.try]
when = "param"
name = "tau"
at_most = 0.3
say = "Press 1 until τ ≤ 0.3."
noticed = "τ went from {was_tau} to {tau}."

[[chapter]]
title = "Two"
screen = "training"
show = "inspector"
algorithm = "q"
text = "Step."
"""


def test_the_built_in_lesson_follows_the_paper_in_eight_chapters():
    lesson = load_lesson()
    titles = [c.title for c in lesson.chapters]
    assert len(titles) == 8
    for words, title in zip(["state", "back-off", "eq. (1)", "eq. (4)", "eq. (3)",
                             "where H decides", "Figures 3, 4 and 5", "differs"], titles,
                            strict=True):  # fmt: skip
        assert words in title
    # Chapters 3-6 show the inspector: the learning loop on Q-learning, HAQL and HfDAQL,
    # and the H inspector on the demonstrations' heuristic.
    shown = [(c.screen, c.show, c.algorithm) for c in lesson.chapters[2:6]]
    assert shown == [("training", "inspector", "q"), ("training", "inspector", "haql"),
                     ("lab", "h-inspector", "hfdaql"), ("training", "inspector", "hfdaql")]
    for chapter in lesson.chapters:
        assert chapter.show in SCREENS[chapter.screen]
        assert chapter.tried is not None and chapter.tried.say and chapter.tried.noticed
        assert chapter.equations, chapter.title
        assert 100 < len(chapter.text) < 900, chapter.title  # a few lines, not a page


def test_placeholders_are_filled_and_braces_kept():
    lesson = parse_lesson(GOOD.encode(), "good.toml")
    one = lesson.chapters[0]
    assert fill(one.text, {"tau": "0.4", "was_tau": "0.5"}) == (
        "τ is 0.4 and was 0.5; braces: {x}.")
    assert fill(one.equations[0], {}) == "H = —·—^(n+d)"  # no value yet: a dash
    assert one.tried.param_reached(0.3) and not one.tried.param_reached(0.35)
    assert lesson.chapters[1].screen == "training" and lesson.chapters[1].tried is None


def test_every_placeholder_of_the_built_in_lesson_is_known():
    for chapter in load_lesson().chapters:
        texts = [chapter.text, *chapter.equations, chapter.tried.say, chapter.tried.noticed]
        for name in (n for t in texts for n in placeholders(t)):
            if name.startswith("key:"):  # a key of the key map (tests/test_lesson_keys.py)
                assert name[4:] in KEY_PLACEHOLDERS
            else:
                assert name in PLACEHOLDERS or name.removeprefix("was_") in PLACEHOLDERS


def _broken(tmp_path, text: str, name: str = "broken.toml"):
    path = tmp_path / name
    path.write_bytes(text.encode() if isinstance(text, str) else text)
    with pytest.raises(LessonError) as caught:
        load_lesson(path)
    message = str(caught.value)
    assert "\n" not in message and message.startswith(str(path))
    return message


@pytest.mark.parametrize("change, words", [
    (("{tau} and", "{tua} and"), "chapter 1 (\"One\"): text: unknown placeholder {tua}"),
    (("{eta}", "{eta"), "equation 1: a lone '{'"),
    (('format = 1', 'format = 2'), "[lesson]: format = 2: this hfdlab reads lesson format 1"),
    (('show = "inspector"', 'show = "heat"'), "show = 'heat' is not a view of the training"),
    (('screen = "training"', 'screen = "kitchen"'), "screen = 'kitchen': choose from lab"),
    (('algorithm = "q"', 'algorithm = "sarsa"'), "algorithm = 'sarsa'"),
    (('when = "param"', 'when = "dance"'), "try: when = 'dance': choose from key"),
    (('name = "tau"', 'name = "speed"'), "try: name = 'speed': choose from alpha"),
    (('at_most = 0.3', 'at_most = "low"'), "try: at_most must be a number"),
    (('at_most = 0.3', 'times = 3'), "try: 'times' does not go with when = 'param'"),
    (('title = "Two"', 'title = 2'), "chapter 2: title must be text"),
    (('text = "Step."', 'txet = "Step."'), "chapter 2: unknown key 'txet'"),
    (('text = "Step."', ''), "chapter 2 (\"Two\"): text is missing"),
    (('say = "Press 1', 'sya = "Press 1'), "try: 'sya' does not go with"),
    (('[lesson]', '[lessons]'), "unknown key 'lessons'"),
    (("title = \"One\"", "title = \"One"), "not valid TOML"),
])  # fmt: skip
def test_a_broken_lesson_is_one_line_naming_the_file_and_the_problem(tmp_path, change, words):
    old, new = change
    assert old in GOOD
    message = _broken(tmp_path, GOOD.replace(old, new, 1))
    assert words in message, message


def test_files_that_are_no_lesson_are_refused(tmp_path):
    assert "not UTF-8" in _broken(tmp_path, b"\xff\xfe[lesson]")
    assert "no chapters" in _broken(tmp_path, '[lesson]\ntitle = "x"\nformat = 1\n')
    assert "is 1,048,578 bytes, larger than the 1,048,576 bytes" in _broken(
        tmp_path, "# " + "x" * (1 << 20))
    assert "no such lesson file" in str(pytest.raises(LessonError, load_lesson,
                                                      tmp_path / "none.toml").value)
    assert "is a directory" in str(pytest.raises(LessonError, load_lesson, tmp_path).value)
    # A device never ends: refused from its kind, before a byte is read.
    assert "character device" in str(pytest.raises(LessonError, load_lesson, "/dev/zero").value)


def test_control_characters_in_a_lesson_are_stripped_and_markup_kept_as_text():
    text = GOOD.replace('text = "Step."', 'text = "[bold red]Step[/] \\u001b[2J."')
    chapter = parse_lesson(text.encode(), "x.toml").chapters[1]
    assert chapter.text == "[bold red]Step[/] [2J."  # the app shows it as plain text


def test_the_lesson_notices_the_thing_to_try_once_with_the_values_of_now(lab):
    from hfdlab.core.params import Params
    from hfdlab.tui.lesson_state import LessonState, live_values

    state = LessonState(load_lesson())
    p = Params()
    demos = [range(40)] * 5  # what the values read of them: how many, how long

    def values(params, **kw):
        return live_values(params, lab, demonstrations=demos, **kw)

    state.open(4, values(p, coverage=0.6))  # "press 5 until the radius is 0"
    assert state.chapter.tried.when == "param"
    for radius in (3, 2, 1):
        smaller = Params(radius=radius)
        assert not state.happened("param", values(smaller, coverage=0.5),
                                  params=smaller)  # fmt: skip
    assert not state.happened("key", values(p), key="5")  # not what it waits for
    zero = Params(radius=0)
    assert state.happened("param", values(zero, coverage=0.6), params=zero)
    state.update(values(zero, coverage=0.25))  # the heuristic spread since
    assert state.noticed.startswith("Radius 0: coverage fell from 60% to 25%")
    assert not state.happened("param", values(zero), params=zero)  # only once
    assert state.step(1, values(zero)) and not state.done  # a new chapter, afresh


def test_a_change_to_the_spreading_waits_for_demonstrations_to_spread(lab):
    # Chapter 5 opened on an empty lab noticed "radius 0: coverage fell from 0% to 0%".
    from hfdlab.core.params import Params
    from hfdlab.tui.lesson_state import LessonState, live_values
    from hfdlab.tui.widgets.lesson_pane import render

    state = LessonState(load_lesson())
    state.open(4, live_values(Params(), lab, coverage=0.0))
    say = " ".join(t.plain for t in render(state).renderables if hasattr(t, "plain"))
    assert "First: t for the teacher's demonstrations" in say
    for radius in (3, 2, 1, 0):
        assert not state.happened("param", live_values(Params(radius=radius), lab,
                                                       coverage=0.0), params=Params(radius=radius))
    assert not state.done and state.progress() == ""
    # Then t at radius 0: the teacher's demonstrations and their H; 6 back up to the
    # default (steps away from 0 begin nothing) and 5 down again. The coverage it fell
    # from is the one just before the first step towards 0, not the 0% the chapter
    # opened on, nor the 16% of radius 0.
    demos = [range(40)] * 5
    coverages = {0: 0.16, 1: 0.3, 2: 0.45, 3: 0.55, 4: 0.64}
    state.happened("demonstration", live_values(Params(radius=0), lab, demonstrations=demos,
                                                coverage=0.0))  # fmt: skip
    state.update(live_values(Params(radius=0), lab, demonstrations=demos, coverage=0.16))
    say = " ".join(t.plain for t in render(state).renderables if hasattr(t, "plain"))
    assert "First: t" not in say
    for radius in (1, 2, 3, 4, 3, 2, 1, 0):
        p = Params(radius=radius)
        done = state.happened("param", live_values(p, lab, demonstrations=demos,
                                                   coverage=coverages[radius]), params=p)
        assert done == (radius == 0)
        state.update(live_values(p, lab, demonstrations=demos, coverage=coverages[radius]))
    assert state.noticed.startswith("Radius 0: coverage fell from 64% to 16%")


def test_keys_count_towards_the_thing_to_try_and_chapters_stop_at_the_ends(lab):
    from hfdlab.core.params import Params
    from hfdlab.tui.lesson_state import LessonState, live_values

    values = live_values(Params(), lab, pose=(*lab.centre(10, 7), 0.0))
    assert (values["i"], values["j"], values["k"], values["state"]) == ("10", "7", "0",
                                                                        f"{lab.state(10, 7, 0):,}")
    state = LessonState(load_lesson())
    state.open(0, values)
    assert not state.step(-1, values) and state.first
    assert not state.happened("key", values, key="right")
    assert state.progress() == "1 of 2"
    assert state.happened("key", values, key="right") and "s = " in state.noticed
    while state.step(1, values):
        pass
    assert state.last and state.chapter_index == 7


def test_live_values_fill_every_placeholder_once_trained(lab):
    from hfdlab.core.experiment import Experiment, run_experiment
    from hfdlab.core.params import Params
    from hfdlab.tui.lesson_state import live_values

    results = run_experiment(lab, Experiment(episodes=3, sessions=2, params=Params(
        max_steps=20_000)))  # fmt: skip
    values = live_values(Params(), lab, coverage=0.64, demonstrations=results.demonstrations,
                         pose=(*lab.centre(10, 7), 0.0), h=results.heuristic, results=results)
    assert set(values) == set(PLACEHOLDERS)
    assert "—" not in values.values(), [k for k, v in values.items() if v == "—"]
    assert values["reach"] == "44" and values["coverage"] == "64%"
    assert values["ep1_q"] == f"{results.field('steps')[0, :, 0].mean():,.0f}"


def _pane(state) -> str:
    from hfdlab.tui.widgets.lesson_pane import render

    return " ".join(t.plain for t in render(state).renderables if hasattr(t, "plain"))


def test_the_last_chapter_names_the_default_radius_whatever_the_radius_is_now(lab):
    # After chapter 5's try (radius 0) it read "the paper gives no spreading radius, so 0
    # was chosen", and told to "press 5 three times (radius 1)" from wherever it was.
    from hfdlab.core.params import Params
    from hfdlab.tui.lesson_state import LessonState, live_values

    state = LessonState(load_lesson())
    for radius in (0, 4, 7):
        state.open(7, live_values(Params(radius=radius), lab, coverage=0.5))
        shown = _pane(state).replace("\n", " ")
        assert f"so {Params().radius} was chosen" in shown
        assert f"until the radius is 1 (now {radius})" in shown
        assert "three times" not in shown


def test_a_value_not_known_until_training_is_explained_and_the_note_goes_once_trained(lab):
    from hfdlab.core.experiment import Experiment, run_experiment
    from hfdlab.core.params import Params
    from hfdlab.tui.lesson_state import LessonState, live_values

    state = LessonState(load_lesson())
    state.open(7, live_values(Params(), lab))
    shown = _pane(state)
    assert "episode 1 took — steps" in shown
    assert "(—: known once trained (F5 on the training screen))" in shown
    assert "(— until trained)" not in shown
    results = run_experiment(lab, Experiment(episodes=2, sessions=1, params=Params(
        max_steps=5_000)))  # fmt: skip
    state.update(live_values(Params(), lab, coverage=0.5, results=results))
    shown = _pane(state)
    assert "—" not in shown and "known once trained" not in shown


def test_the_built_in_lesson_relies_on_no_colour(lab):
    # Under NO_COLOR there is no red: chapter 2 said "drove back by itself (red)".
    import re

    lesson = load_lesson()
    colours = re.compile(r"\b(red|green|yellow|blue|cyan|magenta|orange|purple|grey|gray)\b",
                         re.IGNORECASE)  # fmt: skip
    for chapter in lesson.chapters:
        texts = [chapter.text, *chapter.equations]
        if chapter.tried is not None:
            texts += [chapter.tried.say, chapter.tried.noticed]
        for text in texts:
            assert not colours.search(text), (chapter.title, text)
