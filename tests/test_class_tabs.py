"""A class's tabs as their users see them (Textual's test pilot, on a real class store
trained in-process): a student's own results and rank, others' names only once
revealed, names never read as markup, and the teacher's keys."""

from __future__ import annotations

import asyncio

import pytest

from hfdlab.core.demo_sets import teacher_set
from hfdlab.saves import class_training
from hfdlab.saves.class_store import ClassStore
from hfdlab.sim.lab import Lab
from hfdlab.sim.maps import load_map, parse_map
from hfdlab.tui import class_tab
from hfdlab.tui.class_tab import ResultsScreen, ScatterScreen, StudentApp, TeacherApp
from hfdlab.tui.screens.dialogs import RestoreScreen

NAMES = ("Ana", "[bold]Bo[/bold]", "Chen", "Dara")
BOUND = 600  # pauses of 0.1 s: a minute


@pytest.fixture
def store(tmp_path):
    lab = Lab.from_map(load_map())
    store = ClassStore(tmp_path / "class")
    store.put(class_id="t", map=load_map().to_toml(), seed="0", sessions="2", episodes="4")
    for n, name in enumerate(NAMES, 1):
        student, _ = store.join(name)
        if n > 1:  # Ana has handed in nothing yet
            store.submit(student.id, teacher_set(lab, 0, n, 0))
    while (taken := store.claim()) is not None:
        class_training.train(store, *taken)
    yield store
    store.close()


async def _until(pilot, predicate, what: str):
    for _ in range(BOUND):
        if predicate():
            return
        await pilot.pause(0.1)
    raise AssertionError(f"never: {what}")


def _text(widget) -> str:
    return str(widget.render())


def test_a_student_hands_in_and_sees_their_own_results_and_rank(store, tmp_path):
    asyncio.run(_student(store, tmp_path))


async def _student(store, tmp_path):
    app = StudentApp(store, 1, room=parse_map(store.get("map")), seed=0,
                     save_dir=tmp_path, browser=True)  # fmt: skip
    async with app.run_test(size=(120, 40)) as pilot:
        await _until(pilot, lambda: app.model.ready, "the lab ready")
        await pilot.press("u")
        await _until(pilot, lambda: any("not handed in" in n.message
                                        for n in app._notifications), "the refusal")
        assert store.history(1) == []
        await pilot.press("t")
        await _until(pilot, lambda: app.model.demonstrations, "the teacher's demonstrations")
        await pilot.press("u")
        await _until(pilot, lambda: len(store.history(1)) == 1, "the hand-in")
        assert store.table()[0].demos == 5
        while (taken := store.claim()) is not None:
            class_training.train(store, *taken)
        await pilot.press("y")
        await _until(pilot, lambda: isinstance(app.screen, ResultsScreen), "the results")
        results = app.screen.query_one("#class-results")
        await _until(pilot, lambda: "Your rank" in _text(results), "the rank")
        shown = _text(results)
        assert "of 4 trained sets" in shown and "Coverage of your heuristic" in shown
        assert not any(name in shown for name in NAMES[1:])  # the others stay unnamed
        store.set_flag("revealed", True)
        await _until(pilot, lambda: "best first" in _text(results), "the names revealed")
        assert all(name in _text(results) for name in NAMES)
        await _until(pilot, lambda: any("your set is trained" in n.message
                                        for n in app._notifications), "the trained note")
        await pilot.press("escape")
        store.set_flag("closed", True)
        await pilot.press("u")
        await _until(pilot, lambda: any("closed submissions" in n.message
                                        for n in app._notifications), "the closed note")
        assert len(store.history(1)) == 1


def test_the_teacher_sees_the_class_and_their_keys_change_it(store):
    asyncio.run(_teacher(store))


async def _teacher(store):
    app = TeacherApp(store)
    async with app.run_test(size=(220, 30)) as pilot:
        table = app.query_one("#class-table")
        await _until(pilot, lambda: table.row_count == len(NAMES), "the class table")
        cells = [[str(c) for c in table.get_row_at(n)] for n in range(table.row_count)]
        assert [row[0] for row in cells] == list(NAMES)  # the markup name as typed
        assert cells[0][-1] == "no set" and all(row[-1] == "done" for row in cells[1:])
        assert all(row[3].endswith("%") and row[7].startswith("×") for row in cells[1:])
        study = app.query_one("#class-study")
        await _until(pilot, lambda: "the class, over 3 students' sets: needs ≥ 4 trained "
                     "sets; 3 trained" in _text(study), "the study's note")  # fmt: skip
        # A fourth set: the study (its bootstrap in a thread) comes while the table lives.
        store.submit(1, teacher_set(Lab.from_map(load_map()), 0, 7, 0))
        class_training.train(store, *store.claim())
        await _until(pilot, lambda: "the class, over 4 students' sets, 2 sessions each: "
                     in _text(study), "the class's study")  # fmt: skip
        assert "nan" not in _text(study).lower()
        await pilot.press("n")
        assert store.flag("revealed")
        await pilot.press("c")
        assert store.flag("closed")
        assert "CLOSED" in _text(app.query_one("#class-head"))
        await pilot.press("g")
        await _until(pilot, lambda: isinstance(app.screen, ScatterScreen), "the scatter")


