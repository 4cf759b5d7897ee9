"""What the one-step inspector lets a class see: its map's overlays are the inspector's
own Q and H (bit for bit what run_episodes learns), auto-step is the same learning as
stepping by hand, keys pressed during a long run are done or said to be ignored, and
the compact panel keeps max Q(s′,·)."""

import asyncio
import math

import numpy as np
import pytest
from textual import events

from hfdlab.core import heuristics
from hfdlab.core.experiment import STREAM_EXPLORE, STREAM_STARTS, default_demonstrations
from hfdlab.core.inspector import Inspector
from hfdlab.core.learning import run_episodes
from hfdlab.core.params import RECORD_FIELDS, Experiment, Params
from hfdlab.sim.rng import derive_seed, seed_state
from hfdlab.tui import glyphs
from hfdlab.tui import inspector_overlay as overlay
from hfdlab.tui.app import HfdLabApp
from hfdlab.tui.screens.inspector import SPEEDS, InspectorScreen
from hfdlab.tui.widgets.inspector_panel import InspectorPanel

from .test_app import start_pose
from .test_lesson_app import quiet, text_of
from .test_training import open_training


def run(coroutine):
    return asyncio.run(coroutine)


def compiled(lab, h, exp, session, episodes):
    """Q, records and visits that run_episodes learns in `episodes` episodes of a
    session (1-based), one call for all of them (visits from their recorded poses)."""
    p = exp.params
    q = np.zeros((lab.n_states, 3))
    visits = np.zeros(lab.n_states, dtype=np.int64)
    records = np.zeros((episodes, len(RECORD_FIELDS)))
    starts = seed_state(derive_seed(exp.seed, session - 1, STREAM_STARTS))
    explore = seed_state(derive_seed(exp.seed, session - 1, STREAM_EXPLORE))
    path, n = np.zeros((p.max_steps + 1, 3)), np.zeros(1, dtype=np.int64)
    for e in range(episodes):
        run_episodes(lab.world, q, h, p.xi, p.alpha, p.gamma, p.epsilon, p.max_steps, 1,
                     starts, explore, records[e:e + 1], path, n)  # fmt: skip
        for x, y, k in path[: n[0] - 1]:
            visits[lab.state(*lab.cell_of(x, y), int(k))] += 1
    return q, records, visits


def expected_cells(mode, lab, q, h, xi, eta, visits, k):
    """The overlay's glyphs recomputed here from the tables, state by state."""
    cells = {}
    arrow = glyphs.arrow(k * math.pi / 8)
    names = {0: arrow, 1: "↻", 2: "↺"}
    for j in range(lab.ny):
        for i in range(lab.nx):
            if not lab.free[j, i]:
                continue
            s = lab.state(i, j, k)
            seen = visits[s] > 0
            hs, qs = list(h[s]), list(q[s])
            values = [qs[a] + xi * hs[a] for a in range(3)]
            top_v = [a for a in range(3) if values[a] == max(values)]
            top_q = [a for a in range(3) if qs[a] == max(qs)]
            if mode == "H" and max(hs) > 0:
                top_h = [a for a in range(3) if hs[a] == max(hs)]
                first = names[top_h[0]] if len(top_h) == 1 else "="
                cells[(i, j)] = first + glyphs.HEAT_GLYPHS[glyphs.heat_bucket(max(hs), eta)][0]
            elif mode == "V" and seen:
                v = max(qs)
                decade = 0 if abs(v) < 1 else 1 if abs(v) < 10 else 2 if abs(v) < 100 else 3
                cells[(i, j)] = " 0" if v == 0 else ("-" if v < 0 else "+") + "▁▃▅▇"[decade]
            elif mode == "greedy":
                cells[(i, j)] = ("○ " if not seen else "= " if len(top_v) > 1
                                 else names[top_v[0]] + " ")  # fmt: skip
            elif mode == "H decides" and top_v != top_q:
                cells[(i, j)] = (names[top_v[0]] if len(top_v) == 1 else "=") + "H"
            elif mode == "H decides" and seen:
                cells[(i, j)] = "Q "
            elif mode == "visits":
                n = int(visits[lab.state(i, j, 0):lab.state(i, j, 0) + 16].sum())
                if n:
                    b = sum(n >= f for f in (1, 4, 16, 64, 256)) - 1
                    cells[(i, j)] = glyphs.VISIT_GLYPHS[b] * 2
    return cells


def test_visits_counted_by_hand_steps_equal_those_of_compiled_episodes(lab):
    exp = Experiment(seed=5)
    demos = default_demonstrations(lab, exp)
    by_hand = Inspector.for_session(lab, exp, "hfdaql", 1, demos)
    while by_hand.episode < 2:
        by_hand.step()
    unseen = Inspector.for_session(lab, exp, "hfdaql", 1, demos)
    unseen.run_episodes(2)
    q, records, visits = compiled(lab, unseen.h, exp, 1, 2)
    assert np.array_equal(by_hand.q, q) and np.array_equal(unseen.q, q)
    assert np.array_equal(by_hand.visits, visits) and np.array_equal(unseen.visits, visits)
    assert by_hand.visits.sum() == records[:, 0].sum() == unseen.visits.sum()


