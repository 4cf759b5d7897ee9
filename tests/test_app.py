"""The Textual app as a teacher uses it: keys pressed through a Pilot, the app's state
checked against what `sim` and `core` compute; and a few snapshots."""

import asyncio

import numpy as np
import pytest
from textual import events
from textual.widgets import RichLog

from hfdlab.core.demo_sets import default_set
from hfdlab.core.demonstrations import goal_distances, teacher_action
from hfdlab.core.experiment import Experiment, run_experiment
from hfdlab.core.heuristics import coverage, spread
from hfdlab.core.params import Params
from hfdlab.sim import engine
from hfdlab.sim.robot import Action
from hfdlab.tui.app import HfdLabApp
from hfdlab.tui.cli import main
from hfdlab.tui.widgets.map_view import LabMap
from hfdlab.tui.widgets.status_panel import StatusPanel

KEYS = {Action.FORWARD: ("up", "w", "k"), Action.TURN_CCW: ("left", "a", "h"),
        Action.TURN_CW: ("right", "d", "l")}  # fmt: skip
START_CELL = (28, 2, 12)  # near the goal, facing the south desks: a back-off, then the goal


def run(coroutine):
    return asyncio.run(coroutine)


async def settle(pilot) -> None:
    """Wait until the lab is ready, the robot stands still and no worker runs."""
    app = pilot.app
    for _ in range(1000):
        await app.workers.wait_for_complete()
        await pilot.pause()
        if app.settled:
            return
        await pilot.pause(0.005)
    raise AssertionError("the app never settled")


def start_pose(lab, cell=START_CELL):
    i, j, k = cell
    return (*lab.centre(i, j), k)


def planned_demonstration(lab, pose):
    """What the fast engine does from `pose`: forward until a back-off, then the scripted
    teacher's choices to the goal. Returns the (state, action) pairs."""
    dist = goal_distances(lab)
    x, y, k = pose
    pairs, backed = [], False
    for _ in range(80):
        action = int(Action.FORWARD) if not backed else teacher_action(lab, dist, x, y, k)
        pairs.append((int(engine.state_index(lab.world, x, y, k)), action))
        x, y, k, _, b, _, terminal = engine.step(lab.world, x, y, k, action)
        backed = backed or b
        if terminal:
            return pairs
    raise AssertionError("the plan did not reach the goal")


def test_a_demonstration_driven_by_keys_is_recorded_as_core_computes_it(lab):
    pose = start_pose(lab)
    planned = planned_demonstration(lab, pose)

    async def scenario():
        app = HfdLabApp(lab=lab, start=pose, speed=32.0)
        async with app.run_test(size=(120, 40)) as pilot:
            await settle(pilot)
            for n, (_, action) in enumerate(planned):
                alternates = KEYS[Action(action)]
                await pilot.press(alternates[n % len(alternates)])  # every alternate works
                await settle(pilot)
            assert app.lab_screen.recorder is None, "the goal ends the demonstration"
            (recorded,) = app.model.demonstrations
            assert recorded.demonstration.pairs() == planned
            episode = app.lab_screen.episode
            assert episode.steps == len(planned)
            assert episode.ret == 1000 - 50 - (len(planned) - 2)  # one back-off
            h = spread(lab, planned, **_spreading(Params()))
            np.testing.assert_array_equal(app.model.h, h)
            assert app.model.coverage == coverage(lab, h)
            # The keys that make no sense now are off: no demonstration to drive.
            assert app.lab_screen.check_action("drive", ("forward",)) is None
            await pilot.press("up")
            assert app.lab_screen.episode.steps == len(planned)

    run(scenario())


def _spreading(p: Params) -> dict:
    return {"eta": p.eta, "tau": p.tau, "radius": p.radius}


def test_a_flood_of_key_presses_queues_one_and_the_robot_stops(lab):
    async def scenario():
        app = HfdLabApp(lab=lab, start=start_pose(lab, (10, 10, 0)))  # default speed
        async with app.run_test(size=(120, 40)) as pilot:
            await settle(pilot)
            for _ in range(200):  # as an SSH session's key repeat delivers them: at once
                app.post_message(events.Key("up", None))
            await pilot.pause(0.05)
            assert app.lab_screen.teleop.busy and app.lab_screen.teleop.pending is not None
            await settle(pilot)
            steps = app.lab_screen.episode.steps
            assert 1 <= steps <= 3, "one action runs, one waits, the rest are dropped"
            pose = app.model.physics.pose
            await pilot.pause(0.3)
            assert app.model.physics.pose == pose and app.lab_screen.episode.steps == steps

    run(scenario())


