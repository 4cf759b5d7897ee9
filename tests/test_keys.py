"""One key map (hfdlab.tui.keys): every key that a footer or a help screen shows has
its help in its own binding (tooltip=) and an id=, and each screen's help, read from
the screens of a running app, lists exactly those tooltips, binding by binding, in the
bindings' order: no help text is written anywhere else."""

import asyncio
import re

from rich.table import Table
from textual.widgets import Static
from textual.widgets._footer import FooterKey

from hfdlab.core.figures import EARLY
from hfdlab.saves.class_store import ClassStore
from hfdlab.saves.session import load_session
from hfdlab.sim.maps import load_map, parse_map
from hfdlab.tui import keys
from hfdlab.tui.app import HfdLabApp
from hfdlab.tui.class_tab import StudentApp, TeacherApp
from hfdlab.tui.screens import inspector, replay
from hfdlab.tui.screens.help import HelpScreen
from hfdlab.tui.screens.inspector import InspectorScreen
from hfdlab.tui.screens.lab import LabScreen
from hfdlab.tui.screens.replay import ReplayScreen
from hfdlab.tui.screens.training import TrainingScreen
from hfdlab.tui.widgets.results_view import ResultsView
from hfdlab.tui.widgets.settings_panel import SettingsPanel

from .test_app import start_pose
from .test_lesson_app import quiet
from .test_replay import trained  # noqa: F401 (a fixture: a trained session saved)

# Everything with a footer or a help screen, and the widgets whose keys they list.
HOSTS = [HfdLabApp, StudentApp, TeacherApp, LabScreen, TrainingScreen, ReplayScreen,
         InspectorScreen, ResultsView, SettingsPanel]  # fmt: skip
# The rows of a help screen that are no key of ours: the mouse, and Textual's list.
NOT_KEYS = {"click", "↑ ↓ Enter"}
# What a host's help says before the help of a widget's keys.
SAYS = ("", "settings: ", "the results (v): ")


def run(coroutine):
    return asyncio.run(coroutine)


def test_every_binding_carries_its_help_and_an_id():
    by_id = {}
    for host in HOSTS:
        for b in host.BINDINGS:
            assert b.tooltip.strip(), f"{host.__name__}: {b.key} → {b.action} has no help"
            assert b.id, f"{host.__name__}: {b.key} → {b.action} has no id"
            # One id, one key: a keymap that rebinds it rebinds the same thing everywhere.
            first = by_id.setdefault(b.id, b)
            assert (first.key, first.action, first.tooltip) == (b.key, b.action, b.tooltip), b.id


def test_the_speed_and_zoom_keys_say_what_the_screens_do():
    said = {b.id: b.tooltip for b in keys.ALL_BINDINGS}
    fastest = replay.SPEEDS[-1]
    assert f"{replay.SPEEDS[0]:g}× … {fastest:g}× robot time" in said["replay.slower"]
    steps = [f"{s:,}" for s in inspector.SPEEDS if s is not None]
    assert f"{', '.join(steps)} steps a second" in said["inspector.faster"]
    assert f"episodes 1–{EARLY} " in said["figures.zoom"]


def _rows(app) -> list[tuple[str, str]]:
    """The help screen's table as it is shown: (keys, what they do)."""
    assert isinstance(app.screen, HelpScreen)
    for static in app.screen.query(Static):
        table = static.content
        if isinstance(table, Table):
            columns = [[str(cell) for cell in column._cells] for column in table.columns]
            return list(zip(*columns, strict=True))
    raise AssertionError("the help screen shows no table of keys")


def _names(binding) -> list[str]:
    return [keys.KEY_NAMES.get(k, k.upper() if re.fullmatch(r"f\d+", k) else k)
            for k in binding.key.split(",")]  # fmt: skip


def _row_of(rows, binding) -> int:
    """The index of the row that lists `binding`: its keys, its tooltip."""
    for i, (shown, what) in enumerate(rows):
        if set(_names(binding)) <= set(shown.split()) and what in (
                f"{say}{binding.tooltip}" for say in SAYS):
            return i
    raise AssertionError(f"the help lists no row for {binding.key} → {binding.tooltip!r}")


def _reach(screen) -> list:
    """Every binding that can act on `screen`: its own, its widgets', the app's."""
    found = [*screen.BINDINGS, *type(screen.app).BINDINGS]
    for widget in screen.walk_children():
        found.extend(b for b in type(widget).BINDINGS if b not in found)
    return found


