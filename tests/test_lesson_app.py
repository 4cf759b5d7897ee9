"""The lesson in the app as a lecturer gives it: the chapters stepped through on their
screens at 120 × 40 and 80 × 24, the inspector's live numbers (the real learning), the
H inspector, what the lesson notices, the keys listed, and what a student trips on."""

import asyncio
import io

import numpy as np
import pytest
from rich.console import Console

from hfdlab.core import heuristics, influence
from hfdlab.core.experiment import STREAM_EXPLORE, STREAM_STARTS, default_demonstrations
from hfdlab.core.learning import run_episodes
from hfdlab.core.params import RECORD_FIELDS, Experiment
from hfdlab.sim.rng import derive_seed, seed_state
from hfdlab.tui.app import HfdLabApp
from hfdlab.tui.cli import main
from hfdlab.tui.lessons import load_lesson
from hfdlab.tui.screens.help import HelpScreen
from hfdlab.tui.screens.inspector import InspectorScreen
from hfdlab.tui.screens.lab import LabScreen
from hfdlab.tui.screens.training import TrainingScreen
from hfdlab.tui.widgets.inspector_panel import InspectorPanel
from hfdlab.tui.widgets.lesson_pane import LessonPane
from hfdlab.tui.widgets.policy_view import PolicyView

from .test_app import settle, start_pose
from .test_training import open_training, trained, type_value


def run(coroutine):
    return asyncio.run(coroutine)


def text_of(widget) -> str:
    """What a Static shows, as plain text."""
    console = Console(width=200, record=True, file=io.StringIO())
    console.print(widget.content)
    return console.export_text()


async def quiet(pilot) -> None:
    """Every worker done and the screen on view settled."""
    app = pilot.app
    for _ in range(2000):
        await app.workers.wait_for_complete()
        await pilot.pause()
        screen = app.screen
        if app.settled and getattr(screen, "settled", True):
            return
        await pilot.pause(0.005)
    raise AssertionError("the app never settled")


def pane_text(app) -> str:
    (pane,) = app.screen.query(LessonPane)
    return text_of(pane.query_one("#lesson-body"))


@pytest.mark.parametrize("size", [(120, 40), (80, 24)])
def test_hfdlab_lesson_steps_from_chapter_1_to_the_last_with_live_numbers(lab, size):
    """Every chapter opens its screen; 3, 4 and 6 the inspector on Q-learning, HAQL and
    HfDAQL, whose panel shows the step just taken; 5 the H inspector in the lab."""
    lesson = load_lesson()

    async def scenario():
        app = HfdLabApp(lab=lab, start=start_pose(lab), speed=32.0, lesson=lesson)
        async with app.run_test(size=size) as pilot:
            await settle(pilot)
            inspected = {}
            for n, chapter in enumerate(lesson.chapters):
                await quiet(pilot)
                assert app.lesson.state.chapter_index == n
                text = pane_text(app)
                assert chapter.title in text.replace("\n", " ") or chapter.title[:20] in text
                screen = app.screen
                (pane,) = screen.query(LessonPane)
                assert pane.region.right <= size[0] and pane.region.bottom <= size[1]
                if chapter.show == "inspector":
                    assert isinstance(screen, InspectorScreen)
                    assert screen.algorithm == chapter.algorithm
                    await pilot.press("space", "space")
                    await quiet(pilot)
                    record = screen.record
                    shown = text_of(screen.query_one(InspectorPanel))
                    assert record is not None and f"step {record.step}" in shown
                    assert "eq. (1) Q(s," in shown and str(record.state.index) in shown
                    panel = screen.query_one(InspectorPanel)
                    assert panel.region.bottom <= size[1] - 1  # above the footer, in view
                    assert not panel.region.overlaps(pane.region)
                    inspected[chapter.algorithm] = record
                elif chapter.screen == "lab":
                    assert isinstance(screen, LabScreen)
                    assert screen.cells.active == (chapter.show == "h-inspector")
                    assert screen.sonar == (chapter.show == "sonar")
                else:
                    assert isinstance(screen, TrainingScreen)
                if size[0] >= 120:  # beside the map, not over it
                    maps = [m for m in screen.query("#map, #insp-map")]
                    assert all(m.region.right <= pane.region.x for m in maps)
                await pilot.press("pagedown")
            assert app.lesson.state.last and app.lesson.state.chapter_index == 7
            assert set(inspected) == {"q", "haql", "hfdaql"}
            await pilot.press("pageup")
            await quiet(pilot)
            assert app.lesson.state.chapter_index == 6

    run(scenario())


