"""A class's browser tabs (``hfdlab serve --class``): a student's lab, which hands in its
demonstrations and shows the student's own results, and the teacher's class table.
Not a command for people: the class server starts it for each tab, having checked the
student's key or the teacher's token.

``python -m hfdlab.tui.class_tab --server-pid=N --class-dir=DIR --save-dir=DIR
(--student=ID | --teacher)``
"""

from __future__ import annotations

import argparse
import os
import re
import sys
from pathlib import Path

from rich.text import Text
from textual import work
from textual.app import App, ComposeResult
from textual.binding import Binding
from textual.containers import Vertical
from textual.screen import ModalScreen
from textual.widgets import DataTable, Footer, Header, Static

from hfdlab.saves.class_store import ClassStore, ClassStoreError, SubmissionRefused
from hfdlab.saves.class_training import results_line, scripted_key
from hfdlab.saves.folder import SaveFolder

from . import class_view, keys
from .app import HfdLabApp
from .messages import PathChanged
from .safe_text import printable

POLL = 1.0  # seconds between looks at whether the class store changed (no table read)


def autosave_folder(save_dir: str | Path, store: ClassStore, student: int) -> Path:
    """Where a student's tab autosaves: SAVE_DIR/.autosave/class-ID/student-N, by the
    student's number (never their name), so that their next tab offers it to them
    alone, and no plain served tab (which looks in SAVE_DIR/.autosave) offers it."""
    klass = re.sub(r"[^A-Za-z0-9_-]", "", store.get("class_id") or "")[:40] or "class"
    return SaveFolder.of(save_dir).autosaves / f"class-{klass}" / f"student-{student}"


class StoreWatch:
    """Whether the class store changed since the last look (see ClassStore.version)."""

    def __init__(self, store: ClassStore):
        self.store, self.seen = store, None

    def changed(self) -> bool:
        now = self.store.version()
        changed, self.seen = now != self.seen, now
        return changed


def own_results(store: ClassStore, student: int) -> list[str]:
    """What a student may see of the class: their own set and results, their rank, and
    others' names only when the teacher has revealed them."""
    rows = store.table()
    mine = next((r for r in rows if r.student == student), None)
    if mine is None or mine.submission is None:
        return ["You have handed in no demonstrations yet: record some (or t for the "
                "teacher's), then u hands them in."]  # fmt: skip
    lines = [f"Your set: {mine.demos} demonstrations, {mine.actions:,} actions "
             f"({len(store.history(student))} handed in so far, the latest counts)."]  # fmt: skip
    if mine.status != "done":
        lines.append(f"Training: {class_view.status(mine, store)}.")
        return lines
    ranks = class_view.ranks(rows)
    s = mine.summary
    lines += [
        f"Coverage of your heuristic: {mine.coverage:.1%}.",
        f"Early steps (mean of the first episodes, over {len(s['sessions'])} sessions):",
        f"  HfDAQL on your demonstrations  {class_view._interval(s['early']['hfdaql'])}",
        f"  HAQL (ad hoc heuristic)        {class_view._interval(s['early']['haql'])}",
        f"  Q-learning                     {class_view._interval(s['early']['q'])}",
        f"HAQL needs ×{class_view._interval(s['ratio']['haql'], '.2f')} and Q-learning "
        f"×{class_view._interval(s['ratio']['q'], '.2f')} your HfDAQL's early steps.",
        f"Your rank in the class: {ranks[student]} of {len(ranks)} trained sets "
        "(1: the fewest early steps).",
    ]
    if store.flag("revealed"):
        order = sorted(ranks, key=ranks.get)
        names = {r.student: r.name for r in rows}
        lines.append("The class, best first: " + ", ".join(names[n] for n in order))
    return lines


class ResultsScreen(ModalScreen[None]):
    """A student's own results, kept up to date while open."""

    BINDINGS = [Binding("escape,y,q", "app.close_modal('results')", "close")]
    modal_name = "results"

    def __init__(self, store: ClassStore, student: int):
        super().__init__()
        self.store, self.student = store, student

    def compose(self) -> ComposeResult:
        with Vertical(id="demos-body"):
            yield Static("Your results in the class", id="demos-title")
            yield Static(id="class-results")
            yield Static("y / Esc close", id="demos-foot")

    def on_mount(self) -> None:
        self.watch = StoreWatch(self.store)
        self.refresh_results()
        self.set_interval(POLL, self.refresh_results)

    def refresh_results(self) -> None:
        if not self.watch.changed():
            return
        self.query_one("#class-results", Static).update(
            Text("\n".join(printable(line) for line in own_results(self.store, self.student))))