def _check(app, rows, footer) -> None:
    screen = app.screen_stack[-2]  # under the help screen
    reach = _reach(screen)
    for shown, what in rows:
        if shown in NOT_KEYS:
            continue
        assert any(what == f"{say}{b.tooltip}" and set(_names(b)) <= set(shown.split())
                   for b in reach for say in SAYS), f"help row not from a binding: {shown} {what}"
    # Every key of the screen and of the app is listed, in the bindings' order.
    app_keys = {b.key for b in type(app).BINDINGS}  # the lab's own ctrl+q: the app's row
    order = [_row_of(rows, b) for b in screen.BINDINGS if b.key not in app_keys]
    assert order == sorted(order), "the screen's keys are listed out of their order"
    for b in type(app).BINDINGS:
        _row_of(rows, b)
    # The footer's keys: each with its binding's help on hover, and that help listed.
    assert footer, "no footer keys"
    for key in footer:
        assert key.tooltip, f"footer key {key.key} has no help"
        assert any(str(key.tooltip) in what for _, what in rows), (key.key, key.tooltip)


async def _help(pilot) -> tuple[list[tuple[str, str]], list[FooterKey]]:
    """The footer keys on view, then the rows of the help screen opened over them."""
    app = pilot.app
    await quiet(pilot)
    footer = list(app.screen.query(FooterKey))
    await pilot.press("question_mark")
    await quiet(pilot)
    rows = _rows(app)
    _check(app, rows, footer)
    await pilot.press("escape")
    await quiet(pilot)
    return rows, footer


def test_every_help_screen_lists_its_bindings_help_and_nothing_else(lab, trained):  # noqa: F811
    async def scenario():
        app = HfdLabApp(lab=lab, start=start_pose(lab), speed=32.0)
        async with app.run_test(size=(120, 40)) as pilot:
            shown = {}
            shown["lab"], _ = await _help(pilot)
            await pilot.press("T")
            assert isinstance(app.screen, TrainingScreen)
            shown["training"], _ = await _help(pilot)
            await pilot.press("i")
            await quiet(pilot)
            assert isinstance(app.screen, InspectorScreen)
            shown["inspector"], _ = await _help(pilot)
            await pilot.press("escape", "escape")
            await quiet(pilot)
            app.open_replay(load_session(trained), trained)
            await quiet(pilot)
            assert isinstance(app.screen, ReplayScreen)
            shown["replay"], _ = await _help(pilot)
            await pilot.press("v")  # the results: their figures' keys
            await quiet(pilot)
            await _help(pilot)
        # The lab's help as the lab always listed it: its keys, the app's, the lesson's.
        lab_rows = shown["lab"]
        assert lab_rows[0] == ("↑ w k", "FORWARD: drive until the cell changes")
        assert ("? F1", "this screen") in lab_rows and lab_rows[-2][0] == "{ ctrl+↑"
        # A widget's keys, in the host's help, say whose they are.
        assert ("4", "the results (v): the summary table of hfdlab train") in shown["replay"]
        assert ("Enter", "settings: type a value") in shown["training"]

    run(scenario())


def test_a_students_help_lists_the_keys_the_class_adds(tmp_path):
    store = ClassStore(tmp_path / "class")
    store.put(class_id="t", map=load_map().to_toml(), seed="0", sessions="2", episodes="4")
    student, _ = store.join("Ana")

    async def scenario():
        app = StudentApp(store, student.id, room=parse_map(store.get("map")), seed=0,
                         save_dir=tmp_path)  # fmt: skip
        async with app.run_test(size=(120, 40)) as pilot:
            rows, footer = await _help(pilot)
            assert {k.key for k in footer} >= {"u", "y"}
            assert ("u", keys.BY_ID["class.hand_in"].tooltip) in rows

    try:
        run(scenario())
    finally:
        store.close()


def test_a_keymap_rebinds_a_key_by_its_id(lab):
    async def scenario():
        app = HfdLabApp(lab=lab, start=start_pose(lab))
        async with app.run_test(size=(120, 40)) as pilot:
            await quiet(pilot)
            app.set_keymap({"app.help": "f9"})
            await pilot.press("question_mark")
            await quiet(pilot)
            assert app.screen is app.lab_screen  # ? no longer opens the help
            await pilot.press("f9")
            await quiet(pilot)
            assert isinstance(app.screen, HelpScreen)

    run(scenario())