def test_the_inspector_in_the_app_is_the_real_learning(lab):
    """Steps, the rest of the episode, then the next: the Q the screen holds is the Q
    run_episodes learns from the same seeds."""

    async def scenario():
        app = HfdLabApp(lab=lab, start=start_pose(lab), speed=32.0)
        async with app.run_test(size=(120, 40)) as pilot:
            screen = await open_training(pilot)
            await pilot.press("i")
            await quiet(pilot)
            inspector = app.screen
            assert isinstance(inspector, InspectorScreen) and inspector.algorithm == "hfdaql"
            await pilot.press("space", "space", "space", "f")
            await quiet(pilot)
            await pilot.press("n", "space")
            await quiet(pilot)
            ins = inspector.inspector
            assert ins.episode == 1 and ins.steps == 1
            exp = screen.experiment
            demos = default_demonstrations(lab, exp)
            h = heuristics.spread(lab, [p for d in demos for p in d.pairs()], exp.params.eta,
                                  exp.params.tau, exp.params.radius)  # fmt: skip
            np.testing.assert_array_equal(ins.h, h)
            p = exp.params
            q = np.zeros((lab.n_states, 3))
            records = np.zeros((1, len(RECORD_FIELDS)))
            starts = seed_state(derive_seed(exp.seed, 0, STREAM_STARTS))
            run_episodes(lab.world, q, h, p.xi, p.alpha, p.gamma, p.epsilon, p.max_steps, 1,
                         starts, seed_state(derive_seed(exp.seed, 0, STREAM_EXPLORE)), records,
                         np.zeros((0, 3)), np.zeros(1, dtype=np.int64))  # fmt: skip
            first = inspector.record  # the first step of episode 2 changed one entry more
            q[first.state.index, first.action] = first.new
            np.testing.assert_array_equal(ins.q, q)
            assert ins.finished[0].row().tolist() == records[0].tolist()
            await pilot.press("escape")
            assert app.screen is screen

    run(scenario())


def test_question_mark_lists_the_lesson_keys_on_every_screen(lab):
    async def scenario():
        app = HfdLabApp(lab=lab, start=start_pose(lab), speed=32.0, lesson=load_lesson())
        async with app.run_test(size=(120, 40)) as pilot:
            await settle(pilot)
            for chapter in (0, 2, 6):  # the lab, the inspector, the training screen
                while app.lesson.state.chapter_index != chapter:
                    await pilot.press("pagedown")
                    await quiet(pilot)
                await pilot.press("question_mark")
                await pilot.pause()
                assert isinstance(app.screen, HelpScreen)
                keys = [k for k, _ in app.screen.rows] + ["PgDn ctrl+n"]
                shown = text_of(app.screen.query("Static")[1])
                assert "PgDn ctrl+n" in shown and "L F4" in shown and "PgUp" in shown
                assert keys
                await pilot.press("escape")
                await pilot.pause()
            # L closes the pane and opens it again, on any screen.
            await pilot.press("L")
            await pilot.pause()
            assert not app.screen.query(LessonPane) and not app.lesson.pane_open
            await pilot.press("L")
            await pilot.pause()
            assert app.screen.query(LessonPane)
            # Resized while it runs: over the map when small, beside it when wide again.
            for width, height, narrow in ((80, 24, True), (120, 40, False)):
                await pilot.resize_terminal(width, height)
                await quiet(pilot)
                (pane,) = app.screen.query(LessonPane)
                assert pane.has_class("-narrow") == narrow
                assert pane.region.right <= width and pane.region.bottom <= height
                assert (pane.region.width == width) == narrow

    run(scenario())


def test_the_lesson_notices_what_it_asked_for(lab):
    """Chapter 1: → twice. Chapter 5: the radius down to 0, with the coverage before and
    after in what it says (as the lab's log says it)."""

    async def scenario():
        app = HfdLabApp(lab=lab, start=start_pose(lab), speed=32.0, lesson=load_lesson())
        async with app.run_test(size=(120, 40)) as pilot:
            await settle(pilot)
            state = app.lesson.state
            await pilot.press("right")
            await settle(pilot)
            assert not state.done and "(1 of 2)" in pane_text(app)
            await pilot.press("right")
            await settle(pilot)
            lab_screen = app.lab_screen
            k = lab.decode(lab.pose_state(*lab_screen.robot_pose()))[2]
            assert state.done and f"✓ k = {k} now" in pane_text(app)
            await pilot.press("t")  # the teacher's demonstrations: some coverage to lose
            await quiet(pilot)
            while state.chapter_index != 4:
                await pilot.press("pagedown")
                await quiet(pilot)
            before = app.model.coverage
            assert before > 0.2
            await pilot.press("escape")  # the H inspector off: 5 is not a cell move
            for _ in range(4):
                await pilot.press("5")
                await quiet(pilot)
            assert app.model.params.radius == 0 and state.done
            after = app.model.coverage
            assert after < before
            said = pane_text(app).replace("\n", " ")
            assert f"coverage fell from {before:.0%} to {after:.0%}" in said
            log = "\n".join(str(line.text) for line in lab_screen.query_one("#log").lines)
            assert "radius 1 → 0: H re-spread, coverage" in log
            assert f"coverage {before:.0%} → " in log or "radius 4 → 3" in log

    run(scenario())


