"""Messages that workers and screens post up to the app, and the changes the session
model announces to its subscribers: small dataclasses."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from textual.message import Message

if TYPE_CHECKING:  # the lab needs numba; this module must stay light to import
    from hfdlab.core.demonstrations import Demonstration
    from hfdlab.core.experiment import Results
    from hfdlab.core.params import Params
    from hfdlab.saves.autosave import Orphan
    from hfdlab.saves.session import Session
    from hfdlab.sim.lab import Lab
    from hfdlab.sim.physics import PhysicsEngine

    from .model import Recorded


@dataclass
class LabReady(Message):
    """The lab is prepared and its compiled engine warmed up (in `seconds`)."""

    lab: Lab
    physics: PhysicsEngine
    seconds: float


@dataclass
class LabFailed(Message):
    """The map could not be made into a lab; `error` is one line naming the file."""

    error: str


@dataclass
class HeuristicReady(Message):
    """H spread from `pairs_count` demonstrated pairs with `params`, and its coverage."""

    h: np.ndarray
    coverage: float
    params: Params
    pairs_count: int

    def can_replace(self, message: Message) -> bool:
        return isinstance(message, HeuristicReady)


@dataclass
class TeacherReady(Message):
    """The scripted teacher's demonstrations: the default set of the teacher stream,
    as `hfdlab train` and the training screen draw it, and where it came from."""

    demonstrations: list[Demonstration]
    seed: int
    description: str = ""  # which set of the stream, and its coverage


@dataclass
class DeleteDemonstration(Message):
    """The user asked to delete the recorded demonstration with this number."""

    number: int


@dataclass
class SessionSaved(Message):
    """A session was written to `path` (`size` bytes) in `seconds`."""

    path: Path
    size: int
    seconds: float
    note: str = ""  # anything the user should know about what the file holds
    job: int = 0  # the app's number of the file job (tui/file_jobs.py)


@dataclass
class SaveChecked(Message):
    """A save target was checked and can take the file; `exists`: it replaces one."""

    path: Path
    exists: bool
    job: int = 0


@dataclass
class SessionOpened(Message):
    """A session file (or a Minari dataset, `path` None) was read and checked (in
    `seconds`); nothing has changed yet. `name` is what the user typed."""

    session: Session
    path: Path | None
    seconds: float
    name: str = ""
    job: int = 0


@dataclass
class AutosaveWritten(Message):
    """The session's autosave (of this `generation` of changes) is on disk at `path`."""

    path: Path
    generation: int


@dataclass
class AutosaveFailed(Message):
    """The autosave could not be written; `error` is one line naming the file."""

    error: str


@dataclass
class AutosaveFound(Message):
    """An autosave left by an app that is gone, read and checked: `session` restores it
    (None: it cannot be read, `error` says why); `others` more are kept in its folder."""

    orphan: Orphan
    session: Session | None
    others: int
    error: str = ""


@dataclass
class SessionFailed(Message):
    """Saving or opening a session failed; `error` is one line naming the file."""

    error: str
    doing: str  # "save" | "open"
    job: int = 0


# -- what the session model announces (tui/model.py): not Textual messages, but the
# records that SessionModel.subscribe's callbacks receive, on the main thread, once
# the model has changed. --------------------------------------------------------------


@dataclass(frozen=True)
class ModelChanged:
    """Something in the session model changed; the subclasses say what."""


@dataclass(frozen=True)
class LabChanged(ModelChanged):
    """The lab and its physics engine are ready (`model.lab`, `model.physics`)."""


@dataclass(frozen=True)
class SessionAdopted(ModelChanged):
    """A session replaced everything the model held; `new_room`: its lab is another
    room than before (a new `model.lab` and `model.physics`)."""

    new_room: bool


@dataclass(frozen=True)
class DemonstrationsChanged(ModelChanged):
    """Demonstrations were recorded (`added`) or deleted (`removed`)."""

    added: tuple[Recorded, ...] = ()
    removed: tuple[Recorded, ...] = ()


@dataclass(frozen=True)
class ParamsChanged(ModelChanged):
    """The learning parameters changed from `before` to `model.params`."""

    before: Params


@dataclass(frozen=True)
class HeuristicChanged(ModelChanged):
    """H and its coverage were spread again (`model.h`, `model.coverage`)."""


@dataclass(frozen=True)
class ResultsChanged(ModelChanged):
    """A training's results became the session's (`model.results`); the greedy run
    that belonged to the old ones is gone."""

    results: Results


@dataclass(frozen=True)
class GreedyChanged(ModelChanged):
    """A greedy episode of the results was run (`model.greedy`)."""


@dataclass(frozen=True)
class PathChanged(ModelChanged):
    """The session was saved to `model.path`."""
