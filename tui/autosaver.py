"""The app's autosave (:mod:`hfdlab.saves.autosave`), kept up to date from the session
model, and the offer to restore one at the next start.

Every change that a class would hate to lose (a demonstration recorded or deleted, a
parameter, a training's results, a greedy run) is written within AUTOSAVE_DELAY
seconds, in one worker, once however many changes came (a flood of τ keys writes
once). The log says once where the file is. Saving the session with ctrl+s (or
opening a file) leaves nothing unsaved, and the autosave goes; at the end the app
writes the latest changes, and keeps the file only if something is unsaved (a crash,
SIGHUP, SIGTERM, or ctrl+q without ctrl+s), so that the next start offers it (`offer`).
"""

from __future__ import annotations

import time
from functools import partial
from pathlib import Path
from typing import TYPE_CHECKING

from hfdlab.saves.autosave import Autosave, Orphan, orphans

from .messages import (
    AutosaveFailed,
    AutosaveFound,
    AutosaveWritten,
    DemonstrationsChanged,
    GreedyChanged,
    ModelChanged,
    ParamsChanged,
    PathChanged,
    ResultsChanged,
    SessionAdopted,
)
from .workers import Latest

if TYPE_CHECKING:
    from textual.timer import Timer

    from hfdlab.saves.session import Session

    from .app import HfdLabApp

AUTOSAVE_DELAY = 1.0  # seconds from a change to its autosave (more changes meanwhile: once)


