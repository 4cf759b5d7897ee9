"""Replaying a saved session: its demonstrations and recorded first episodes as tracks
of actions, re-animated by the physics engine and checked against the recorded poses.

A track holds the pose before each action and one more for where it ended; the
actions of a first episode are read back from its headings (``path_actions``). A
re-animation resets the physics engine to the recorded start pose and runs each
action from where the last one left the robot, never from a recorded pose; after
each it compares the robot's pose with the recorded one. They should agree (the
conformance of the two engines); where they do not, the checks say where and by how
much, and the re-animation goes on from its own pose, as the physics has it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from hfdlab.core.learning import path_actions
from hfdlab.core.params import ALGORITHMS

if TYPE_CHECKING:
    from hfdlab.sim.physics import Frame, PhysicsEngine

    from .session import Session

# A re-animated pose agrees with the recorded one when it lies within this many metres
# of it, in the same cell and with the same heading bin.
TOLERANCE = 0.01
SHORT_NAMES = {"q": "Q-learning", "haql": "HAQL", "hfdaql": "HfDAQL"}


@dataclass(frozen=True)
class Track:
    """Something to replay: poses[t] = (x, y, heading bin) before action t, and one row
    more for where the track ended."""

    kind: str  # "demonstration" | "episode" | "greedy"
    label: str  # e.g. "episode 1, HfDAQL, session 2"
    poses: np.ndarray  # (n + 1, 3)
    actions: tuple[int, ...]  # (n,)
    short: str = ""  # for a list: e.g. "ep. 1 HfDAQL s2"

    def __len__(self) -> int:
        return len(self.actions)


def tracks(session: Session) -> list[Track]:
    """The session's demonstrations, then the first episode of each (algorithm, session)
    by session, then the greedy run, if one was saved."""
    found = [
        Track("demonstration", f"demonstration {n} ({d.source})", d.poses,
              tuple(int(a) for a in d.actions), f"demo {n} ({d.source})")
        for n, d in enumerate(session.demonstrations, start=1)
    ]  # fmt: skip
    results = session.results
    if results is not None:
        names = results.experiment.algorithms
        for a, s in sorted(results.paths, key=lambda key: (key[1], key[0])):
            path = results.paths[(a, s)]
            if len(path) == 0:
                continue
            label = f"episode 1, {ALGORITHMS[names[a]]}, session {s + 1}"
            short = f"ep. 1 {SHORT_NAMES.get(names[a], names[a])} s{s + 1}"
            found.append(Track("episode", label, path, tuple(path_actions(path)), short))
    if session.greedy is not None and len(session.greedy) > 0:
        greedy = session.greedy
        found.append(Track("greedy", "the greedy run", greedy, tuple(path_actions(greedy)),
                           "greedy run"))  # fmt: skip
    return found


@dataclass(frozen=True)
class Check:
    """How the pose after one re-animated action compares with the recorded one."""

    action: int  # index of the action in its track
    distance: float  # metres between the re-animated and the recorded position
    cell: tuple[int, int]  # (i, j) of the re-animated pose
    recorded_cell: tuple[int, int]
    k: int
    recorded_k: int
    seconds: float = 0.0  # robot seconds the re-animated action took

    @property
    def agrees(self) -> bool:
        return (
            self.distance <= TOLERANCE
            and self.cell == self.recorded_cell
            and self.k == self.recorded_k
        )

    def describe(self) -> str:
        """One line: where the re-animation and the recording part (if they do)."""
        parts = [f"{self.distance * 100:.1f} cm apart"]
        if self.cell != self.recorded_cell:
            parts.append(f"cell {self.cell} instead of {self.recorded_cell}")
        if self.k != self.recorded_k:
            parts.append(f"heading bin {self.k} instead of {self.recorded_k}")
        return f"action {self.action + 1}: " + ", ".join(parts)


class Reanimation:
    """A track played by the physics engine, one action at a time, from its recorded
    start pose. `position` is the number of actions done."""

    def __init__(self, physics: PhysicsEngine, track: Track):
        self.physics = physics
        self.track = track
        self.lab = physics.lab
        self.position = 0
        start = _pose(track.poses[0])
        # replayed[t]: the re-animated pose after action t - 1 (row 0: the start).
        self.replayed: list[tuple[float, float, int]] = [start]
        self.checks: list[Check] = []
        physics.reset(*start)

    @property
    def at_end(self) -> bool:
        return self.position >= len(self.track)

    def pose(self) -> tuple[float, float, int]:
        """The robot's pose after the actions done so far, as re-animated."""
        return self.replayed[self.position]

    def advance(self, frame_dt: float | None = None) -> tuple[list[Frame], Check]:
        """Run the next action (with a frame every `frame_dt` robot seconds, or none),
        check where it ended against the recording, and move on."""
        t = self.position
        if self.at_end:
            raise IndexError("the track has no more actions")
        self.physics.reset(*self.replayed[t])
        action = self.track.actions[t]
        if frame_dt is None:
            frames = []
            outcome = self.physics.step(action)
        else:
            frames = list(self.physics.run(action, frame_dt))
            outcome = frames[-1].outcome
        x, y, k = float(outcome.x), float(outcome.y), int(outcome.k)
        rx, ry, rk = _pose(self.track.poses[t + 1])
        check = Check(t, math.hypot(x - rx, y - ry), self.lab.cell_of(x, y),
                      self.lab.cell_of(rx, ry), k, rk, float(outcome.seconds))  # fmt: skip
        # Going over an action again (after a step back) gives the same outcome.
        if t < len(self.checks):
            self.checks[t] = check
            self.replayed[t + 1] = (x, y, k)
        else:
            self.checks.append(check)
            self.replayed.append((x, y, k))
        self.position = t + 1
        return frames, check

    def seek(self, t: int) -> None:
        """Go to after action t (clamped to the track): forwards by re-animating every
        action on the way, backwards to a pose already re-animated."""
        t = min(max(int(t), 0), len(self.track))
        while self.position < t:
            self.advance()
        self.position = t
        self.physics.reset(*self.pose())

    @property
    def disagreements(self) -> list[Check]:
        """The checks so far that disagree, in order."""
        return [c for c in self.checks if not c.agrees]

    def seconds(self, t: int | None = None) -> float:
        """Robot seconds of the first t actions (default: those done so far)."""
        t = self.position if t is None else t
        return float(sum(c.seconds for c in self.checks[:t]))

    @property
    def worst(self) -> float:
        """The largest distance between re-animated and recorded poses so far (metres)."""
        return max((c.distance for c in self.checks), default=0.0)


def _pose(row) -> tuple[float, float, int]:
    return float(row[0]), float(row[1]), int(row[2])
