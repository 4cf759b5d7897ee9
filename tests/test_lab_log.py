"""The lab's log (tui/widgets/lab_log.py): a flood of lines is written as a few, the
latest of them and how many were left out, in order; a line is never read as markup
or control codes. And the lab's counters of the demonstration under way take no
misspelt name."""

import asyncio

import pytest
from textual.app import App

from hfdlab.tui.screens.lab import Episode
from hfdlab.tui.widgets.lab_log import BURST, PER_FRAME, LabLog


class LogApp(App[None]):
    def compose(self):
        yield LabLog(id="log")


def lines_after(added: list[str]) -> list[str]:
    """What the log shows once `added` was written to it in one go."""

    async def scenario():
        app = LogApp()
        async with app.run_test(size=(100, 60)) as pilot:
            log = app.query_one(LabLog)
            for line in added:
                log.add_line(line)
            for _ in range(200):  # the end of the frame, however late on a busy machine
                await pilot.pause(0.01)
                if not log.pending:
                    break
            assert not log.pending, "the waiting lines were never written"
            return [str(strip.text).rstrip() for strip in log.lines]

    return asyncio.run(scenario())


def test_a_flood_of_lines_shows_the_first_the_latest_and_how_many_were_left_out():
    added = [f"line {n}" for n in range(1, 1001)]
    shown = lines_after(added)
    summary = [s for s in shown if s.startswith("…")]
    assert len(summary) == 1 and summary[0].endswith("more lines, too many at once to show")
    left_out = int(summary[0].split()[1].replace(",", ""))
    written = [s for s in shown if not s.startswith("…")]
    assert len(written) + left_out == len(added)
    assert PER_FRAME <= len(written) <= PER_FRAME + 1 + BURST  # a few lines, not 1,000
    assert written[:PER_FRAME] == added[:PER_FRAME]
    assert written[-BURST:] == added[-BURST:]  # the latest are never the ones lost
    numbers = [int(s.split()[1]) for s in written]
    assert numbers == sorted(numbers)


def test_a_few_lines_are_all_written_as_they_come():
    added = [f"line {n}" for n in range(PER_FRAME)]
    assert lines_after(added) == added


def test_a_line_is_shown_as_text_whatever_it_quotes():
    shown = lines_after(["opened \x1b[31mred[/].hfd\x07 in 0.1 s"])
    assert len(shown) == 1
    assert "\x1b" not in shown[0] and "\x07" not in shown[0]
    assert "[/]" in shown[0] and "red" in shown[0]


def test_the_demonstrations_counters_refuse_a_misspelt_name():
    episode = Episode()
    episode.steps += 1
    episode.ret += -50.0
    episode.seconds += 0.5
    assert (episode.steps, episode.ret, episode.seconds) == (1, -50.0, 0.5)
    with pytest.raises(AttributeError):
        episode.step = 2  # a typo makes no new counter