def test_a_broken_lesson_file_is_one_line_and_exit_2(capsys, tmp_path):
    text = load_lesson.__globals__["resources"].files("hfdlab.tui").joinpath(
        "data", "paper.toml").read_text()  # fmt: skip
    bad = tmp_path / "my lesson [draft].toml"
    bad.write_text(text.replace("{eta}", "{etta}", 1))
    code = main(["lesson", str(bad)])
    out, err = capsys.readouterr()
    assert code == 2 and not out
    assert err.strip().splitlines() == [err.strip()]
    assert f"{bad}: chapter" in err and "unknown placeholder {etta}" in err  # the name intact
    assert main(["lesson", str(tmp_path / "none.toml")]) == 2


def test_the_h_inspector_selects_cells_without_starting_a_demonstration(lab):
    async def scenario():
        app = HfdLabApp(lab=lab, start=start_pose(lab), speed=32.0)
        async with app.run_test(size=(120, 40)) as pilot:
            await settle(pilot)
            screen = app.lab_screen
            await pilot.press("t")
            await quiet(pilot)
            number, start = screen.number, screen.recorder.poses[0]
            await pilot.press("c", "up", "up", "left")
            await quiet(pilot)
            i0, j0 = lab.cell_of(*start[:2])
            assert screen.cells.cell == (i0 - 1, j0 + 2)
            assert screen.recorder.poses[0] == start and not screen.recorder.actions
            # A click selects too, and starts nothing.
            await pilot.click("#map", offset=(1 + 2 * 10, 1 + lab.ny - 1 - 7))
            await quiet(pilot)
            assert screen.cells.cell == (10, 7)
            assert screen.number == number and screen.recorder.poses[0] == start
            m = app.model
            h = m.h.reshape(lab.ny, lab.nx, 16, 3)
            sources = screen.cells.sources(m)
            values = np.array([[0.0 if s is None else s.value for s in row] for row in sources])
            np.testing.assert_array_equal(values, h[7, 10])
            shown = text_of(screen.query_one("#hcell"))
            assert "H at cell (i 10, j 7)" in shown and "demo " in shown
            # The heat map shows what H favours at the robot's heading.
            k = int(m.physics.k)
            favoured = heuristics.favoured(lab, m.h, k)
            marks = screen.map._marks
            assert {c for c in marks} == {(int(i), int(j)) for j, i in
                                          zip(*np.nonzero(favoured >= 0), strict=True)}
            # Enter lists every value with its source.
            await pilot.press("enter")
            await pilot.pause()
            assert app.screen.__class__.__name__ == "CellSourcesScreen"
            await pilot.press("escape", "escape")  # the list, then the H inspector
            await pilot.pause()
            assert not screen.cells.active
            # Changing η changes the picture (the scale is the paper's η, fixed): one
            # press down and every demonstrated pair leaves the top bucket.
            buckets = screen.map._heat.copy()
            await pilot.press("3")
            await quiet(pilot)
            assert app.model.params.eta == 9 and (screen.map._heat <= buckets).all()
            assert (screen.map._heat < buckets).sum() > 0.9 * (buckets >= 0).sum()
            assert "now η = 9" in screen.query_one("#legend").heat
            status = text_of(screen.query_one("#status"))
            assert "H(s,·)" in status

    run(scenario())