@pytest.mark.parametrize("size", [(120, 40), (80, 24)])
def test_every_overlay_paints_the_inspectors_own_q_and_h(lab, size):
    """Steps by hand, then 10 episodes unseen (N), then steps: at each stage and every
    overlay, at two headings, the map's cells are what the Q and H of run_episodes give,
    the state just updated is reversed, and the legend names the heading."""

    async def scenario():
        app = HfdLabApp(lab=lab, start=start_pose(lab), speed=32.0)
        async with app.run_test(size=size) as pilot:
            training = await open_training(pilot)
            await pilot.press("i")
            await quiet(pilot)
            screen = app.screen
            assert isinstance(screen, InspectorScreen)
            exp = training.experiment
            p = exp.params
            assert screen.map.overlay_cells == {}  # none: nothing painted yet
            seen_modes = set()
            for presses, between in ((["space"] * 5, False), (["f"], True), (["N"], True),
                                     (["space"] * 3, False)):  # fmt: skip
                await pilot.press(*presses)
                await quiet(pilot)
                ins = screen.inspector
                if between:  # whole episodes: the tables are run_episodes' own
                    q, _, visits = compiled(lab, ins.h, exp, 1, ins.episode)
                    assert np.array_equal(ins.q, q) and np.array_equal(ins.visits, visits)
                r = screen.record
                for heading in (0, 3):
                    while screen.heading != heading:
                        await pilot.press("full_stop")
                    for _ in overlay.MODES:
                        await pilot.press("v")
                        await pilot.pause()
                        mode = screen.mode
                        seen_modes.add(mode)
                        shown = screen.map.overlay_cells
                        want = expected_cells(mode, lab, ins.q, ins.h, p.xi, p.eta, ins.visits,
                                              heading)  # fmt: skip
                        if r is not None:  # the state just updated: reversed, glyphs kept
                            updated = (r.state.i, r.state.j)
                            text, style = shown.pop(updated)
                            assert style.reverse and text == want.pop(updated, "[]")
                        assert {c: t for c, (t, _) in shown.items()} == want, mode
                        legend = text_of(screen.query_one("#insp-legend"))
                        assert overlay.TITLES[mode] in legend
                        if mode not in ("none", "visits"):
                            assert f"θ {heading * 22.5:g}°" in legend
            assert seen_modes == set(overlay.MODES)
            # After eleven episodes of HfDAQL H decides somewhere and Q elsewhere.
            while screen.mode != "H decides":
                await pilot.press("v")
            kinds = {t[1] for t, _ in screen.map.overlay_cells.values()}
            assert {"H", " "} <= kinds

    run(scenario())


def test_auto_step_learns_what_stepping_by_hand_learns(lab):
    """p at the fastest speed, then pause: the same Q as as many steps of space (and the
    same visits), and the speed is said on the screen."""

    async def scenario():
        app = HfdLabApp(lab=lab, start=start_pose(lab), speed=32.0)
        async with app.run_test(size=(120, 40)) as pilot:
            training = await open_training(pilot)
            await pilot.press("i")
            await quiet(pilot)
            screen = app.screen
            for _ in SPEEDS:
                await pilot.press("plus")
            assert screen.speed is None
            assert "as fast as it goes" in text_of(screen.query_one("#insp-legend"))
            await pilot.press("p")
            assert screen.playing
            for _ in range(400):  # bounded: 400 × 10 ms at most
                await pilot.pause(0.01)
                if screen.inspector.taken >= 3000:
                    break
            await pilot.press("p")
            assert not screen.playing
            ins = screen.inspector
            taken = ins.taken
            assert taken >= 3000, "auto-step never ran"
            assert "paused" in text_of(screen.query_one("#insp-legend"))
            by_hand = Inspector.for_session(lab, training.experiment, "hfdaql", 1,
                                            screen._demos_used)  # fmt: skip
            for _ in range(taken):
                by_hand.step()
            assert np.array_equal(ins.q, by_hand.q)
            assert np.array_equal(ins.visits, by_hand.visits)
            assert ins.episode == by_hand.episode and screen.record == by_hand.last
            # Slowest speed: one step a second, so a short wait takes at most one.
            for _ in SPEEDS:
                await pilot.press("minus")
            assert screen.speed == 1 and "1 steps/s" in text_of(screen.query_one("#insp-legend"))

    run(scenario())


