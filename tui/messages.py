"""Messages that workers and screens post up to the app: small dataclasses."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from textual.message import Message

if TYPE_CHECKING:  # the lab needs numba; this module must stay light to import
    from hfdlab.core.demonstrations import Demonstration
    from hfdlab.core.params import Params
    from hfdlab.saves.session import Session
    from hfdlab.sim.lab import Lab
    from hfdlab.sim.physics import PhysicsEngine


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
    """The scripted teacher's demonstrations."""

    demonstrations: list[Demonstration]
    seed: int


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


@dataclass
class SessionOpened(Message):
    """A session file was read and checked (in `seconds`); nothing has changed yet."""

    session: Session
    path: Path
    seconds: float


@dataclass
class SessionFailed(Message):
    """Saving or opening a session failed; `error` is one line naming the file."""

    error: str
    doing: str  # "save" | "open"
