"""The app's file jobs: ctrl+s saves the session, ctrl+o opens a session file or a Minari
dataset (``minari:DATASET_ID``).

A dialog asks for the path; :class:`hfdlab.saves.folder.SaveFolder` says which file it
names (in a served lab: only inside its save folder). The file system is touched only
in thread workers (a stat or a read may hang on a network folder), one job at a time:
ctrl+s and ctrl+o wait until the job answers or SESSION_TIMEOUT passes, and an answer
that comes later is only noted in the log. Whatever goes wrong is one line, as a
notification and in the lab's log, and the session in the app is as it was.
"""

from __future__ import annotations

import time
from dataclasses import replace
from functools import partial
from pathlib import Path
from typing import TYPE_CHECKING

from textual.screen import ModalScreen

from hfdlab.saves.folder import PathRefused, SaveFolder

from .messages import SaveChecked, SessionFailed, SessionOpened, SessionSaved
from .screens.dialogs import ConfirmScreen, PathScreen
from .screens.replay import ReplayScreen

if TYPE_CHECKING:
    from hfdlab.core.params import Experiment
    from hfdlab.saves.session import Session

    from .app import HfdLabApp

SESSION_TIMEOUT = 20.0  # seconds a file job may take before the app gives up waiting
SAVE_HINT = "The lab, the demonstrations and any results; a .hfd file."
OPEN_HINT = ("A .hfd file, or minari:DATASET_ID for a Minari dataset's demonstrations "
             "($MINARI_DATASETS_PATH or ~/.minari/datasets): it replaces the session in the "
             "lab (save it first).")  # fmt: skip
SERVED_HINT = " Only in this lab's save folder on the server."


