"""hfdlab in the terminal: the Textual app that holds the session and its screens.

The app owns what is global: the session model (tui/model.py) that every screen
reads, the keys that work everywhere (help, save, open, quit), the screens it
installs and pushes (the lab first, then training and replay), quitting at once
however much input waits, and the modal screens a key floods. Saving and opening
sessions are its file jobs (tui/file_jobs.py). The first frame draws the room from
the map file alone; a thread worker builds the lab (its free cells need the compiled
fast engine) and warms up numba, and the lab screen says so until it is ready.
Everything the app computes comes from `sim`, `core` and `saves`; the screens wire
keys, workers and widgets.
"""

from __future__ import annotations

import asyncio
import signal
import time
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

from textual import events, work
from textual.app import App
from textual.binding import Binding
from textual.message import Message
from textual.screen import ModalScreen, Screen

from hfdlab.saves.folder import SaveFolder
from hfdlab.sim.maps import Map, MapError
from hfdlab.sim.robot import Action

from . import keys
from . import teleop as teleop_mod
from .autosaver import Autosaver
from .file_jobs import FileJobs
from .lesson_mode import LessonController, LessonEvent
from .messages import (
    AutosaveFailed,
    AutosaveFound,
    AutosaveWritten,
    DeleteDemonstration,
    LabFailed,
    LabReady,
    SaveChecked,
    SessionFailed,
    SessionOpened,
    SessionSaved,
)
from .model import SessionModel
from .safe_text import printable
from .screens.dialogs import ConfirmScreen
from .screens.help import HelpScreen
from .screens.lab import LabScreen
from .screens.replay import ReplayScreen
from .textual_leaks import unpin_styles_caches
from .workers import DaemonExecutor

if TYPE_CHECKING:
    from hfdlab.saves.session import Session
    from hfdlab.sim.lab import Lab

    from .lessons import Chapter, Lesson
    from .screens.training import TrainingScreen

# Wide layout from this size on: the 82 × 31 map beside the 38-column panel, the log
# below. Medium from MEDIUM_HEIGHT rows (a browser window at its default text size is
# about 140 × 34): the map unframed beside the panel, no header. Compact otherwise.
WIDE = (120, 36)
MEDIUM_HEIGHT = 32
QUIT_KEY = "ctrl+q"