def test_the_overlay_shows_core_heuristic_and_follows_tau_eta_radius(lab):
    async def scenario():
        app = HfdLabApp(lab=lab, start=start_pose(lab), seed=3, speed=32.0)
        async with app.run_test(size=(120, 40)) as pilot:
            await settle(pilot)
            await pilot.press("t", "o")
            await settle(pilot)
            # The teacher's default set, as hfdlab train --seed 3 takes it: the first of the
            # teacher stream within 64 ± 2 % coverage, and the log says which.
            chosen = default_set(lab, Params(), 3)
            (trained,) = run_experiment(lab, Experiment(algorithms=("hfdaql",), episodes=1,
                                                        sessions=1, seed=3)).sets  # fmt: skip
            assert trained.index == chosen.index and abs(chosen.coverage - 0.64) <= 0.02
            demos = chosen.demonstrations
            assert [r.demonstration.pairs() for r in app.model.demonstrations] == [
                d.pairs() for d in demos]  # fmt: skip
            log = "\n".join(str(line.text) for line in app.lab_screen.query_one(RichLog).lines)
            assert f"teacher set {chosen.index}: 5 demonstrations" in log
            assert f"coverage {chosen.coverage:.1%}" in log
            pairs = [p for d in demos for p in d.pairs()]
            params = Params()
            h = spread(lab, pairs, **_spreading(params)).reshape(lab.ny, lab.nx, 16, 3)
            view = app.query_one(LabMap)
            np.testing.assert_array_equal(view.heat_values, h.max(axis=(2, 3)))
            await pilot.press("full_stop", "full_stop")  # heading 1
            np.testing.assert_array_equal(view.heat_values, h[:, :, 1, :].max(axis=2))
            await pilot.press("2", "2", "3", "6")  # τ + 0.1, η − 1, radius + 1
            await settle(pilot)
            tau, eta = app.model.params.tau, app.model.params.eta
            assert (tau, eta) == (params.tau + 0.1, params.eta - 1)
            h2 = spread(lab, pairs, params.eta - 1, params.tau + 0.1, params.radius + 1)
            np.testing.assert_array_equal(app.model.h, h2)
            assert app.model.coverage == coverage(lab, h2)
            h2 = h2.reshape(lab.ny, lab.nx, 16, 3)
            np.testing.assert_array_equal(view.heat_values, h2[:, :, 1, :].max(axis=2))
            assert app.lab_screen.check_action("teacher", ()) is None  # loaded once
            # Delete the second demonstration in the list: H loses its pairs.
            await pilot.press("m", "down", "delete", "escape")
            await settle(pilot)
            assert [len(r.demonstration) for r in app.model.demonstrations] == [
                len(d) for n, d in enumerate(demos) if n != 1
            ]
            rest = [p for n, d in enumerate(demos) if n != 1 for p in d.pairs()]
            h3 = spread(lab, rest, params.eta - 1, params.tau + 0.1, params.radius + 1)
            np.testing.assert_array_equal(app.model.h, h3)

    run(scenario())


def test_the_session_model_announces_every_change_the_lab_makes(lab):
    """What a lesson or an autosave will listen to: one record per change, after it."""
    from hfdlab.tui import messages

    async def scenario():
        app = HfdLabApp(lab=lab, start=start_pose(lab), seed=3, speed=32.0)
        seen = []
        app.model.subscribe(lambda change: seen.append((change, len(app.model.demonstrations),
                                                        app.model.params.tau)))  # fmt: skip
        async with app.run_test(size=(120, 40)) as pilot:
            await settle(pilot)
            for key in ("t", "2", "m", "delete", "escape"):
                await pilot.press(key)
                await settle(pilot)
        kinds = [type(change).__name__ for change, _, _ in seen]
        assert kinds == ["LabChanged", "HeuristicChanged",  # the lab, H of no demonstration
                         "DemonstrationsChanged", "HeuristicChanged",  # t
                         "ParamsChanged", "HeuristicChanged",  # τ up
                         "DemonstrationsChanged", "HeuristicChanged"]  # one deleted
        added, deleted = seen[2], seen[6]
        assert len(added[0].added) == 5 and added[1] == 5
        assert seen[4][0] == messages.ParamsChanged(Params()) and seen[4][2] == 0.55
        assert [r.number for r in deleted[0].removed] == [2] and deleted[1] == 4

    run(scenario())