class StudentApp(HfdLabApp):
    """The lab, with a key that hands in the demonstrations and one for the results."""

    BINDINGS = [*HfdLabApp.BINDINGS, *keys.STUDENT_BINDINGS]

    def __init__(self, store: ClassStore, student: int, **kwargs):
        # Autosaved as a served lab is, per student: a closed page or a lost connection
        # keeps what they have not handed in, and their next tab offers it back.
        if kwargs.get("save_dir") is not None:
            kwargs.setdefault("autosave", autosave_folder(kwargs["save_dir"], store, student))
        super().__init__(**kwargs)
        self.store, self.student = store, student
        self._last_status: tuple[int, str] | None = None
        self._watch = StoreWatch(store)

    def on_mount(self) -> None:
        self._watch.changed()
        self._last_status = self._training_state()
        self.set_interval(POLL, self._watch_training)

    def _training_state(self):
        row = next((r for r in self.store.table() if r.student == self.student), None)
        return None if row is None or row.submission is None else (row.submission, row.status)

    def _watch_training(self) -> None:
        """A note when the student's latest set is trained (once per set)."""
        if not self._watch.changed():
            return
        now = self._training_state()
        if now != self._last_status and now is not None and now[1] == "done":
            row = next(r for r in self.store.table() if r.student == self.student)
            self.tell(f"your set is trained: {results_line(row.summary)} (y: details)")
        self._last_status = now

    def action_hand_in(self) -> None:
        demos = [r.demonstration for r in self.model.demonstrations]
        try:
            self.store.submit(self.student, demos)
        except (SubmissionRefused, ClassStoreError) as exc:
            self.tell(f"not handed in: {exc}", severity="warning")
            return
        self._handed_in()
        kept = [d for d in demos if len(d)]
        self.tell(f"handed in {len(kept)} demonstrations ({sum(len(d) for d in kept):,} "
                  "actions): queued for training; y shows your results")

    def _handed_in(self) -> None:
        """What was handed in is kept by the class: its autosave goes, as a save with
        ctrl+s removes it (a later change autosaves again), and so does an autosave
        restored from an earlier tab."""
        saver = self.autosaver
        if saver is None:
            return
        saver.changed(PathChanged())
        if saver.restored is not None:
            saver.restored.discard()
            saver.restored = None

    def tell(self, line: str, **kwargs) -> None:
        """A note of the class: a notification, and a line in the lab's log (which stays)."""
        self.say(line, title="class", **kwargs)
        if self.lab_screen is not None:
            self.lab_screen.write_log(line)

    def action_class_results(self) -> None:
        self.toggle_modal("results", lambda: ResultsScreen(self.store, self.student))


class ScatterScreen(ModalScreen[None]):
    """The class's coverage against HfDAQL's early steps, one point per trained set,
    beside the scripted teacher's sets, with both studies under it; kept up to date
    while open, from what the teacher's app last read of the store."""

    BINDINGS = [Binding("escape,g,q", "dismiss", "close")]

    def __init__(self):
        super().__init__()
        self._shown = None

    def compose(self) -> ComposeResult:
        from textual_plotext import PlotextPlot

        with Vertical(id="demos-body"):
            yield Static("Coverage against early steps: ● a student's set, · a scripted "
                         "teacher's set", id="demos-title")  # fmt: skip
            yield PlotextPlot(id="class-scatter")
            yield Static(id="class-scatter-study")
            yield Static("g / Esc close", id="demos-foot")

    def on_mount(self) -> None:
        self.query_one("#class-scatter").styles.height = 20
        self.redraw()
        self.set_interval(POLL, self.redraw)

    def redraw(self) -> None:
        app = self.app
        shown = (app.rows, app.scripted, app.study_text)
        if self._shown is not None and all(a is b for a, b in zip(shown, self._shown, strict=True)):
            return
        self._shown = shown
        self.query_one("#class-scatter-study", Static).update(Text(app.study_text))
        points = class_view.scatter_points(app.rows)
        scripted = class_view.scripted_points(app.scripted)
        widget = self.query_one("#class-scatter")
        plt = widget.plt
        plt.clear_data()
        plt.xlabel("coverage (%)")
        plt.ylabel("HfDAQL early steps")
        if scripted:
            plt.scatter([100 * p[0] for p in scripted], [p[1] for p in scripted], marker="·",
                        label="the scripted teacher's sets")  # fmt: skip
        if points:
            plt.scatter([100 * p[0] for p in points], [p[1] for p in points], marker="●",
                        label="the class's sets")  # fmt: skip
        widget.refresh()