class Autosaver:
    """Writes the app's session to its autosave file as it changes."""

    def __init__(self, app: HfdLabApp, folder: Path):
        self.app, self.model, self.folder = app, app.model, folder
        self.autosave: Autosave | None = None
        self.generation = 0  # changes so far; the autosave on disk is of some generation
        self.unsaved = False  # something the user has not saved with ctrl+s
        self.restored: Orphan | None = None  # removed once this app's autosave is written
        self.error = ""  # why the last write failed, if it did
        self._announced = False
        self._restoring = False  # the next session adopted is an autosave's
        self._timer: Timer | None = None
        self._writer = Latest(app, self._write, "autosave")
        self._waiting: list[Orphan] = []  # older autosaves still to offer, locked meanwhile

    def start(self) -> None:
        """Claim this app's autosave file and follow the model."""
        try:
            self.autosave = Autosave(self.folder)
        except OSError as exc:
            self._failed(f"cannot autosave in {self.folder} ({exc.strerror or exc})")
            return
        self.model.subscribe(self.changed)

    @property
    def path(self) -> Path | None:
        return self.autosave.path if self.autosave is not None else None

    @property
    def busy(self) -> bool:
        """A change waits for its autosave, or one is being written."""
        return self._timer is not None or self._writer.busy

    # -- what the model announces -------------------------------------------------------------

    def changed(self, change: ModelChanged) -> None:
        match change:
            case DemonstrationsChanged() | ParamsChanged() | ResultsChanged() | GreedyChanged():
                self.unsaved = True
                self._later()
            case PathChanged() | SessionAdopted():  # saved, or opened from a file
                self.unsaved = self._restoring and isinstance(change, SessionAdopted)
                self._restoring = False
                self.generation += 1
                if self.unsaved:
                    self._later()
                elif self.autosave is not None:
                    self.autosave.remove(self.generation)

    def restoring(self, orphan: Orphan) -> None:
        """The session about to be adopted comes from `orphan`: it is unsaved work, and the
        orphan goes once this app's own autosave holds it."""
        self.restored, self._restoring = orphan, True

    def _later(self) -> None:
        self.generation += 1
        if self._timer is None and self.autosave is not None:
            self._timer = self.app.set_timer(AUTOSAVE_DELAY, self._due)

    def _due(self) -> None:
        self._timer = None
        if self.unsaved and self.autosave is not None:
            self._writer.request(self.model.autosave_session(), self.generation)

    # -- writing ----------------------------------------------------------------------------------

    def _write(self, session: Session, generation: int) -> None:
        """In a worker (see `_writer`)."""
        try:
            self.autosave.write(session, generation)
        except OSError as exc:  # a SessionError too: a session the limits refuse
            self.app.post_message(AutosaveFailed(str(exc)))
            return
        self.app.post_message(AutosaveWritten(self.autosave.path, generation))

    def written(self, message: AutosaveWritten) -> None:
        """On the main thread: an autosave reached the disk."""
        self.error = ""
        if not self._announced:
            self._announced = True
            self.app.lab_screen.write_log(
                f"autosaving this session to {message.path}: if hfdlab ends before you save "
                f"it (ctrl+s), the next start offers to restore it")  # fmt: skip
        if self.restored is not None:
            self.restored.discard()
            self.restored = None

    def failed(self, message: AutosaveFailed) -> None:
        self._failed(f"cannot autosave: {message.error}")

    def _failed(self, error: str) -> None:
        if error != self.error:  # said once, not at every change
            self.error = error
            self.app.say(error, title="autosave", severity="warning", timeout=10)
            self.app.lab_screen.write_log(error)

    def flush(self) -> None:
        """Write what is unsaved now, on this thread (the app is ending or signalled)."""
        if self._timer is not None:
            self._timer.stop()
            self._timer = None
        if not self.unsaved or self.autosave is None or self.autosave.written >= self.generation:
            return
        try:
            self.autosave.write(self.model.autosave_session(), self.generation)
        except OSError as exc:
            self.error = f"cannot autosave: {exc}"

    # -- the next start: an autosave left by an app that is gone ---------------------------------

    def offer(self) -> None:
        """Look for autosaves whose app has ended and offer them, newest first: each is
        read in a worker; one that cannot be read is named (with why) and left where it
        is, and the next is read, so that a damaged newest one never hides an older one."""
        found = orphans(self.folder)
        if found:
            self._next_offer(found)

    def _next_offer(self, waiting: list[Orphan]) -> None:
        """Read the next of `waiting` (all locked by this app) in a worker."""
        self._waiting = waiting
        self.app.run_worker(partial(self._read, list(waiting)), thread=True,
                            group="autosave-read")  # fmt: skip

    def _read(self, waiting: list[Orphan]) -> None:
        """In a worker: the autosaves in turn, checked as any session file is, up to the
        first that can be read; each that cannot is reported on the way."""
        from hfdlab.saves.replay import tracks
        from hfdlab.saves.session import load_session

        for n, orphan in enumerate(waiting):
            others = len(waiting) - n - 1
            try:
                session = load_session(orphan.path)
                tracks(session)
            except Exception as exc:  # a SessionError, or a hole in the checks: one line
                self.app.post_message(AutosaveFound(orphan, None, others, str(exc)))
                continue
            self.app.post_message(AutosaveFound(orphan, session, others))
            return

    def found(self, message: AutosaveFound) -> None:
        """On the main thread: say why one cannot be read, or ask what to do with it."""
        from .screens.dialogs import RestoreScreen

        orphan, session, log = message.orphan, message.session, self.app.lab_screen.write_log
        self._waiting = [o for o in self._waiting if o is not orphan]
        if session is None:
            orphan.release()
            error = f"the autosave {orphan.path} cannot be read ({message.error})"
            log(f"{error}; it is left where it is")
            self.app.say(f"{error}; it is left where it is", title="autosave",
                         severity="warning", timeout=10)  # fmt: skip
            return
        when = time.strftime("%a %d %b %H:%M", time.localtime(orphan.modified))
        demos = len(session.demonstrations)
        what = (f"{session.lab.map.name}: {demos} demonstration{'s' if demos != 1 else ''}"
                f"{', with results' if session.results is not None else ''}")  # fmt: skip
        more = (f"\n({message.others} older autosave{'s' if message.others != 1 else ''} "
                f"in {self.folder}: offered next, or at the next start if you restore "
                f"this one.)" if message.others else "")  # fmt: skip
        question = (f"hfdlab found work that was not saved, from a session that ended on "
                    f"{when} without ctrl+s (a crash, a closed terminal, a lost connection):"
                    f"\n{what}\n{orphan.path}{more}\nRestore it?")  # fmt: skip

        def answer(choice: str | None) -> None:
            if choice == "restore":
                self.restoring(orphan)
                self.app.adopt_session(session, None)
                log(f"restored the autosave {orphan.path}")
                self._release_waiting()  # one session at a time: the rest, at the next start
                return
            if choice == "discard":
                orphan.discard()
                log(f"deleted the autosave {orphan.path}; a fresh session")
            else:
                orphan.release()
                log(f"the autosave {orphan.path} is kept: the next start offers it again")
            if self._waiting:
                self._next_offer(self._waiting)

        self.app.push_screen(RestoreScreen(question), answer)

    def _release_waiting(self) -> None:
        """Leave the autosaves not yet offered for a later start."""
        for other in self._waiting:
            other.release()
        self._waiting = []

    def close(self) -> Path | None:
        """The app has ended: write what is unsaved, keep the file if anything is (its path
        is returned) or remove it, and let the lock go."""
        self._release_waiting()
        if self.autosave is None:
            return None
        self.flush()
        keep = self.unsaved and self.autosave.exists
        self.autosave.close(keep)
        if self.restored is not None:  # not written yet: the orphan stays for next time
            self.restored.release()
        return self.autosave.path if keep else None