def test_keys_pressed_during_a_long_run_are_queued_and_done_after_it(lab):
    """f on Q-learning's first episode (a long random walk) shows its progress; space
    space n pressed meanwhile are said to be queued, then done in order."""

    async def scenario():
        app = HfdLabApp(lab=lab, start=start_pose(lab), speed=32.0)
        async with app.run_test(size=(120, 40)) as pilot:
            await open_training(pilot)
            await pilot.press("i")
            await quiet(pilot)
            screen = app.screen
            await pilot.press("a")  # HfDAQL → Q-learning
            await quiet(pilot)
            assert screen.algorithm == "q"
            # The session whose first random walk is longest, so that f takes a while.
            lengths = [Inspector.for_session(lab, screen.experiment, "q", n, []).finish_episode()
                       .steps for n in range(1, 11)]  # fmt: skip
            session = 1 + lengths.index(max(lengths))
            assert max(lengths) > 4000
            await pilot.press(*["right_square_bracket"] * (session - 1))
            await quiet(pilot)
            assert screen.session == session
            # As a hurried hand types: the keys sent without waiting for the app to idle
            # (pilot.press would wait for the worker's thread too).
            for key, char in (("f", "f"), ("space", " "), ("space", " "), ("n", "n")):
                app._driver.send_message(events.Key(key, char))
            for _ in range(200):  # bounded: 200 × 1 ms
                await asyncio.sleep(0.001)
                if len(screen.queued) == 3:
                    break
            assert screen.busy and len(screen.queued) == 3
            assert "running the rest of the episode" in text_of(screen.query_one(InspectorPanel))
            legend = text_of(screen.query_one("#insp-legend"))
            assert "queued for after this run: space space n" in legend
            await quiet(pilot)
            ins = screen.inspector
            # f ended episode 1; two steps of episode 2; n ran the rest of it, began 3.
            assert ins.episode == 2 and ins.under_way and ins.steps == 0
            assert not screen.queued and screen.note == ""
            by_hand = Inspector.for_session(lab, screen.experiment, "q", session, [])
            while by_hand.episode < 2:
                by_hand.step()
            assert np.array_equal(ins.q, by_hand.q)

    run(scenario())


def test_a_progress_message_says_how_far_a_long_run_got(lab):
    exp = Experiment(seed=1, params=Params(max_steps=20_000))
    ins = Inspector.for_session(lab, exp, "q", 1, [])
    said = []
    ins.finish_episode(stop=lambda: said.append(ins.steps) or False)
    assert said and all(n % 1000 == 0 for n in said)
    episodes = []
    ins.run_episodes(3, stop=lambda: episodes.append(len(ins.finished)) or False)
    assert len(episodes) == 2  # after each episode but the last
    # Stopped after the first of five: one more episode, the streams where it left them.
    other = Inspector.for_session(lab, exp, "q", 1, [])
    other.finish_episode()
    other.run_episodes(3)
    assert np.array_equal(ins.q, other.q)
    stopped = Inspector.for_session(lab, exp, "q", 1, [])
    done = stopped.run_episodes(5, stop=lambda: True)
    assert len(done) == 1 and stopped.episode == 1


def test_h_overlay_favours_what_heuristics_favoured_says(lab):
    exp = Experiment(seed=2)
    ins = Inspector.for_session(lab, exp, "hfdaql", 1, default_demonstrations(lab, exp))
    for k in (0, 7, 15):
        cells = overlay.build("H", lab, ins.q, ins.h, exp.params.xi, exp.params.eta,
                              ins.visits, k).cells  # fmt: skip
        favoured = heuristics.favoured(lab, ins.h, k)
        top = ins.h.reshape(lab.ny, lab.nx, 16, 3)[:, :, k, :].max(axis=2)
        assert set(cells) == {(int(i), int(j)) for j, i in zip(*np.nonzero(lab.free & (top > 0)),
                                                               strict=True)}  # fmt: skip
        for (i, j), (text, _) in cells.items():
            assert (text[0] == "=") == (favoured[j, i] < 0)


@pytest.mark.parametrize("size, lesson", [((80, 24), False), ((120, 40), True)])
def test_the_compact_panel_shows_max_q_of_the_next_state(lab, size, lesson):
    """At 80 columns, and at 120 beside the lesson, the panel is compact: it still gives
    max Q(s′,·) = max(…), the number a student needs to redo eq. (1)."""
    from hfdlab.core import explain
    from hfdlab.tui.lessons import load_lesson

    async def scenario():
        app = HfdLabApp(lab=lab, start=start_pose(lab), speed=32.0,
                        lesson=load_lesson() if lesson else None)  # fmt: skip
        async with app.run_test(size=size) as pilot:
            await open_training(pilot)
            await pilot.press("i")
            await quiet(pilot)
            screen = app.screen
            panel = screen.query_one(InspectorPanel)
            for _ in range(30):
                await pilot.press("space")
                await pilot.pause()
                assert panel.compact
                shown = text_of(panel)
                assert explain.max_next_text(screen.record) in shown
            assert panel.region.bottom <= size[1] - 1

    run(scenario())
