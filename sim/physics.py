"""The physics engine (SPEC §8): the lab as a pymunk world, the Pioneer as a dynamic
body steered by a kinematic control body, the sonars as segment queries.

It executes the same actions with the same meaning as :func:`hfdlab.sim.engine.step`
(turns of exactly one bin, forwards until the cell changes or a trigger sonar reads
under its threshold, the passive back-off, the same rewards and robot time), but
by moving a body through a simulated world one fixed time step at a time, so that
the keyboard and the replays can show the motion as it happens.

How a motion is simulated:

- The controller sets the control body's velocity (0.3 m/s along the heading, or
  45°/s in place); a pivot joint and a gear joint carry that velocity and heading
  over to the Pioneer's body on every tick. Motion starts and stops instantly, as
  the analytic model assumes, so the body's velocity is set with the control body's.
- Before each tick the controller looks ahead along the straight piece of motion
  the tick would make, with the queries the robot's sensors make: a segment query
  per trigger sonar at the tick's end, one along the path of each ray's tip (a ray
  that reads clear at both ends of the tick but met something in between has swept
  its tip across it), and a swept-disk query for the body. Where what the stopping
  rules see changes inside the tick (a sonar engages or clears, the centre crosses
  into the next cell), the change is placed by bisection (the cell edge exactly:
  odometry is ideal), the rules are asked there, and the tick is cut short to end
  at the first stop. Stops are therefore placed to about 1e-12 m, whatever the
  tick. A ray that reads under its threshold on one obstacle at the start of a
  tick and on another at its end is checked for a moment between them when it
  read clear (a gap between two desks). On open floor one nearest-point query
  shows that nothing is within reach of a sonar during the tick, and the rest are
  skipped. What could still hide inside one tick's 3 mm: an obstacle small enough
  to lie wholly inside a ray's swept strip, or a ray that passes three obstacles.
- A turn runs at 45°/s for exactly one bin and then snaps the heading to the bin
  centre (a tick's rounding never accumulates over episodes).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Generator
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import pymunk

from . import robot
from .engine import CONTACT_GAP, EPS, TURN_SECONDS
from .lab import Lab
from .robot import Action
from .vocabulary import BIN, HEADINGS, reward, snap

TICK = 0.01  # robot seconds per physics step (3 mm of forward motion)

# A motion ends this far past the point where its stopping rule first holds, so
# that the new cell (or the cleared sonar) is unambiguous, as in the fast engine;
# except that a forward stops at a threshold itself.
PAST = EPS
AT_THE_POINT = frozenset({"trigger"})
# Sums of ticks drift from the frame times by rounding; a frame is due this early.
CLOCK_SLACK = 1e-9
# Bisection stops when the event is bracketed this tightly (metres).
RESOLUTION = 1e-12

MASS = 9.0  # kg, the Pioneer 2-DX
# Collision categories: the room's static boxes, and the robot.
_ROOM = 0b01
_ROBOT = 0b10
_SENSE = pymunk.ShapeFilter(mask=_ROOM)  # queries see the room, never the robot


class Outcome(NamedTuple):
    """What one action did; unpacks like the tuple of :func:`engine.step`."""

    x: float
    y: float
    k: int
    reward: float
    backed_off: bool
    seconds: float
    terminal: bool


class Status(NamedTuple):
    """What the stopping rules of a motion look at."""

    cell: tuple[int, int]  # (i, j) holding the robot's centre
    triggers: int  # bit n set: trigger sonar n of robot.trigger_sonars() is under threshold
    seen: tuple = ()  # per trigger sonar, the first shape its ray meets (or None)


@dataclass(frozen=True)
class Frame:
    """One picture of an action in progress: the pose, the 16 sonar readings, which
    motion is running, and the robot seconds since the action began. The last frame
    of an action carries its outcome."""

    x: float
    y: float
    theta: float  # radians
    readings: np.ndarray  # (16,) metres, SONAR_RANGE where nothing is in range
    phase: str  # "forward" | "turn" | "backoff"
    seconds: float
    outcome: Outcome | None = None


def _unit(theta: float) -> tuple[float, float]:
    return snap(math.cos(theta)), snap(math.sin(theta))


_SONARS = [(sx, sy, math.radians(deg)) for sx, sy, deg in robot.SONARS.tolist()]


def sonar_rays(x: float, y: float, theta: float) -> np.ndarray:
    """The 16 sonars in the world frame at a pose, as rows (ox, oy, dx, dy): each
    sonar's position and the unit vector of its ray."""
    return np.array(_rays(x, y, theta))


