"""Lesson mode: the app's lesson, its pane on whichever screen is on view, and what the
lesson notices.

The app holds one :class:`LessonController`. It keeps a :class:`LessonState`, mounts a
:class:`LessonPane` on every full screen the app shows while the pane is open (beside
the map from 120 columns on, over the lower part of the screen below that), opens the
screen and view that a chapter asks for, and hears what happens: the session model's
changes (parameters, demonstrations, the heuristic, results), the keys (from the app),
and what the screens post as :class:`LessonEvent` (a back-off, an inspector step, a
cell selected).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

from textual.message import Message
from textual.screen import ModalScreen, Screen

from .keys import lesson_key_values
from .lesson_state import LessonState, live_values
from .lessons import Lesson
from .messages import (
    DemonstrationsChanged,
    HeuristicChanged,
    ModelChanged,
    ParamsChanged,
    ResultsChanged,
    SessionAdopted,
)
from .widgets.lesson_pane import LessonPane

if TYPE_CHECKING:
    from .app import HfdLabApp

BESIDE = 120  # columns from which the pane sits beside the map, not over it
BESIDE_SCREENS = {"LabScreen", "TrainingScreen", "InspectorScreen"}

@dataclass
class LessonEvent(Message):
    """Something a lesson may be waiting for, posted up by a screen: "backoff",
    "steps", "h-decided" (`count` of them) or "cell"; or "moved": the robot moved, the
    live values have changed."""

    what: str
    count: int = 1


def lesson_takes(app, key: str) -> bool:
    """Whether the lesson takes `key` now (its pane is open: PgDn and PgUp turn the
    chapters), so that a screen's key hint does not offer it for something else."""
    from .keys import LESSON_BINDINGS

    lesson = getattr(app, "lesson", None)
    if lesson is None or not lesson.pane_open:
        return False
    return any(key in b.key.split(",") for b in LESSON_BINDINGS)


class LessonController:
    """The lesson of one app."""

    def __init__(self, app: HfdLabApp, lesson: Lesson, open_pane: bool = False):
        self.app = app
        self.state = LessonState(lesson)
        self.pane_open = open_pane
        self.started = False  # chapter 1 opened (its screen shown) once the lab is ready

    @property
    def lesson(self) -> Lesson:
        return self.state.lesson

    # -- the app calls these ------------------------------------------------------------

    def attach(self) -> None:
        """Hear the model and the screen changes (the app has mounted)."""
        self.app.model.subscribe(self._model_changed)
        self.app.screen_change_signal.subscribe(self.app, self._screen_changed)

    def lab_ready(self) -> None:
        """The lab is ready: the first chapter (and its screen), if the pane is open."""
        if not self.started and self.pane_open:
            self.go_to(0)

    def toggle(self) -> None:
        self.pane_open = not self.pane_open
        if self.pane_open and not self.started and self.app.model.ready:
            self.go_to(self.state.chapter_index)
        self._place()

    def step(self, by: int) -> None:
        """The next or previous chapter, with its screen and view."""
        if not self.pane_open:
            self.pane_open = True
        index = self.state.chapter_index + by
        if 0 <= index < len(self.lesson.chapters):
            self.go_to(index)
        else:
            self._place()

    def go_to(self, index: int) -> None:
        self.started = True
        chapter = self.state.open(index, self.values())
        self.app.show_for_lesson(chapter)
        self._place()

    def scroll(self, by: int) -> None:
        """The pane on view a page down (1) or up (-1)."""
        for pane in self.app.screen.query(LessonPane):
            pane.scroll_page(by)

    def key(self, key: str) -> None:
        self._happened("key", key=key)

    def event(self, event: LessonEvent) -> None:
        if event.what == "moved":
            self.refresh()
        else:
            self._happened(event.what, count=event.count)

    def refresh(self) -> None:
        """New live values (the robot moved, a heuristic arrived): redraw the pane."""
        self.state.update(self.values())
        self._show()

    def values(self) -> dict[str, str]:
        app = self.app
        m = app.model
        pose = None
        screen = app.lab_screen
        if m.ready and screen is not None:
            pose = screen.robot_pose()
        exp = m.results.experiment if m.results is not None else None
        training = getattr(app, "_training", None)
        if exp is None and training is not None:
            exp = training.experiment or training.base
        values = live_values(m.params, m.lab, coverage=m.coverage,
                             demonstrations=[r.demonstration for r in m.demonstrations],
                             pose=pose, h=m.h, results=m.results,
                             episodes=exp.episodes if exp else 500,
                             sessions=exp.sessions if exp else 10, seed=m.seed)  # fmt: skip
        # {key:name}: the keys of this app, the letters where a browser keeps the F-keys.
        values.update(lesson_key_values(getattr(app, "browser", False)))
        return values

    # -- what the model and the screens say -----------------------------------------------

    def _model_changed(self, change: ModelChanged) -> None:
        match change:
            case ParamsChanged():
                self._happened("param", params=self.app.model.params)
            case DemonstrationsChanged(added=added) if added:
                self._happened("demonstration", count=len(added))
            case ResultsChanged():
                self._happened("training")
            case HeuristicChanged() | SessionAdopted():
                self.refresh()
            case _:
                self.refresh()

    def _happened(self, what: str, *, key: str = "", params=None, count: int = 1) -> None:
        if self.started and self.state.happened(what, self.values(), key=key, params=params,
                                                count=count):  # fmt: skip
            self.app.bell()
        self._show()

    # -- the pane ----------------------------------------------------------------------

    def _screen_changed(self, screen: Screen) -> None:
        self._place()

    def _place(self) -> None:
        """The pane on the screen on view (if open and the screen is a full one), none on
        the others; the app's classes say whether it is beside the map or over it."""
        app = self.app
        screen = app.screen
        # Beside the map on the screens laid out for it (by name: the training screens
        # import the learning code, which the first frame must not wait for); over the
        # top of the others (replay mode keeps its list of tracks on the right).
        laid_out = type(screen).__name__ in BESIDE_SCREENS
        beside = app.size.width >= BESIDE and not app.has_class("compact") and laid_out
        full = not isinstance(screen, ModalScreen)
        app.set_class(self.pane_open and beside and full, "lesson-beside")
        app.set_class(self.pane_open and not beside and full, "lesson-over")
        for other in app.screen_stack:
            for pane in other.query(LessonPane):
                if other is not screen or not self.pane_open:
                    pane.remove()
        if self.pane_open and full:
            panes = screen.query(LessonPane)
            pane = panes.first() if panes else None
            if pane is None:
                pane = LessonPane()
                screen.mount(pane)
            pane.set_class(not beside, "-narrow")
            # Beside the map: from under the header to above the footer.
            pane.styles.height = max(app.size.height - 2, 5) if beside else None
            self._show()

    def _show(self) -> None:
        if not self.pane_open:
            return
        for pane in self.app.screen.query(LessonPane):
            pane.show(self.state)

    def resized(self) -> None:
        # After the app has taken its new size and classes.
        self.app.call_after_refresh(self._place)
