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
from hfdlab.tui.class_tab import ResultsScreen, ScatterScreen, StudentApp, TeacherApp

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
        await _until(pilot, lambda: "comes with 4 trained sets (3 so far)" in _text(study),
                     "the study's note")
        # A fourth set: the study (its bootstrap in a thread) comes while the table lives.
        store.submit(1, teacher_set(Lab.from_map(load_map()), 0, 7, 0))
        class_training.train(store, *store.claim())
        await _until(pilot, lambda: "On the class's 4 sets" in _text(study)
                     or "do not vary enough" in _text(study), "the class's study")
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