class HeatScreen(ModalScreen[None]):
    """One student's latest set: H spread from it (the class's parameters) as a heat map
    on the room, with the demonstrations' trails."""

    BINDINGS = [Binding("escape,h,q", "dismiss", "close")]

    def __init__(self, store: ClassStore, student: int, name: str, submission: int):
        super().__init__()
        self.store, self.student, self.who, self.submission = store, student, name, submission

    def compose(self) -> ComposeResult:
        from hfdlab.sim.maps import parse_map

        from .widgets.map_view import LabMap

        with Vertical(id="demos-body"):
            yield Static(Text(f"H from {printable(self.who)}'s set (spreading …)"),
                         id="demos-title")  # fmt: skip
            yield LabMap(parse_map(self.store.get("map"), "the class's map"), id="class-heat")
            yield Static("h / Esc close", id="demos-foot")

    def on_mount(self) -> None:
        self.spread()

    @work(thread=True, exclusive=True)
    def spread(self) -> None:
        from hfdlab.core.demo_sets import make_set
        from hfdlab.core.params import Params
        from hfdlab.saves.class_training import class_lab
        from hfdlab.sim.engine import HEADINGS

        # A connection of this thread's own: SQLite's are not shared across threads.
        with ClassStore(self.store.folder, create=False) as store:
            lab = class_lab(store)
            demos = store.demonstrations(self.submission)
        demo_set = make_set(lab, Params(), demos)
        heat = demo_set.heuristic.reshape(lab.ny, lab.nx, HEADINGS, -1).max(axis=(2, 3))
        self.app.call_from_thread(self._show, lab, demos, heat, demo_set.coverage)

    def _show(self, lab, demos, heat, coverage: float) -> None:
        from hfdlab.core.params import Params

        view = self.query_one("#class-heat")
        view.show_lab(lab.free, lab.reachable)
        view.show_trails([d.poses for d in demos])
        view.show_heat(heat, Params().eta)
        self.query_one("#demos-title", Static).update(Text(
            f"H from {printable(self.who)}'s set: {len(demos)} demonstrations, coverage "
            f"{coverage:.1%} (max over headings and actions; trails: the demonstrations)"))