class FileJobs:
    """Saving and opening the sessions of `app`, in `folder`."""

    def __init__(self, app: HfdLabApp, folder: SaveFolder):
        self.app, self.folder = app, folder
        self.busy = False  # a job is saving or opening in a worker
        self._job = 0  # the number of the job last started (see _begin)

    def _hint(self, hint: str) -> str:
        return hint if self.folder.root is None else hint + SERVED_HINT

    def _file(self, answer: str, doing: str) -> Path | None:
        """The file a dialog's answer names, or None, and one line, for one refused."""
        try:
            return self.folder.file(answer, saving=doing == "save")
        except PathRefused as exc:
            self.fail(str(exc), doing)
            return None

    def _run(self, work, *args) -> None:
        self.app.run_worker(partial(work, *args), thread=True, group="session")

    # -- ctrl+s ---------------------------------------------------------------------------

    def ask_save(self) -> None:
        default = self.folder.default(self.app.model.path)
        self.app.push_screen(PathScreen("Save the session to", default, self._hint(SAVE_HINT)),
                             self._save_to)  # fmt: skip

    def _save_to(self, answer: str | None) -> None:
        if answer is None:
            return
        path = self._file(answer, "save")
        if path is not None:
            self._run(self._check_target, self._begin("save"), path)

    def _check_target(self, job: int, path: Path) -> None:
        """In a worker (a stat may hang on a network folder): can `path` take the file?"""
        from hfdlab.core.results import TargetError, check_target

        try:
            check_target(path)
        except TargetError as exc:
            self._refused(job, "save", str(exc))
            return
        except OSError as exc:  # the file system's own error, say where
            self._refused(job, "save", _cannot_write(path, exc))
            return
        self.app.post_message(SaveChecked(path, path.exists(), job))

    def checked(self, message: SaveChecked) -> None:
        shown = self.folder.shown(message.path)
        if not self._answered(message.job, f"checked {shown}"):
            return
        path = message.path
        if message.exists:
            self.app.push_screen(ConfirmScreen(f"{shown} exists. Overwrite it?", "overwrite",
                                               "keep it"),
                                 lambda yes: self._save(path) if yes else None)  # fmt: skip
        else:
            self._save(path)

    def _save(self, path: Path) -> None:
        session, note = self.app.model.current_session()
        self._run(self._write, self._begin("save"), session, path, note)

    def _write(self, job: int, session: Session, path: Path, note: str) -> None:
        """In a worker: the session to `path`."""
        from hfdlab.saves.session import UnsavableSession, save_session

        started = time.perf_counter()
        try:
            save_session(path, session)
        except UnsavableSession as exc:  # one line naming the file already
            self._refused(job, "save", str(exc))
            return
        except OSError as exc:
            self._refused(job, "save", _cannot_write(path, exc))
            return
        self.app.post_message(SessionSaved(path, path.stat().st_size,
                                           time.perf_counter() - started, note, job))  # fmt: skip

    def saved(self, message: SessionSaved) -> None:
        shown = self.folder.shown(message.path)
        if not self._answered(message.job, f"saved the session to {shown}"):
            return
        m = self.app.model
        m.saved_to(message.path)
        what = f"{len(m.demonstrations)} demonstrations" if not m.results else "results"
        note = f"; {message.note}" if message.note else ""
        self.app.lab_screen.write_log(f"saved the session to {shown} ({message.size / 1e6:.2f} "
                                      f"MB, {message.seconds:.2f} s){note}")  # fmt: skip
        self.app.say(f"{message.path.name}: {what} saved{note}", title="saved")

    # -- ctrl+o ---------------------------------------------------------------------------

    def ask_open(self) -> None:
        default = self.folder.default(self.app.model.path)
        self.app.push_screen(PathScreen("Open a session file or dataset", default,
                                        self._hint(OPEN_HINT)),
                             self._open_from)  # fmt: skip

    def _open_from(self, answer: str | None) -> None:
        from hfdlab.saves.sources import MINARI

        if answer is None:
            return
        # A dataset (the server's own, in a served lab: its id names no path) is read as
        # it is; a file only where the save folder allows.
        if answer.startswith(MINARI):
            spec = shown = answer
        else:
            path = self._file(answer, "open")
            if path is None:
                return
            spec, shown = str(path), self.folder.shown(path)
        # A dataset brings demonstrations only: the app's protocol, seed and parameters stay.
        m = self.app.model
        experiment = replace(m.current_session()[0].experiment, seed=m.seed, params=m.params)
        job = self._begin("open")
        self.app.lab_screen.write_log(f"opening {shown} …")
        self._run(self._read, job, spec, experiment)

    def _read(self, job: int, spec: str, experiment: Experiment) -> None:
        """In a worker: the session (or dataset) `spec`, checked as replay mode needs it."""
        from hfdlab.saves.container import SessionError
        from hfdlab.saves.minari import DatasetError
        from hfdlab.saves.replay import tracks
        from hfdlab.saves.sources import MINARI, session_from

        started = time.perf_counter()
        try:
            session = session_from(spec, experiment)
            tracks(session)  # what replay mode will need: a failure is one line here
        except (SessionError, DatasetError) as exc:
            self._refused(job, "open", str(exc))
            return
        except Exception as exc:  # a hole in the checks: say so, and lose nothing
            self._refused(job, "open", f"{spec}: cannot be read ({type(exc).__name__}: {exc})")
            return
        path = None if spec.startswith(MINARI) else Path(spec)
        self.app.post_message(SessionOpened(session, path, time.perf_counter() - started, spec,
                                            job))  # fmt: skip

    def opened(self, message: SessionOpened) -> None:
        if message.path is None:
            what = f"{message.name}: {len(message.session.demonstrations)} demonstrations"
        else:
            what = self.folder.shown(message.path)
        if not self._answered(message.job, f"opened {what}; not taken, too late"):
            return
        self.app.adopt_session(message.session, message.path)
        self.app.lab_screen.write_log(f"opened {what} in {message.seconds:.2f} s")
        self.app.open_replay(message.session, message.path or message.name)

    # -- a job's answer, failure or silence -------------------------------------------------

    def _refused(self, job: int, doing: str, error: str) -> None:
        """In a worker: `job` failed, for the one line `error`."""
        self.app.post_message(SessionFailed(error, doing, job))

    def failed(self, message: SessionFailed) -> None:
        title = "cannot save" if message.doing == "save" else "cannot open"
        if self._answered(message.job, f"{title}: {message.error}"):
            self.fail(message.error, message.doing)

    def fail(self, error: str, doing: str) -> None:
        """One line, as a notification and in the log; the session in the app is as it was."""
        title = "cannot save" if doing == "save" else "cannot open"
        self.app.say(error, title=title, severity="error", timeout=10)
        self.app.lab_screen.write_log(f"{title}: {error}")

    def _begin(self, doing: str) -> int:
        """A job starts: ctrl+s and ctrl+o wait until it answers or times out."""
        self._job += 1
        self.busy = True
        self.app.set_timer(SESSION_TIMEOUT, partial(self._timed_out, self._job, doing))
        self.app.refresh_bindings()
        return self._job

    def _answered(self, job: int, late: str) -> bool:
        """Whether the answer of `job` is the one awaited (the busy state ends); a late
        one is only noted in the log."""
        if job != self._job or not self.busy:
            self.app.lab_screen.write_log(f"(late answer, after {SESSION_TIMEOUT:g} s) {late}")
            return False
        self.busy = False
        self.app.refresh_bindings()
        return True

    def _timed_out(self, job: int, doing: str) -> None:
        if job != self._job or not self.busy:
            return
        self.busy = False
        self._job += 1  # its answer, if it ever comes, is late
        self.fail(f"no answer from the file system after {SESSION_TIMEOUT:g} s "
                  f"(a slow or hung network folder?); gave up waiting", doing)  # fmt: skip
        self.app.refresh_bindings()

    # -- when ctrl+s and ctrl+o work ----------------------------------------------------------

    def key_state(self, action: str) -> bool | None:
        """ctrl+s and ctrl+o work in the lab and in replay mode; ctrl+s also on the other
        full screens (training, once it is not running), never under a dialog. None: not
        now (greyed out in the footer)."""
        app = self.app
        top = app.screen
        if isinstance(top, ModalScreen):
            return False
        if not (top is app.lab_screen or isinstance(top, ReplayScreen)):
            if action == "open_session":
                return False  # the screen would keep working on the old lab
            if getattr(top, "running", False):
                return None
        if not app.ready or self.busy or app.lab_screen.teacher_loading:
            return None
        if action == "open_session" and any(
            w.group == "training" and w.is_running for w in app.workers
        ):
            return None  # its results would land in the session opened
        return True


def _cannot_write(path: Path, exc: OSError) -> str:
    return f"{path}: cannot write ({exc.strerror or exc})"