class HfdLabApp(App[None]):
    """The lab, training and replay screens over one session model."""

    CSS_PATH = "app.tcss"
    TITLE = "hfdlab"
    ENABLE_COMMAND_PALETTE = False

    BINDINGS = keys.APP_BINDINGS

    def __init__(
        self,
        room: Map | None = None,
        *,
        lab: Lab | None = None,
        seed: int = 0,
        start: tuple[float, float, int] | None = None,
        speed: float = teleop_mod.DEFAULT_SPEED,
        launched: float | None = None,
        session: Session | None = None,
        session_path: str | Path | None = None,
        lesson: Lesson | None = None,
        save_dir: str | Path | None = None,
        browser: bool = False,
        autosave: Path | None = None,
    ):
        """`room` is the map to open (or the lab itself, ready made); `start` the pose
        (x, y, heading bin) of the first demonstration, else a seeded random one. A
        `session` (loaded from `session_path`) is adopted once the lab is ready and
        opens in replay mode; pass its lab as `lab`. With `save_dir` (a served lab),
        sessions are saved and opened in that folder only; `browser` shows the keys
        that a browser leaves to the page (S save, O open, Q quit) in the footer. A
        `lesson` opens lesson mode on its first chapter (L opens the built-in lesson
        otherwise). `autosave` is the folder of the autosaves (tui/autosaver.py); None:
        none."""
        unpin_styles_caches()  # once per process: see tui/textual_leaks.py
        super().__init__()
        if room is None and lab is None:
            raise ValueError("HfdLabApp needs a map or a lab")
        self.model = SessionModel(lab.map if lab is not None else room, seed=seed,
                                  path=session_path)  # fmt: skip
        self.metrics: dict[str, float | list[float]] = {"key_to_motion": []}
        self.error: str | None = None  # why the map was refused, for the command line
        folder = SaveFolder.of(save_dir)
        self.save_dir = folder.root
        self.files = FileJobs(self, folder)  # ctrl+s and ctrl+o (tui/file_jobs.py)
        self.browser = browser
        self._given_lab = lab
        self._start, self._speed = start, speed
        self._launched = time.perf_counter() if launched is None else launched
        self._opening = session
        self._lab_screen: LabScreen | None = None
        self._training: TrainingScreen | None = None
        self.executor = DaemonExecutor()  # where the thread workers run (tui/workers.py)
        self.quitting = False  # ctrl+q was pressed: input is dropped, the app ends
        self._modal_wanted: str | None = None  # the modal screen a key asked for (help, ...)
        self._modal_makers: dict[str, Callable[[], Screen]] = {}
        self._modal_drawing = False  # a change of the modal screen is not on screen yet
        self.autosaver = Autosaver(self, autosave) if autosave is not None else None
        self.lesson: LessonController | None = None
        if lesson is not None:
            self.lesson = LessonController(self, lesson, open_pane=True)

    # -- the screens --------------------------------------------------------------------

    def get_default_screen(self) -> Screen:
        self._lab_screen = LabScreen(self.model, start=self._start, speed=self._speed,
                                     metrics=self.metrics)  # fmt: skip
        return self._lab_screen

    @property
    def lab_screen(self) -> LabScreen:
        """The lab: the bottom of the screen stack, there while the app runs."""
        return self._lab_screen

    # -- quitting: at once, whatever is queued or running ----------------------------------

    def post_message(self, message: Message) -> bool:
        # ctrl+q jumps the queue: behind a flood of keys (thousands from an SSH session's
        # key repeat take seconds to digest) it would wait its turn.
        if isinstance(message, events.Key) and message.key == QUIT_KEY:
            if not self.quitting:
                self.quit_now()
            return True
        return super().post_message(message)

    async def action_quit(self) -> None:
        self.quit_now()

    def quit_now(self, return_code: int = 0) -> None:
        """End the app: write the autosave if a change waits for it, stop the workers that
        can stop, drop the input still queued, and exit; the thread workers that cannot
        stop at once (a compile, a file being read) are daemons and end with the process."""
        if self.quitting:
            return
        self.quitting = True
        if self.autosaver is not None:
            self.autosaver.flush()
        for screen in {*self.screen_stack, self._training} - {None}:
            stop = getattr(screen, "stop_now", None)
            if stop is not None:
                stop()  # a training or re-run stops at its next chunk of episodes
        self.workers.cancel_all()
        self.exit(return_code=return_code)

    def _signalled(self, signum: int) -> None:
        # SIGHUP (the terminal or the SSH connection is gone) or SIGTERM: the autosave
        # keeps the work, and the app ends as ctrl+q ends it.
        self.quit_now(128 + signum)

    def on_load(self) -> None:
        # Before any worker: thread workers in daemon threads, so that quitting never
        # waits for one (a numba compile, a slow file, a training's last chunk).
        loop = asyncio.get_running_loop()
        loop.set_default_executor(self.executor)
        if not self.is_headless:  # a real terminal: it can hang up
            for signum in (signal.SIGHUP, signal.SIGTERM):
                loop.add_signal_handler(signum, self._signalled, signum)

    def on_mount(self) -> None:
        if self.lesson is not None:
            self.lesson.attach()
        self.sub_title = printable(self.model.room.name)
        self._layout_for(self.size.width, self.size.height)
        self.call_after_refresh(self._first_frame_shown)

    def on_ready(self) -> None:
        # After the lab screen is mounted (the app mounts first): it hears the lab.
        self._prepare_lab()
        if self.autosaver is not None:
            self.autosaver.start()

    def _first_frame_shown(self) -> None:
        self.metrics["first_frame"] = time.perf_counter() - self._launched

    def on_resize(self, event: events.Resize) -> None:
        self._layout_for(event.size.width, event.size.height)
        if self.lesson is not None:
            self.lesson.resized()

    def _layout_for(self, width: int, height: int) -> None:
        medium = width >= WIDE[0] and MEDIUM_HEIGHT <= height < WIDE[1]
        compact = not medium and (width < WIDE[0] or height < WIDE[1])
        self.set_class(compact, "compact")
        self.set_class(medium, "medium")
        self.lab_screen.compact = compact

    def open_training(self) -> None:
        """The training screen, made once for the lab and kept (installed), so that
        going back to the lab keeps it and a training running."""
        from .screens.training import TrainingScreen  # imports the learning code

        m = self.model
        screen = self._training
        if screen is not None and screen.lab is not m.lab:  # a session brought another map
            self.uninstall_screen(screen)
            screen = None
        if screen is None:
            screen = self._training = TrainingScreen(m.lab, m.params)
            self.install_screen(screen, "training")
        screen.take_lab([r.demonstration for r in m.demonstrations], m.params, m.results)
        self.push_screen(screen)

    def open_replay(self, session: Session, path: Path | None = None) -> None:
        """Replay mode on `session` (in place of a replay already open)."""
        screen = ReplayScreen(session, path, self.lab_screen.teleop.speed)
        if not screen.tracks and session.results is None:
            self.say("the session holds no demonstrations, episodes or results to replay",
                     title="opened")  # fmt: skip
            return
        if isinstance(self.screen, ReplayScreen):
            self.pop_screen()
        self.push_screen(screen)

    def action_help(self) -> None:
        self.toggle_modal("help", lambda: HelpScreen(self.key_rows()))

    # -- modal screens that a key opens and closes: help, the demonstrations list ----------

    def toggle_modal(self, name: str, make: Callable[[], Screen] | None = None) -> None:
        """Open the modal screen `name` (made by `make`, else as the last time), or close it
        if it is open or about to be. The screen stack follows once the last change has
        been drawn: a flood of the key (each opening or closing redraws the whole
        screen) opens and closes it a few times and leaves it as the last press would."""
        if make is not None:
            self._modal_makers[name] = make
        self._modal_wanted = None if self._modal_wanted == name else name
        self._apply_modal()

    def close_modal(self, name: str) -> None:
        """Close the modal screen `name` (Esc on it, or its last row deleted)."""
        if self._modal_wanted == name:
            self._modal_wanted = None
        self._apply_modal()

    def action_toggle_modal(self, name: str) -> None:
        self.toggle_modal(name)

    def action_close_modal(self, name: str) -> None:
        self.close_modal(name)

    def _apply_modal(self) -> None:
        if self.quitting or self._modal_drawing:
            return  # the change under way calls again once it is on screen
        top = self.screen
        shown = getattr(top, "modal_name", None)
        wanted = self._modal_wanted
        if shown == wanted:
            return
        if shown is None and isinstance(top, ModalScreen):
            self._modal_wanted = None  # a dialog came on top meanwhile: it goes first
            return
        if shown is not None:
            top.dismiss(None)
        if wanted is not None:
            self.push_screen(self._modal_makers[wanted]())
        self._modal_drawing = True
        self.call_after_refresh(self._modal_drawn)

    def _modal_drawn(self) -> None:
        self._modal_drawing = False
        self._apply_modal()  # the key may have been pressed again meanwhile

    def get_key_display(self, binding: Binding) -> str:
        """In a browser, the footer shows the key the browser leaves to the page."""
        if self.browser and binding.action in keys.BROWSER_KEYS:
            return keys.BROWSER_KEYS[binding.action]
        return super().get_key_display(binding)

    def action_ask_quit(self) -> None:
        """Q quits after a yes: one shifted letter (or caps lock) is easy to hit."""
        if isinstance(self.screen, ModalScreen):
            return
        question = "Quit hfdlab? What is not saved (S) is lost."
        self.push_screen(ConfirmScreen(question, "quit", "stay"),
                         lambda yes: self.quit_now() if yes else None)  # fmt: skip

    def key_rows(self) -> list[tuple[str, str]]:
        """The lab's keys and the app's, for the help screen."""
        return keys.key_rows()

    # -- preparing the lab (a thread: numba compiles or loads its cache) -------------------

    @work(thread=True, exclusive=True, group="lab")
    def _prepare_lab(self) -> None:
        started = time.perf_counter()
        try:
            from hfdlab.sim import engine
            from hfdlab.sim.lab import Lab
            from hfdlab.sim.physics import PhysicsEngine
            from hfdlab.sim.rng import seed_state

            lab = self._given_lab or Lab.from_map(self.model.room)
            # Compile (or load from numba's cache) every compiled function the app calls.
            x, y, k = engine.random_start(lab.world, seed_state(0))
            engine.step(lab.world, x, y, k, int(Action.FORWARD))
            engine.state_index(lab.world, x, y, k)
            physics = PhysicsEngine(lab)
        except MapError as exc:
            self.post_message(LabFailed(str(exc)))
            return
        self.post_message(LabReady(lab, physics, time.perf_counter() - started))

    def on_lab_failed(self, message: LabFailed) -> None:
        self.error = message.error
        self.exit(return_code=2)

    def on_lab_ready(self, message: LabReady) -> None:
        self.metrics["lab_ready"] = time.perf_counter() - self._launched
        self.model.set_lab(message.lab, message.physics)
        self.metrics["lab_worker"] = message.seconds
        if self._opening is not None:
            session, self._opening = self._opening, None
            self.adopt_session(session, self.model.path)
            self.open_replay(session, self.model.path)
            return
        self.lab_screen.begin()
        if self.lesson is not None:
            self.lesson.lab_ready()
        if self.autosaver is not None:
            self.autosaver.offer()

    def on_autosave_written(self, message: AutosaveWritten) -> None:
        self.autosaver.written(message)

    def on_autosave_failed(self, message: AutosaveFailed) -> None:
        self.autosaver.failed(message)

    def on_autosave_found(self, message: AutosaveFound) -> None:
        self.autosaver.found(message)

    def end_autosave(self) -> Path | None:
        """Once the app has ended: write what is unsaved and keep the autosave if anything
        is (its path), else remove it."""
        return self.autosaver.close() if self.autosaver is not None else None

    @property
    def ready(self) -> bool:
        return self.model.ready

    @property
    def settled(self) -> bool:
        """Ready, not moving, and no worker running: what tests and snapshots wait for."""
        return (self.lab_screen.settled and not self._modal_drawing
                and not (self.autosaver is not None and self.autosaver.busy)
                and not any(w.is_running for w in self.workers))  # fmt: skip

    # -- what the screens post up ----------------------------------------------------------

    def on_delete_demonstration(self, message: DeleteDemonstration) -> None:
        self.model.delete_demonstration(message.number)

    def on_training_screen_results_ready(self, message) -> None:
        self.model.set_results(message.results)

    def on_policy_view_greedy_ran(self, message) -> None:
        self.model.set_greedy(message.poses)

    def check_action(self, action: str, parameters: tuple[object, ...]) -> bool | None:
        """Keys that make no sense now are greyed out in the footer and do nothing."""
        if action in ("quit", "ask_quit", "toggle_modal", "close_modal"):
            return True
        if action in ("save_session", "open_session"):
            return self.files.key_state(action)
        if action in ("lesson", "chapter", "lesson_scroll"):
            return self._lesson_keys(action)
        if self.screen is not self.lab_screen:  # the other screens have their own keys
            return False
        if action == "help":
            return True
        return True if self.ready else None  # Textual's own (ctrl+c's reminder)

    # -- the lesson (tui/lesson_mode.py): its pane on every screen ----------------------------

    async def on_event(self, event: events.Event) -> None:
        if self.quitting and isinstance(event, events.InputEvent):
            return  # keys and clicks still queued when ctrl+q came
        # Every key, before any binding takes it: the lesson may be waiting for it.
        lesson = self.lesson
        if (isinstance(event, events.Key) and not event.is_forwarded and lesson is not None
                and not isinstance(self.screen, ModalScreen)):  # fmt: skip
            lesson.key(event.key)
        await super().on_event(event)

    def action_lesson(self) -> None:
        if self.lesson is None:
            from .lessons import load_lesson

            self.lesson = LessonController(self, load_lesson())
            self.lesson.attach()
        self.lesson.toggle()

    def action_lesson_scroll(self, step: int) -> None:
        if self.lesson is not None:
            self.lesson.scroll(step)

    def action_chapter(self, step: int) -> None:
        if self.lesson is None:
            self.action_lesson()
            return
        self.lesson.step(step)

    def _lesson_keys(self, action: str) -> bool | None:
        from textual.widgets import Input

        if isinstance(self.screen, ModalScreen) or isinstance(self.focused, Input):
            return False  # a dialog or a value being typed has the keys
        if not self.ready:
            return None
        # PgDn and PgUp ({ and }) are the screen's while no lesson is shown.
        return action == "lesson" or (self.lesson is not None and self.lesson.pane_open)

    def on_lesson_event(self, message: LessonEvent) -> None:
        if self.lesson is not None:
            self.lesson.event(message)

    def on_inspector_screen_stepped(self, message) -> None:
        if self.lesson is not None:
            self.lesson.event(LessonEvent("steps", message.steps))
            if message.h_decided:
                self.lesson.event(LessonEvent("h-decided", message.h_decided))

    def show_for_lesson(self, chapter: Chapter) -> None:
        """The screen and view a chapter asks for: the lab (its map, heat map, sonar or H
        inspector) or the training screen (the inspector, a figure, the policy, where H
        decides)."""
        while len(self.screen_stack) > 1 and not (
            chapter.screen == "training" and self.screen is self._training
        ):
            self.pop_screen()
        if chapter.screen == "lab":
            self.lab_screen.show_view(chapter.show)
            return
        if self.screen is not self._training:
            self.open_training()
        self._training.show_view(chapter.show, chapter.algorithm)

    # -- saved sessions: ctrl+s saves, ctrl+o opens (tui/file_jobs.py) --------------------

    @property
    def session_busy(self) -> bool:
        """Saving or opening in a worker: ctrl+s and ctrl+o wait."""
        return self.files.busy

    def action_save_session(self) -> None:
        self.files.ask_save()

    def action_open_session(self) -> None:
        self.files.ask_open()

    def on_save_checked(self, message: SaveChecked) -> None:
        self.files.checked(message)

    def on_session_saved(self, message: SessionSaved) -> None:
        self.files.saved(message)

    def on_session_opened(self, message: SessionOpened) -> None:
        self.files.opened(message)

    def on_session_failed(self, message: SessionFailed) -> None:
        self.files.failed(message)

    def say(self, message: str, **kwargs) -> None:
        """A notification of text that may quote a user or a file: never read as markup,
        its control characters shown as escapes."""
        self.notify(printable(message), markup=False, **kwargs)

    def adopt_session(self, session: Session, path: Path | None = None) -> None:
        """Make a session the app's own: its lab, demonstrations, parameters, seed, results
        and greedy run replace what the model held (the lab screen follows)."""
        self.model.adopt(session, path)
        self.sub_title = printable(self.model.room.name)