class TeacherApp(App[None]):
    """The class table, live; keys reveal or hide the names to the students and close
    or open submissions."""

    TITLE = "hfdlab · the class"
    ENABLE_COMMAND_PALETTE = False
    BINDINGS = keys.CLASS_BINDINGS
    CSS = """
    #class-head, #class-study { padding: 0 1; }
    #class-table { height: 1fr; }
    ScatterScreen, HeatScreen { align: center middle; }
    ScatterScreen #demos-body, HeatScreen #demos-body {
        width: 95%; height: 95%; border: round $accent; background: $surface; padding: 0 1;
    }
    #class-heat { height: 1fr; }
    """

    def __init__(self, store: ClassStore):
        super().__init__()
        self.store = store

    def compose(self) -> ComposeResult:
        yield Header()
        yield Static(id="class-head")
        yield DataTable(id="class-table", zebra_stripes=True, cursor_type="row")
        yield Static(id="class-study")
        yield Footer()

    def on_mount(self) -> None:
        table = self.query_one(DataTable)
        table.add_columns(*class_view.HEADERS)
        self._study_key = None
        self.rows: list = []
        self.scripted = None  # the scripted teacher's study (ClassStore.scripted)
        self.study_text = "The class's study: computing …"
        self._scripted_key = scripted_key(self.store)
        self._watch = StoreWatch(self.store)
        self.poll_class()
        self.set_interval(POLL, self.poll_class)

    def poll_class(self) -> None:
        """Read the class again only when the store changed: an idle class costs one
        PRAGMA a second, and every set, progress or flag written shows at the next."""
        if self._watch.changed():
            self.refresh_class()

    def refresh_class(self) -> None:
        rows = self.rows = self.store.table()
        if self.scripted is None or self.scripted.status != "done":  # done: it stays so
            self.scripted = self.store.scripted(self._scripted_key)
        ranks = class_view.ranks(rows)
        table = self.query_one(DataTable)
        cursor = table.cursor_row
        table.clear()
        for row in rows:
            table.add_row(*(Text(printable(c)) for c in class_view.cells(row, ranks.get(
                row.student), self.store)), key=str(row.student))  # fmt: skip
        if rows:
            table.move_cursor(row=min(cursor, len(rows) - 1))
        counts = self.store.counts()
        s = self.store.settings()
        students = [r for r in rows if not r.pooled]
        head = (f"{len(students)} students · "
                f"{sum(r.submission is not None for r in students)} sets "
                f"handed in · {counts['done']} trained, {counts['running']} training, "
                f"{counts['queued']} queued · protocol {s['sessions']} sessions × "
                f"{s['episodes']} episodes · submissions "
                f"{'CLOSED' if self.store.flag('closed') else 'open'} · names "
                f"{'revealed' if self.store.flag('revealed') else 'hidden'} to students")
        self.query_one("#class-head", Static).update(Text(head))
        key = (tuple((r.student, r.submission) for r in rows if r.status == "done"),
               tuple(r.submission is not None for r in rows if not r.pooled),
               None if self.scripted is None else self.scripted.status)  # fmt: skip
        if key != self._study_key:  # the bootstrap runs again only when a set is trained
            self._study_key = key
            self._study(rows, self.scripted, key)

    @work(thread=True, exclusive=True, group="study")
    def _study(self, rows, scripted, key) -> None:
        """The class's study beside the scripted teacher's, in a thread: the class's
        bootstrap takes seconds for a big class, and the table stays live meanwhile."""
        words = class_view.study_words(rows, scripted)
        self.call_from_thread(self._show_study, words, key)

    def _show_study(self, words: str, key) -> None:
        if key != self._study_key:
            return  # a newer set came meanwhile: its study is on its way
        self.study_text = words
        self.query_one("#class-study", Static).update(Text(words))

    def action_pool(self) -> None:
        """Every student's latest set as one, trained like a student's: what the class's
        demonstrations teach together."""
        try:
            students, demos = self.store.submit_pooled()
        except (SubmissionRefused, ClassStoreError) as exc:
            self.notify(f"not pooled: {printable(exc)}", markup=False, severity="warning")
            return
        self.notify(f"pooled {demos} demonstrations of {students} students: queued",
                    markup=False)  # fmt: skip
        self.refresh_class()

    def action_heat(self) -> None:
        table = self.query_one(DataTable)
        rows = self.store.table()
        if isinstance(self.screen, ModalScreen) or not rows:
            return
        row = rows[min(table.cursor_row, len(rows) - 1)]
        if row.submission is None:
            self.notify(f"{printable(row.name)} has handed in no set yet", markup=False)
            return
        self.push_screen(HeatScreen(self.store, row.student, row.name, row.submission))

    def action_scatter(self) -> None:
        if not isinstance(self.screen, ScatterScreen):
            self.push_screen(ScatterScreen())

    def action_names(self) -> None:
        self._toggle("revealed")

    def action_submissions(self) -> None:
        self._toggle("closed")

    def _toggle(self, flag: str) -> None:
        try:
            self.store.set_flag(flag, not self.store.flag(flag))
        except ClassStoreError as exc:
            self.notify(printable(exc), markup=False, severity="error")
        self.refresh_class()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="hfdlab-class-tab", description=__doc__)
    parser.add_argument("--server-pid", type=int, required=True, metavar="PID")
    parser.add_argument("--class-dir", required=True, metavar="DIR")
    parser.add_argument("--save-dir", required=True, metavar="DIR")
    who = parser.add_mutually_exclusive_group(required=True)
    who.add_argument("--student", type=int, metavar="ID")
    who.add_argument("--teacher", action="store_true")
    args = parser.parse_args(argv)

    from hfdlab.sim.maps import parse_map

    from .tab import follow_the_server

    follow_the_server(args.server_pid)
    store = ClassStore(args.class_dir, create=False)
    if args.teacher:
        app: App = TeacherApp(store)
    else:
        if store.student(args.student) is None:
            print(f"hfdlab class tab: no student {args.student}", file=sys.stderr)
            return 2
        os.chdir(args.save_dir)
        room = parse_map(store.get("map"), "the class's map")
        app = StudentApp(store, args.student, room=room, seed=int(store.get("seed")),
                         save_dir=args.save_dir, browser=True)  # fmt: skip
    app.run()
    if isinstance(app, StudentApp):
        app.end_autosave()  # what was not handed in stays for the student's next tab
    return app.return_code or 0


if __name__ == "__main__":
    sys.exit(main())