def test_the_teacher_sees_a_students_heuristic_on_the_map(store):
    asyncio.run(_heat(store))


async def _heat(store):
    from hfdlab.tui.class_tab import HeatScreen

    app = TeacherApp(store)
    async with app.run_test(size=(160, 50)) as pilot:
        table = app.query_one("#class-table")
        await _until(pilot, lambda: table.row_count == len(NAMES), "the class table")
        await pilot.press("h")  # Ana (the first row) has no set
        assert not isinstance(app.screen, HeatScreen)
        await pilot.press("down", "h")
        await _until(pilot, lambda: isinstance(app.screen, HeatScreen), "the heat map")
        view = app.screen.query_one("#class-heat")
        await _until(pilot, lambda: view.heat_values is not None, "H spread")
        coverage = store.table()[1].coverage
        # As much of the map lit as the set's coverage says (H > 0 in some heading).
        lit = (view.heat_values > 0).sum() / store_free(store)
        assert lit > 0 and abs(lit - coverage) < 0.5
        assert f"{coverage:.1%}" in str(app.screen.query_one("#demos-title").render())


def store_free(store) -> int:
    from hfdlab.saves.class_training import class_lab

    return int(class_lab(store).free.sum())


def test_the_teacher_trains_the_whole_class_pooled_beside_the_students(store):
    asyncio.run(_pooled(store))


async def _pooled(store):
    from hfdlab.tui.class_view import ranks

    store.set_flag("closed", True)  # the teacher pools after the students are done
    before = ranks(store.table())
    app = TeacherApp(store)
    async with app.run_test(size=(220, 30)) as pilot:
        table = app.query_one("#class-table")
        await _until(pilot, lambda: table.row_count == len(NAMES), "the class table")
        await pilot.press("p")
        await _until(pilot, lambda: table.row_count == len(NAMES) + 1, "the pooled row")
        pooled = store.table()[-1]
        assert pooled.pooled and pooled.demos == 2 + 3 + 4 and pooled.status == "queued"
        class_training.train(store, *store.claim())
        await _until(pilot, lambda: str(table.get_row_at(len(NAMES))[-1]) == "done",
                     "the pooled set trained")  # fmt: skip
        row = [str(c) for c in table.get_row_at(len(NAMES))]
        assert row[0] == "(the whole class, pooled)" and row[8] == ""  # not ranked
        assert ranks(store.table()) == before
        assert len(store.students()) == len(NAMES)
        assert "4 students" in _text(app.query_one("#class-head"))


# -- the study beside the scripted teacher's; small classes; an idle class --------------


def test_the_teacher_sees_the_class_study_beside_the_scripted_teachers(store):
    """The scripted teacher's study, computed once under the class's protocol and kept in
    the store, beside the class's own: each side says what it is over, with its
    interval; a class too small for an interval says why, never "nan"."""
    assert class_training.ensure_scripted(store, threads=1)
    kept = store.scripted(class_training.scripted_key(store))
    assert kept.status == "done" and kept.study["sessions"] == 2
    assert kept.study["episodes"] == 4  # the class's early episodes: 4 of its 4
    lab = Lab.from_map(load_map())
    # Five sets, two counts shared by sets of other coverage (so that coverage and count
    # can be told apart): estimates, and maybe no interval yet for so few sets.
    store.submit(1, teacher_set(lab, 0, 3, 5))
    student, _ = store.join("Eli")
    store.submit(student.id, teacher_set(lab, 0, 2, 4))
    while (taken := store.claim()) is not None:
        class_training.train(store, *taken)
    asyncio.run(_beside(store))


