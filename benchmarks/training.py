"""The training screen, timed in process (Textual's headless driver, 120 × 40):

    .venv/bin/python benchmarks/training.py [--runs 3]

- start to finished figures for the paper's protocol (3 × 10 × 500): F5 pressed
  until the last stage's results are drawn, with the worker's own wall time;
- the same protocol headless (run_experiment alone), for comparison;
- key to action while a big run trains (a key posted as the terminal sends it,
  until the screen's action runs);
- stop to stopped: F6 until the worker's last message is handled.
"""

from __future__ import annotations

import argparse
import asyncio
import statistics
import time

from textual import events

from hfdlab.core.experiment import Experiment, run_experiment
from hfdlab.sim.lab import Lab
from hfdlab.tui.app import HfdLabApp
from hfdlab.tui.screens import training as ts

marks: dict[str, float] = {}


def _mark(name: str, method):
    def wrapped(self, *args):
        marks[name] = time.perf_counter()
        return method(self, *args)

    return wrapped


async def until(condition, timeout: float = 120.0) -> None:
    """Poll, without Pilot.pause (it waits for an idle app, which a training is not)."""
    deadline = time.perf_counter() + timeout
    while not condition():
        if time.perf_counter() > deadline:
            raise TimeoutError
        await asyncio.sleep(0.001)


async def main(runs: int) -> None:
    lab = Lab.load()
    ts.TrainingScreen.action_start = _mark("start", ts.TrainingScreen.action_start)
    ts.TrainingScreen.action_stop = _mark("stop", ts.TrainingScreen.action_stop)
    ts.TrainingScreen.action_figure = _mark("figure", ts.TrainingScreen.action_figure)
    trained = ts.TrainingScreen.on_training_screen_trained

    def on_trained(self, message):
        trained(self, message)
        marks["trained"] = time.perf_counter()
        marks["worker"] = message.seconds

    ts.TrainingScreen.on_training_screen_trained = on_trained
    app = HfdLabApp(lab=lab, speed=32.0)
    async with app.run_test(size=(120, 40)) as pilot:
        await until(lambda: app.ready)
        await pilot.press("T")
        screen = app.screen
        for n in range(runs):
            marks.pop("trained", None)
            app.post_message(events.Key("f5", None))
            await until(lambda: "trained" in marks)
            print(f"paper protocol in the app, run {n + 1}: F5 to figures "
                  f"{marks['trained'] - marks['start']:.2f} s (worker {marks['worker']:.2f} s)")
        t = time.perf_counter()
        run_experiment(lab, Experiment())
        print(f"paper protocol headless: {time.perf_counter() - t:.2f} s")

        panel = screen.query_one(ts.SettingsPanel)
        panel.set_values(panel.values | {"episodes": 20_000, "sessions": 30})
        screen._settings_changed(panel.values, "")
        latencies, stops = [], []
        for _ in range(3):
            marks.pop("trained", None)
            app.post_message(events.Key("f5", None))
            await until(lambda: screen.running and sum(screen.done.values()) > 0)
            for k in range(20):
                marks.pop("figure", None)
                sent = time.perf_counter()
                key = str(1 + k % 4)
                app.post_message(events.Key(key, key))
                await until(lambda: "figure" in marks)
                latencies.append(marks["figure"] - sent)
                await asyncio.sleep(0.05)
            assert screen.running, "the big run ended by itself"
            app.post_message(events.Key("f6", None))
            await until(lambda: "trained" in marks)
            stops.append(marks["trained"] - marks["stop"])
        print(f"key to action while training: median {statistics.median(latencies) * 1e3:.1f} ms, "
              f"max {max(latencies) * 1e3:.1f} ms ({len(latencies)} keys)")
        print(f"stop to stopped: {', '.join(f'{s * 1e3:.0f} ms' for s in stops)}")


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--runs", type=int, default=3)
    asyncio.run(main(parser.parse_args().runs))