def test_replay_esc_in_the_results_goes_back_to_the_tracks(lab, tmp_path):
    from hfdlab.saves.session import load_session
    from hfdlab.tui.screens.replay import ReplayScreen

    path = tmp_path / "small.hfd"
    assert main(["train", "--episodes", "3", "--sessions", "2", "--quiet", "--no-plots",
                 "--max-steps", "20000", "--save", str(path)]) == 0  # fmt: skip
    session = load_session(path)

    async def scenario():
        app = HfdLabApp(lab=session.lab, session=session, session_path=path)
        async with app.run_test(size=(120, 40)) as pilot:
            for _ in range(1000):
                await quiet(pilot)
                if isinstance(app.screen, ReplayScreen):
                    break
            replay = app.screen
            await pilot.press("v")
            await pilot.pause()
            assert replay.query_one("ContentSwitcher").current == "replay-results"
            await pilot.press("escape")
            await pilot.pause()
            assert app.screen is replay
            assert replay.query_one("ContentSwitcher").current == "replay-pane"
            await pilot.press("escape")
            await pilot.pause()
            assert app.screen is app.lab_screen

    run(scenario())


def test_the_policy_dims_what_is_not_learnt_and_shows_where_h_decides(lab):
    async def scenario():
        app = HfdLabApp(lab=lab, start=start_pose(lab), speed=32.0)
        async with app.run_test(size=(120, 40)) as pilot:
            screen = await open_training(pilot)
            await type_value(pilot, "episodes", "40")
            await type_value(pilot, "sessions", "2")
            await pilot.press("f5")
            await trained(pilot, screen)
            await pilot.press("5", "a", "a")  # HfDAQL's policy, session 1
            await trained(pilot, screen)
            view = screen.query_one(PolicyView)
            marks = view.map._marks
            dim = {c for c, (_, style) in marks.items() if style.dim}
            assert dim and dim != set(marks)
            assert all((view.values[j, i] > 0) != ((i, j) in dim) for i, j in marks)
            # The greedy robot's result is told when it arrives, not before.
            await pilot.press("g")
            for _ in range(2000):
                await pilot.pause(0.005)
                if view.greedy is not None:
                    break
            if view._play is not None:
                assert "greedy robot:" not in text_of(view.query_one("#policy-info"))
            await trained(pilot, screen)
            info = text_of(view.query_one("#policy-info"))
            assert "greedy robot:" in info
            if view.greedy.looped:
                assert "looped: back in state (i " in info and "a 4th time" in info
            # d: where H decides, as core computes it.
            await pilot.press("d")
            await trained(pilot, screen)
            snaps = influence.where_h_decides(lab, app.model.results, 2, 0)
            assert [s.episode for s in view.decided[(id(app.model.results), 2, 0)]] == [1, 10,
                                                                                          40]
            np.testing.assert_array_equal(view.map.heat_values,
                                          np.maximum(influence.per_cell(lab, snaps[0].mask),
                                                     0))  # fmt: skip
            assert f"1: {snaps[0].share:.0%}" in text_of(view.query_one("#policy-info"))
            await pilot.press("d")
            await trained(pilot, screen)
            np.testing.assert_array_equal(view.map.heat_values,
                                          np.maximum(influence.per_cell(lab, snaps[1].mask),
                                                     0))  # fmt: skip
            assert isinstance(screen.experiment, Experiment)

    run(scenario())


async def to_chapter(pilot, index: int) -> None:
    app = pilot.app
    while app.lesson.state.chapter_index != index:
        await pilot.press("pagedown" if app.lesson.state.chapter_index < index else "pageup")
        await quiet(pilot)


def test_chapter_5_says_what_its_keys_do_in_the_state_it_opens_and_waits_for_demos(lab):
    """Chapter 5 opens the H inspector: the arrow keys its text names select cells (they
    do not drive: no demonstration recorded by accident), and its try (the radius down
    to 0) waits until there are demonstrations to spread, then says how far it fell."""

    async def scenario():
        app = HfdLabApp(lab=lab, start=start_pose(lab), speed=32.0, lesson=load_lesson())
        async with app.run_test(size=(120, 40)) as pilot:
            await settle(pilot)
            await to_chapter(pilot, 4)
            screen, state = app.lab_screen, app.lesson.state
            said = pane_text(app).replace("\n", " ")
            assert screen.cells.active and "The H inspector is on: the arrow keys" in said
            assert "then c and the arrow keys" not in said
            cell = screen.cells.cell
            await pilot.press("up")
            await quiet(pilot)
            assert screen.cells.cell == (cell[0], cell[1] + 1)
            assert not screen.recorder.actions  # the robot did not move
            assert "First: t for the teacher's demonstrations" in pane_text(app).replace(
                "\n", " ")  # fmt: skip
            for _ in range(4):  # nothing to spread: nothing to notice
                await pilot.press("5")
                await quiet(pilot)
            assert app.model.params.radius == 0 and not state.done
            for _ in range(4):  # back to radius 4: at 0 no teacher set covers 64 %
                await pilot.press("6")
                await quiet(pilot)
            await pilot.press("t")
            await quiet(pilot)
            assert app.model.demonstrations
            before = app.model.coverage
            for _ in range(4):
                await pilot.press("5")
                await quiet(pilot)
            after = app.model.coverage
            assert state.done and after < before
            said = pane_text(app).replace("\n", " ")
            assert f"✓ Radius 0: coverage fell from {before:.0%} to {after:.0%}" in said

    run(scenario())


