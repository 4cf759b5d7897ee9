"""The app's memory reaches a plateau: training again and again on the training screen,
and opening a saved session in replay, showing its results and closing it again and
again, leave no more screens, widgets or results alive than the first times did.
(A class keeps the app open for a whole lesson; memory that grows with every run
ends in a frozen or killed app.) Counted through the garbage collector, not timed;
`benchmarks/memory.py` prints the resident set as well."""

import asyncio
import gc
from collections import Counter

import pytest
from textual._styles_cache import StylesCache
from textual.dom import DOMNode

from hfdlab.tui.app import HfdLabApp
from hfdlab.tui.cli import main

from .test_app import settle, start_pose
from .test_replay import answer, replaying
from .test_training import open_training, trained, type_value


def alive() -> Counter:
    """The objects alive now, by class, after a full collection: every screen and
    widget (DOMNode), every widget's styles cache (it holds what the widget drew) and
    every object of a class of ours (results, figures' drawings, demonstrations …)."""
    gc.collect()
    counts: Counter = Counter()
    for thing in gc.get_objects():
        cls = type(thing)
        module = cls.__dict__.get("__module__", "")  # not always a str (some C types)
        ours = isinstance(module, str) and module.startswith("hfdlab.")
        if ours or isinstance(thing, (DOMNode, StylesCache)):
            counts[f"{module}.{cls.__qualname__}"] += 1
    return counts


def grown(before: Counter, after: Counter) -> dict[str, tuple[int, int]]:
    """The classes with more objects alive after than before: (before, after)."""
    return {name: (before[name], n) for name, n in after.items() if n > before[name]}


async def train_again(pilot, screen) -> None:
    """F5 on the training screen, and the run to its end (its figures drawn)."""
    await pilot.press("f5")
    await trained(pilot, screen)


async def open_and_close(pilot, path) -> None:
    """ctrl+o on a saved session, its results (v), Esc to its tracks, Esc to the lab."""
    await pilot.press("ctrl+o")
    await answer(pilot, str(path))
    replay = await replaying(pilot)
    await pilot.press("v")
    for _ in range(200):
        await pilot.pause(0.01)
        if replay._showing_results() and pilot.app.settled:
            break
    assert replay._showing_results()
    await pilot.press("escape", "escape")
    await settle(pilot)
    assert pilot.app.screen is pilot.app.lab_screen


@pytest.fixture(scope="module")
def saved(tmp_path_factory):
    path = tmp_path_factory.mktemp("memory") / "small.hfd"
    assert main(["train", "--episodes", "3", "--sessions", "2", "--quiet", "--no-plots",
                 "--max-steps", "20000", "--save", str(path)]) == 0  # fmt: skip
    return path


def test_training_again_keeps_no_more_alive(lab):
    async def go():
        app = HfdLabApp(lab=lab, start=start_pose(lab), seed=3, speed=32.0)
        async with app.run_test(size=(120, 40)) as pilot:
            screen = await open_training(pilot)
            await type_value(pilot, "episodes", "5")
            await type_value(pilot, "sessions", "2")
            # The first run makes what is made once (the session's results, the
            # figures' caches); the next ones nothing more.
            await train_again(pilot, screen)
            first = alive()
            await train_again(pilot, screen)
            return first, alive()

    first, second = asyncio.run(go())
    assert grown(first, second) == {}, "more alive after a second training run"
    assert second["hfdlab.core.experiment.Results"] == 1  # the last run's, not every run's


def test_opening_and_closing_sessions_keeps_no_more_alive(lab, saved):
    async def go():
        app = HfdLabApp(lab=lab, start=start_pose(lab), seed=3, speed=32.0)
        async with app.run_test(size=(120, 40)) as pilot:
            await settle(pilot)
            await open_and_close(pilot, saved)
            first = alive()
            await open_and_close(pilot, saved)
            return first, alive()

    first, second = asyncio.run(go())
    assert grown(first, second) == {}, "more alive after a second ctrl+o/Esc cycle"
    assert second["hfdlab.tui.screens.replay.ReplayScreen"] == 0  # closed, and gone