async def _beside(store):
    app = TeacherApp(store)
    async with app.run_test(size=(220, 40)) as pilot:
        study = app.query_one("#class-study")
        await _until(pilot, lambda: "the scripted teacher, over 200 scripted sets" in
                     _text(study) and "the class, over 5" in _text(study), "both studies")
        lines = _text(study).splitlines()
        scripted = next(line for line in lines if "scripted teacher, over" in line)
        klass = next(line for line in lines if "the class, over" in line)
        assert "(1–10 demonstrations, 20 of each), 2 sessions each" in scripted
        assert scripted.count("[") == 2  # quality and quantity, each with its interval
        assert "5 students' sets, 2 sessions each: quality ρ " in klass
        if "[" not in klass:  # no interval for the class: then it says why
            assert "no interval yet:" in klass and "of these 5 sets" in klass
        assert "nan" not in _text(study).lower()
        await pilot.press("g")
        await _until(pilot, lambda: isinstance(app.screen, ScatterScreen), "the scatter")
        shown = app.screen.query_one("#class-scatter-study")
        await _until(pilot, lambda: "the scripted teacher, over 200" in _text(shown),
                     "both studies under the scatter")  # fmt: skip
        assert len(class_tab.class_view.scripted_points(app.scripted)) == 200
        assert len(class_tab.class_view.scatter_points(app.rows)) == 5


def test_an_idle_class_is_not_read_and_a_new_set_still_shows(store, monkeypatch):
    asyncio.run(_idle(store, monkeypatch))


async def _idle(store, monkeypatch):
    monkeypatch.setattr(class_tab, "POLL", 0.05)
    app = TeacherApp(store)
    read: list[str] = []
    async with app.run_test(size=(220, 30)) as pilot:
        table = app.query_one("#class-table")
        await _until(pilot, lambda: table.row_count == len(NAMES), "the class table")
        await app.workers.wait_for_complete()
        store.db.set_trace_callback(read.append)
        await pilot.pause(1.0)  # twenty looks at an idle class
        store.db.set_trace_callback(None)
        looks = [q for q in read if q.strip().upper() == "PRAGMA DATA_VERSION"]
        assert len(looks) >= 5 and len(looks) == len(read), set(read) - set(looks)
        # Another connection (a student's tab, a worker) writes: the table lives.
        with ClassStore(store.folder, create=False) as other:
            other.join("Late")
        await _until(pilot, lambda: table.row_count == len(NAMES) + 1, "the new student")


# -- a student's autosave ------------------------------------------------------------------


def test_a_students_unsubmitted_driving_is_autosaved_and_offered_back_to_them(store, tmp_path):
    """A closed page loses nothing: the student's tab autosaves in SAVE_DIR/.autosave,
    under their number (not their name); their next tab offers it back, another
    student's does not; once handed in, the autosave is gone."""
    save_dir = tmp_path / "saves"
    save_dir.mkdir()
    # The class's id and the student's number name the folder, never the name.
    folder = save_dir.resolve() / ".autosave" / "class-t" / "student-1"
    first = asyncio.run(_drive(store, save_dir))
    (kept,) = folder.glob("autosave-*.hfd")
    assert first == 5
    assert asyncio.run(_other_student(store, save_dir)) is False
    assert kept.exists()
    asyncio.run(_return_and_hand_in(store, save_dir, first))
    assert not list(folder.glob("autosave-*.hfd")), "the handed-in work was left autosaved"


def _app(store, student, save_dir):
    return StudentApp(store, student, room=parse_map(store.get("map")), seed=0,
                      save_dir=save_dir, browser=True)  # fmt: skip


async def _drive(store, save_dir) -> int:
    app = _app(store, 1, save_dir)
    async with app.run_test(size=(120, 40)) as pilot:
        await _until(pilot, lambda: app.model.ready, "the lab ready")
        await pilot.press("t")  # the scripted teacher stands in for driving
        await _until(pilot, lambda: app.model.demonstrations, "the demonstrations")
        await _until(pilot, lambda: app.autosaver.autosave.written > 0, "the autosave")
        count = len(app.model.demonstrations)
    assert app.end_autosave() is not None  # the page closed before u: kept
    return count


async def _other_student(store, save_dir) -> bool:
    app = _app(store, 2, save_dir)
    async with app.run_test(size=(120, 40)) as pilot:
        await _until(pilot, lambda: app.model.ready, "the lab ready")
        await pilot.pause(1.0)
        offered = isinstance(app.screen, RestoreScreen)
    app.end_autosave()
    return offered


async def _return_and_hand_in(store, save_dir, count: int) -> None:
    app = _app(store, 1, save_dir)
    async with app.run_test(size=(120, 40)) as pilot:
        await _until(pilot, lambda: isinstance(app.screen, RestoreScreen), "the offer")
        await pilot.press("r")
        await _until(pilot, lambda: len(app.model.demonstrations) == count, "restored")
        before = len(store.history(1))
        await pilot.press("u")
        await _until(pilot, lambda: len(store.history(1)) == before + 1, "the hand-in")
        assert store.table()[0].demos == count
        await _until(pilot, lambda: not app.autosaver.busy, "the autosave settled")
    assert app.end_autosave() is None
