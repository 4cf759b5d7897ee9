"""Keyboard teleoperation: one key press is one discrete action, executed by the
physics engine and played back at a chosen multiple of robot time.

While an action plays, one more action may wait; a newer key press replaces it
and the replaced one is dropped. A flood of repeated keys (an SSH session's key
repeat) therefore queues nothing, and the robot stops when the keys stop.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # the physics engine imports the compiled one: loaded by a worker
    from hfdlab.sim.physics import Frame, Outcome, PhysicsEngine

SPEEDS = (0.5, 1.0, 2.0, 4.0, 8.0, 16.0, 32.0)  # multiples of robot time
DEFAULT_SPEED = 4.0  # a 50-action demonstration plays in about ten seconds
FPS = 30  # animation frames per wall-clock second


@dataclass
class Motion:
    """One action being played: its frames (robot time stamps) and outcome."""

    action: int
    frames: list[Frame]
    started: float  # wall clock at robot time 0, adjusted when the speed changes
    shown: int = -1  # index of the frame on screen
    outcome: Outcome = field(init=False)

    def __post_init__(self) -> None:
        self.outcome = self.frames[-1].outcome


def execute(physics: PhysicsEngine, action: int, frame_dt: float) -> list[Frame]:
    """The frames of one action, every `frame_dt` robot seconds, the last carrying the
    outcome. The physics engine computes a whole action in a few milliseconds, so it
    runs at once and the frames are then shown on the clock."""
    return list(physics.run(action, frame_dt))


class Teleop:
    """The action playing, the one waiting, and the speed."""

    def __init__(self, physics: PhysicsEngine, speed: float = DEFAULT_SPEED):
        self.physics = physics
        self.speed = speed
        self.motion: Motion | None = None
        self.pending: int | None = None
        self.dropped = 0  # key presses replaced while waiting, since the last report

    @property
    def busy(self) -> bool:
        return self.motion is not None

    def press(self, action: int, now: float) -> str:
        """A key press: "started", "queued" (it waits), or "replaced" (it waits and an
        earlier waiting press was dropped)."""
        if self.motion is None:
            self._start(action, now)
            return "started"
        replaced = self.pending is not None
        self.dropped += replaced
        self.pending = action
        return "replaced" if replaced else "queued"

    def advance(self, now: float) -> tuple[Frame | None, bool]:
        """The frame due at wall clock `now` if it is new (else None), and whether the
        action has finished: its last frame has been on screen for a tick, so that
        even at the highest speed an action takes a frame and a flood of keys runs
        at most FPS actions a second."""
        m = self.motion
        if m is None:
            return None, False
        robot_time = (now - m.started) * self.speed
        due = m.shown
        while due + 1 < len(m.frames) and m.frames[due + 1].seconds <= robot_time + 1e-9:
            due += 1
        due = max(due, 0)
        last = len(m.frames) - 1
        if due == m.shown:
            return None, due == last
        m.shown = due
        return m.frames[due], False

    def finish(self) -> int | None:
        """End the action that has played out; returns the waiting action, if any."""
        self.motion = None
        action, self.pending = self.pending, None
        return action

    def stop(self) -> None:
        """Forget the playing and the waiting action (a new demonstration begins)."""
        self.motion = None
        self.pending = None

    def start(self, action: int, now: float) -> None:
        self._start(action, now)

    def set_speed(self, speed: float, now: float) -> None:
        """Change the speed, keeping the playing action where it is."""
        m = self.motion
        if m is not None:
            robot_time = (now - m.started) * self.speed
            m.started = now - robot_time / speed
        self.speed = speed

    def _start(self, action: int, now: float) -> None:
        frames = execute(self.physics, action, self.speed / FPS)
        # The first frame is due at once, so the robot moves as the key goes down.
        started = now - frames[0].seconds / self.speed
        self.motion = Motion(action, frames, started)