def _rays(x: float, y: float, theta: float) -> list[tuple[float, float, float, float]]:
    c, s = _unit(theta)
    return [
        (x + c * sx - s * sy, y + s * sx + c * sy, *_unit(theta + heading))
        for sx, sy, heading in _SONARS
    ]


def _trigger_tables() -> list[list[tuple[float, float, float, float, float]]]:
    """Per heading bin, the trigger sonars as (ox, oy, dx, dy, threshold), with the
    offset (ox, oy) from the robot's centre in the world frame."""
    tables = []
    for k in range(HEADINGS):
        c, s = _unit(k * BIN)
        rows = []
        for sx, sy, sth, threshold in robot.trigger_sonars():
            dx, dy = _unit(k * BIN + sth)
            ox, oy = c * sx - s * sy, s * sx + c * sy
            rows.append((float(ox), float(oy), dx, dy, float(threshold)))
        tables.append(rows)
    return tables


class PhysicsEngine:
    """The Pioneer in a pymunk world built from a :class:`Lab`.

    ``reset`` places the robot; ``step`` executes an action at once, ``run`` does
    the same while yielding :class:`Frame` s for an animation. Both continue from
    the pose the last action left.
    """

    def __init__(self, lab: Lab, tick: float = TICK):
        if not tick > 0.0:
            raise ValueError(f"tick must be positive, not {tick!r}")
        self.lab = lab
        self.tick = tick
        self.space = pymunk.Space()
        self.space.gravity = (0.0, 0.0)  # seen from above: the floor carries the robot
        # pymunk's default slop (0.1) is in metres here: far too soft.
        self.space.collision_slop = 1e-4
        for r in lab.rects:
            box = pymunk.Poly.create_box_bb(
                self.space.static_body, pymunk.BB(r.x0, r.y0, r.x1, r.y1)
            )
            box.filter = pymunk.ShapeFilter(categories=_ROOM)
            box.friction = 0.5
            self.space.add(box)

        moment = pymunk.moment_for_circle(MASS, 0.0, robot.BODY_RADIUS)
        self.body = pymunk.Body(MASS, moment)
        shape = pymunk.Circle(self.body, robot.BODY_RADIUS)
        shape.filter = pymunk.ShapeFilter(categories=_ROBOT)
        shape.friction = 0.5
        # The control body is the robot's wheels' intent: kinematic, moved by the
        # controller; the joints make the Pioneer follow it.
        self.control = pymunk.Body(body_type=pymunk.Body.KINEMATIC)
        pivot = pymunk.PivotJoint(self.control, self.body, (0.0, 0.0), (0.0, 0.0))
        pivot.max_bias = 0.0  # follow the control body's velocity, never its position
        pivot.max_force = 2000.0  # newtons: ample for a 9 kg robot, finite against a wall
        gear = pymunk.GearJoint(self.control, self.body, 0.0, 1.0)
        gear.error_bias = 0.0  # correct any heading error at once ...
        gear.max_bias = 2.0  # ... at up to 2 rad/s
        gear.max_force = 2000.0
        self.space.add(self.body, shape, self.control, pivot, gear)

        self._triggers = _trigger_tables()
        # The farthest any trigger ray reaches from the centre (beyond the body's edge).
        self._reach = (
            max(
                max(
                    math.hypot(ox, oy) + threshold for ox, oy, _, _, threshold in self._triggers[0]
                ),
                robot.BODY_RADIUS + CONTACT_GAP,
            )
            + 1e-6
        )
        self.k = 0
        self._clock = 0.0
        self._frame_dt: float | None = None
        self._next_frame = math.inf
        x, y = lab.centre(*_first_free(lab))
        self.reset(x, y, 0)

    # -- pose and sensors ---------------------------------------------------------

    def reset(self, x: float, y: float, k: int) -> None:
        """Place the robot at (x, y), heading at the centre of bin k, at rest."""
        self.k = int(k) % HEADINGS
        theta = self.k * BIN
        for b in (self.body, self.control):
            b.position = (float(x), float(y))
            b.angle = theta
            b.velocity = (0.0, 0.0)
            b.angular_velocity = 0.0
        self.space.reindex_shapes_for_body(self.body)

    @property
    def pose(self) -> tuple[float, float, float]:
        """(x, y, θ) of the robot's centre; θ in radians, in [0, 2π)."""
        p = self.body.position
        return p.x, p.y, self.body.angle % (2.0 * math.pi)

    def readings(self) -> np.ndarray:
        """The 16 sonar readings at the current pose (metres; SONAR_RANGE when
        nothing is in range, 0 for a sonar pressed into an obstacle)."""
        return self.readings_at(*self.pose)

    def readings_at(self, x: float, y: float, theta: float) -> np.ndarray:
        """The 16 sonar readings the robot would have at (x, y, θ)."""
        reach = robot.SONAR_RANGE
        query = self.space.segment_query_first
        out = []
        for ox, oy, dx, dy in _rays(x, y, theta):
            hit = query((ox, oy), (ox + reach * dx, oy + reach * dy), 0.0, _SENSE)
            out.append(reach if hit is None else hit.alpha * reach)
        return np.array(out)

    def triggered_at(self, x: float, y: float, k: int) -> bool:
        """True when at (x, y, bin k) a frontal sonar reads under 0.30 m or a lateral
        one under 0.25 m. Each ray need only be cast as far as its threshold."""
        query = self.space.segment_query_first
        for ox, oy, dx, dy, threshold in self._triggers[k]:
            ax, ay = x + ox, y + oy
            if query((ax, ay), (ax + threshold * dx, ay + threshold * dy), 0.0, _SENSE):
                return True
        return False

    def triggered(self) -> bool:
        """Whether the current pose would make the robot back off."""
        x, y, _ = self.pose
        return self.triggered_at(x, y, self.k)

    def _touching(self, n: int, x: float, y: float, shape: pymunk.Shape | None = None) -> bool:
        """Whether trigger sonar n (of the 8) reads under its threshold at (x, y, bin k)
        (counting only `shape`, if given)."""
        return self._seen(n, x, y, shape) is not None

    def _seen(self, n: int, x: float, y: float, shape: pymunk.Shape | None = None):
        """The first shape (or `shape` alone) that trigger sonar n's ray meets within
        its threshold at (x, y, bin k), or None."""
        ox, oy, dx, dy, threshold = self._triggers[self.k][n]
        ax, ay = x + ox, y + oy
        end = (ax + threshold * dx, ay + threshold * dy)
        if shape is None:
            hit = self.space.segment_query_first((ax, ay), end, 0.0, _SENSE)
        else:
            hit = shape.segment_query((ax, ay), end, 0.0)
        return None if hit is None else hit.shape

    def _tip_crossing(
        self, n: int, x: float, y: float, ux: float, uy: float, length: float
    ) -> float | None:
        """Where, moving from (x, y) along (ux, uy) at most `length`, the tip of
        trigger sonar n's ray (its threshold distance out) first meets something.

        A ray that reads clear at both ends of a short straight move and under its
        threshold somewhere between must have swept its tip across an obstacle's
        edge: its origin, inside the body, never meets one."""
        ox, oy, dx, dy, threshold = self._triggers[self.k][n]
        tx, ty = x + ox + threshold * dx, y + oy + threshold * dy
        end = (tx + length * ux, ty + length * uy)
        hit = self.space.segment_query_first((tx, ty), end, 0.0, _SENSE)
        return None if hit is None else hit.alpha * length

    def _status(self, x: float, y: float) -> Status:
        """What the stopping rules look at: the cell, and which trigger sonars read
        under their thresholds (bit n for sonar n of the 8)."""
        seen = tuple(self._seen(n, x, y) for n in range(len(self._triggers[self.k])))
        mask = sum(1 << n for n, shape in enumerate(seen) if shape is not None)
        return Status(self.lab.cell_of(x, y), mask, seen)

    def _open_floor(self, x: float, y: float, length: float) -> bool:
        """Whether no obstacle lies within reach of a trigger sonar's ray (or of the
        body) while the centre moves at most `length` from (x, y)."""
        reach = self._reach + length
        return self.space.point_query_nearest((x, y), reach, _SENSE) is None

    def _room_ahead(self, x: float, y: float, ux: float, uy: float, length: float) -> float:
        """How far the body can move from (x, y) along (ux, uy), at most `length`,
        and stay CONTACT_GAP short of touching anything (a swept-disk query)."""
        reach = length + CONTACT_GAP
        hit = self.space.segment_query_first(
            (x, y), (x + reach * ux, y + reach * uy), robot.BODY_RADIUS, _SENSE
        )
        if hit is None:
            return length
        return min(length, max(hit.alpha * reach - CONTACT_GAP, 0.0))

    # -- actions --------------------------------------------------------------------

    def step(self, action: int) -> Outcome:
        """Execute one action from the current pose; the same tuple as engine.step:
        (x, y, k, reward, backed_off, seconds, terminal)."""
        motion = self._execute(int(action), None)
        try:
            while True:
                next(motion)
        except StopIteration as done:
            return done.value

    def run(self, action: int, frame_dt: float) -> Generator[Frame, None, Outcome]:
        """Execute one action, yielding a :class:`Frame` every `frame_dt` robot seconds
        (at tick resolution), one where the action stopped if a back-off follows,
        and one at the end. The last frame carries the outcome, which is also the
        generator's return value; it equals what :meth:`step` would have returned."""
        if not frame_dt > 0.0:
            raise ValueError(f"frame_dt must be positive, not {frame_dt!r}")
        return self._execute(int(action), float(frame_dt))

    def _execute(self, action: int, frame_dt: float | None) -> Generator[Frame, None, Outcome]:
        self._clock = 0.0
        self._frame_dt = frame_dt
        self._next_frame = math.inf if frame_dt is None else frame_dt
        must_back_off = False
        if action == Action.FORWARD:
            phase = "forward"
            x0, y0, _ = self.pose
            start_cell = self.lab.cell_of(x0, y0)

            def forward_stops(status: Status) -> str | None:
                if status.triggers:
                    return "trigger"
                if status.cell != start_cell:
                    return "cell"
                return None

            reason = yield from self._drive(+1.0, phase, forward_stops, math.inf)
            # A forward that stopped short of the next cell stopped at a threshold
            # or at an obstacle: it backs off.
            must_back_off = reason != "cell"
        elif action in (Action.TURN_CW, Action.TURN_CCW):
            phase = "turn"
            yield from self._turn(+1 if action == Action.TURN_CCW else -1)
        else:
            raise ValueError(f"unknown action {action!r} (expected 0, 1 or 2)")

        backed_off = must_back_off or self.triggered()
        if backed_off:
            if frame_dt is not None:
                yield self._frame(phase)  # where the action stopped, before backing off
            phase = "backoff"
            x0, y0, _ = self.pose
            start_cell = self.lab.cell_of(x0, y0)

            def backoff_stops(status: Status) -> str | None:
                if status.cell != start_cell and not status.triggers:
                    return "clear"
                return None

            yield from self._drive(-1.0, phase, backoff_stops, robot.BACKOFF_MAX)

        x, y, _ = self.pose
        i, j = self.lab.cell_of(x, y)
        terminal = bool(self.lab.goal[j, i])
        outcome = Outcome(x, y, self.k, reward(terminal, backed_off), backed_off, self._clock,
                          terminal)
        if frame_dt is not None:
            yield self._frame(phase, outcome)
        return outcome

    def _turn(self, sign: int) -> Generator[Frame, None, None]:
        """Rotate in place by one bin at TURN_SPEED, then snap to the bin centre."""
        omega = sign * robot.TURN_SPEED
        self.control.angular_velocity = omega
        self.body.angular_velocity = omega
        ticks = max(1, math.ceil(TURN_SECONDS / self.tick - 1e-9))
        for n in range(ticks):
            h = self.tick if n < ticks - 1 else TURN_SECONDS - (ticks - 1) * self.tick
            self.space.step(h)
            self._clock += h
            if self._clock >= self._next_frame - CLOCK_SLACK and n < ticks - 1:
                yield self._frame("turn")
        self.k = (self.k + sign) % HEADINGS
        self._halt()

    def _drive(
        self,
        sign: float,
        phase: str,
        stops: Callable[[Status], str | None],
        limit: float,
    ) -> Generator[Frame, None, str]:
        """Drive along the heading (sign +1) or backwards (−1) at FORWARD_SPEED until
        `stops` names a reason, `limit` metres have been driven, or the body would
        touch something. Returns the reason: the one `stops` gave, "limit" or
        "blocked"."""
        ux, uy = _unit(self.k * BIN)
        ux, uy = sign * ux, sign * uy
        speed = robot.FORWARD_SPEED
        x, y, _ = self.pose
        here = self._status(x, y)
        reason = stops(here)
        driven = 0.0
        while reason is None:
            want = min(speed * self.tick, limit - driven)
            if self._open_floor(x, y, want):
                # Nothing within reach of a sonar or the body during this tick.
                length = want
                there = Status(self.lab.cell_of(x + length * ux, y + length * uy), 0)
                stop = self._first_stop(stops, x, y, ux, uy, length, here, there, sweep=False)
            else:
                length = self._room_ahead(x, y, ux, uy, want)
                there = self._status(x + length * ux, y + length * uy)
                stop = self._first_stop(stops, x, y, ux, uy, length, here, there)
            if stop is not None:
                length, reason = stop
                length = self._room_ahead(x, y, ux, uy, min(length, limit - driven))
            elif length < want:
                reason = "blocked"
            elif driven + length >= limit:
                reason = "limit"
            if length > 0.0:
                self._move(ux * speed, uy * speed, length / speed)
            driven += length
            x, y, _ = self.pose
            here = there
            if self._clock >= self._next_frame - CLOCK_SLACK and reason is None:
                yield self._frame(phase)
        self._halt()
        return reason

    def _first_stop(
        self,
        stops: Callable[[Status], str | None],
        x: float,
        y: float,
        ux: float,
        uy: float,
        length: float,
        here: Status,
        there: Status,
        sweep: bool = True,
    ) -> tuple[float, str] | None:
        """Where the robot stops within this tick's move of `length` along (ux, uy),
        and why, or None: just past the first point at which `stops` holds.

        What the rules see changes at a few points within a tick: where the centre
        crosses into the next cell, where a sonar starts or ends reading under its
        threshold. Each is found by bisection on its own, and the rules are asked
        just past each in turn, so a moment when one sonar has cleared and the next
        has not yet engaged is not stepped over. `sweep` False skips looking for
        a sonar that engages and clears within the tick (nothing is near)."""

        def at(s: float) -> tuple[float, float]:
            return x + s * ux, y + s * uy

        # (where the rules are asked, how much farther the robot goes if they stop it)
        points: list[tuple[float, float]] = []
        if there.cell != here.cell:
            # Odometry is ideal: the crossing is where the straight path meets the
            # cell's edge, and the robot ends just past it.
            points.append((self._cell_exit(here.cell, x, y, ux, uy) + PAST, 0.0))
        for n in range(len(self._triggers[self.k])):
            starts_on = bool(here.triggers >> n & 1)
            ends_on = bool(there.triggers >> n & 1)
            if starts_on != ends_on:
                flip = _bisect(lambda s, n=n, e=ends_on: self._touching(n, *at(s)) == e, length)
                points.append((flip, PAST))
            elif sweep and not starts_on:
                # Off at both ends, the sonar may still have read under its threshold
                # in between: then the tip of its ray has crossed something.
                hit = self._tip_crossing(n, x, y, ux, uy, length)
                if hit is None:
                    continue
                inside = min(hit + 10.0 * RESOLUTION, length)  # the tip just past the edge
                if self._touching(n, *at(inside)):
                    flip = _bisect(lambda s, n=n: self._touching(n, *at(s)), inside)
                    points.append((flip, PAST))
            elif sweep and here.seen[n] is not there.seen[n]:
                # On at both ends but on different obstacles: the ray may have looked
                # through a gap between them for a moment.
                a, b = here.seen[n], there.seen[n]
                if self._touching(n, *at(length), a) or self._touching(n, x, y, b):
                    continue  # the two overlap along the way: no gap
                leaves = _bisect(lambda s, n=n, a=a: not self._touching(n, *at(s), a), length)
                meets = _bisect(lambda s, n=n, b=b: self._touching(n, *at(s), b), length)
                if leaves < meets:
                    points.append((leaves, PAST))
        for s, past in sorted(points):
            reason = stops(self._status(*at(s)))
            if reason is not None:
                return (s if reason in AT_THE_POINT else s + past), reason
        reason = stops(there)
        return None if reason is None else (length, reason)

    def _cell_exit(self, cell: tuple[int, int], x: float, y: float, ux: float, uy: float) -> float:
        """Distance from (x, y) along (ux, uy) to the edge of `cell` (i, j)."""
        size = self.lab.cell
        exits = []
        for v, u, index in ((x, ux, cell[0]), (y, uy, cell[1])):
            if u > 0.0:
                exits.append(((index + 1) * size - v) / u)
            elif u < 0.0:
                exits.append((index * size - v) / u)
        return max(min(exits), 0.0)

    def _move(self, vx: float, vy: float, seconds: float) -> None:
        """One tick (or a shorter one that ends at an event) at velocity (vx, vy)."""
        self.control.velocity = (vx, vy)
        self.body.velocity = (vx, vy)
        self.space.step(seconds)
        self._clock += seconds

    def _halt(self) -> None:
        """Stop dead, with the heading exactly at its bin centre."""
        theta = self.k * BIN
        for b in (self.body, self.control):
            b.velocity = (0.0, 0.0)
            b.angular_velocity = 0.0
            b.angle = theta
        self.control.position = self.body.position

    def _frame(self, phase: str, outcome: Outcome | None = None) -> Frame:
        if self._frame_dt is not None:
            while self._next_frame <= self._clock + CLOCK_SLACK:
                self._next_frame += self._frame_dt
        x, y, theta = self.pose
        return Frame(x, y, theta, self.readings_at(x, y, theta), phase, self._clock, outcome)


def _bisect(holds: Callable[[float], bool], length: float) -> float:
    """The first distance in (0, length] at which `holds` is true, to RESOLUTION,
    for a condition false at 0 and true at `length` (a point where it holds)."""
    lo, hi = 0.0, length
    while hi - lo > RESOLUTION:
        mid = 0.5 * (lo + hi)
        if holds(mid):
            hi = mid
        else:
            lo = mid
    return hi


def _first_free(lab: Lab) -> tuple[int, int]:
    j, i = np.argwhere(lab.free)[0]
    return int(i), int(j)