def test_a_small_terminal_gets_the_compact_layout_and_the_map_follows_the_robot(lab):
    async def scenario():
        app = HfdLabApp(lab=lab, start=start_pose(lab, (4, 24, 12)), speed=32.0)
        async with app.run_test(size=(120, 40)) as pilot:
            await settle(pilot)
            assert not app.has_class("compact")
            await pilot.resize_terminal(80, 24)
            await settle(pilot)
            assert app.has_class("compact") and app.query_one(StatusPanel).compact
            view = app.query_one(LabMap)
            assert view.region.right <= 80 and view.region.bottom <= 24
            for _ in range(14):  # drive south, down the map, until the view must scroll
                await pilot.press("up")
                await settle(pilot)
            i, j = lab.cell_of(*app.model.physics.pose[:2])
            row = lab.ny - 1 - j
            assert view.scroll_offset.y <= row < view.scroll_offset.y + view.size.height
            assert view.scroll_offset.y > 0
            await pilot.resize_terminal(120, 40)
            await settle(pilot)
            assert not app.has_class("compact")

    run(scenario())


def test_click_starts_a_demonstration_from_a_free_cell_and_discard_goes_back(lab):
    async def scenario():
        app = HfdLabApp(lab=lab, start=start_pose(lab), speed=32.0)
        async with app.run_test(size=(120, 40)) as pilot:
            await settle(pilot)
            view = app.query_one(LabMap)
            i, j = 10, 8
            assert lab.reachable[j, i]
            # +1: the map's border, the room's walls
            await pilot.click(LabMap, offset=(2 * i + 1, lab.ny - j))
            await settle(pilot)
            assert app.lab_screen.recorder.poses[0][:2] == lab.centre(i, j)
            await pilot.press("up", "up")
            await settle(pilot)
            await pilot.press("x")
            await settle(pilot)
            assert app.lab_screen.recorder.actions == []
            assert app.model.physics.pose[:2] == lab.centre(i, j)
            await pilot.click(LabMap, offset=(1, 1))  # a locker: refused
            await settle(pilot)
            assert app.lab_screen.recorder.poses[0][:2] == lab.centre(i, j)
            assert view.heat_values is None

    run(scenario())


def test_the_help_screen_lists_every_key(lab):
    async def scenario():
        app = HfdLabApp(lab=lab, start=start_pose(lab))
        async with app.run_test(size=(80, 24)) as pilot:
            await settle(pilot)
            await pilot.press("question_mark")
            assert app.screen.__class__.__name__ == "HelpScreen"
            keys = {k for keys, _ in app.key_rows() for k in keys.split()}
            assert {"↑", "w", "k", "←", "a", "h", "→", "d", "l", "?", "F1", "ctrl+q"} <= keys
            await pilot.press("escape")
            await settle(pilot)  # it closes once its opening has been drawn
            assert app.screen is app.lab_screen

    run(scenario())


def test_a_bad_map_is_one_line_and_exit_2_before_the_app_starts(capsys):
    assert main(["--map", "/no/such/map.toml"]) == 2
    err = capsys.readouterr().err
    assert "/no/such/map.toml: no such map file" in err and len(err.strip().splitlines()) == 1


# -- snapshots: fixed size, seeded, after the workers finish ---------------------------------


@pytest.mark.parametrize("size, keys", [
    ((120, 40), ("s",)),  # sonar rays on
    ((120, 40), ("t", "o")),  # the teacher's 5 demonstrations and their heat map
    ((80, 24), ("t", "o", "up", "up")),  # compact
], ids=["sonar", "heat-map", "compact"])  # fmt: skip
def test_snapshot(snap_compare, lab, size, keys):
    async def run_before(pilot):
        await settle(pilot)
        for key in keys:
            await pilot.press(key)
            await settle(pilot)

    app = HfdLabApp(lab=lab, start=start_pose(lab, (10, 8, 2)), seed=1, speed=32.0)
    assert snap_compare(app, terminal_size=size, run_before=run_before)


def test_a_map_whose_goal_no_centre_reaches_closes_the_app_with_one_line():
    from hfdlab.sim.maps import parse_map

    room = parse_map(
        'name = "no goal"\nwidth = 5.0\nheight = 4.0\ncell = 0.25\n'
        "[goal]\nx = [4.0, 5.0]\ny = [0.0, 1.0]\n"
        '[[obstacle]]\nkind = "desk"\nx = [3.5, 5.0]\ny = [0.0, 1.5]\n',
        "blocked.toml",
    )

    async def scenario():
        app = HfdLabApp(room)
        async with app.run_test(size=(80, 24)) as pilot:
            for _ in range(500):
                if app.error is not None:
                    break
                await pilot.pause(0.01)
        assert app.return_code == 2 and app.error.startswith("blocked.toml: no cell of the goal")

    run(scenario())