@pytest.mark.parametrize("chapter", [2, 3])
def test_the_rest_of_an_episode_counts_every_step_it_took(lab, chapter):
    """Chapter 3 asks for ten steps, chapter 4 for a choice H decided: f (the rest of
    the episode, thousands of steps) does both; it said "(0 of 10)" after 2,500."""

    async def scenario():
        app = HfdLabApp(lab=lab, start=start_pose(lab), speed=32.0, lesson=load_lesson())
        async with app.run_test(size=(120, 40)) as pilot:
            await settle(pilot)
            await to_chapter(pilot, chapter)
            screen, state = app.screen, app.lesson.state
            assert isinstance(screen, InspectorScreen)
            await pilot.press("space")
            await quiet(pilot)
            await pilot.press("f")
            await quiet(pilot)
            ended = screen.inspector.finished[-1]
            assert ended.steps > 10
            assert state.done and "✓" in pane_text(app)
            if chapter == 2:
                assert state.count == ended.steps  # every step of the episode, counted
            if not ended.truncated:  # its last step reached the goal: the reward's sign
                assert "r = +1000" in text_of(screen.query_one(InspectorPanel))

    run(scenario())


def test_the_heat_maps_legend_names_the_heading_its_arrows_show_as_the_robot_turns(lab):
    async def scenario():
        app = HfdLabApp(lab=lab, start=start_pose(lab), speed=32.0)
        async with app.run_test(size=(120, 40)) as pilot:
            await settle(pilot)
            screen = app.lab_screen
            await pilot.press("t")
            await quiet(pilot)
            await pilot.press("o")
            await quiet(pilot)
            for _ in range(3):
                await pilot.press("right")
                await settle(pilot)
                k = int(app.model.physics.k)
                legend = screen.query_one("#legend").heat
                assert f"what H favours at θ {k * 22.5:g}°" in legend
                favoured = heuristics.favoured(lab, app.model.h, k)
                assert set(screen.map._marks) == {
                    (int(i), int(j)) for j, i in zip(*np.nonzero(favoured >= 0), strict=True)}

    run(scenario())


def test_the_lessons_summary_at_80_columns_has_the_width_it_needs(lab):
    """Over the map (80 × 24) the training screen's settings hide, as beside it: the
    summary's columns read whole ("algorithm … la… ep. …" beside the settings)."""

    async def scenario():
        app = HfdLabApp(lab=lab, start=start_pose(lab), speed=32.0, lesson=load_lesson())
        async with app.run_test(size=(80, 24)) as pilot:
            await settle(pilot)
            await to_chapter(pilot, 7)
            screen = app.screen
            assert isinstance(screen, TrainingScreen)
            side = screen.query_one("#train-side")
            assert not side.display and side.region.width == 0
            await pilot.press("e")  # e shows the settings, to type a small run
            await pilot.pause()
            assert side.display
            await type_value(pilot, "episodes", "3")
            await type_value(pilot, "sessions", "2")
            await pilot.press("e")
            await pilot.pause()
            assert not side.display
            await pilot.press("f5")
            await trained(pilot, screen)
            await quiet(pilot)
            table = text_of(screen.query_one("#results-summary-table"))
            for header in ("steps per episode", "ep. 1", "last 3", "robot time", "truncated",
                           "coverage", "HAQL (ad hoc)"):
                assert header in table
            assert "…" not in table

    run(scenario())


def test_the_apps_numbers_use_the_minus_sign(lab):
    """A back-off: −50 in the status and the log, as the inspector and eq. (1) write it."""

    async def scenario():
        app = HfdLabApp(lab=lab, start=start_pose(lab), speed=32.0)
        async with app.run_test(size=(120, 40)) as pilot:
            await settle(pilot)
            screen = app.lab_screen
            for _ in range(20):
                await pilot.press("up")
                await settle(pilot)
                if screen.episode.ret < -50:
                    break
            log = "\n".join(str(line.text) for line in screen.query_one("#log").lines)
            status = text_of(screen.query_one("#status"))
            assert "reward −50" in log and "-50" not in log
            assert "return −" in status and "return -" not in status

    run(scenario())
