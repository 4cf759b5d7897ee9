"""A slow, plain-Python reference for the fast engine's action semantics (SPEC §4, §8).

:class:`ReferenceEngine` computes what :func:`hfdlab.sim.engine.step` computes, by
a different method, so that a test can hold the compiled engine to it:

- A sonar reading is found by ray casting: the distance from the sonar along its
  ray to the first crossing of a rectangle's edge (0 when the sonar sits inside a
  rectangle), over all rectangles of the lab. The robot is *triggered* at a pose
  when a frontal sonar (2–5) reads under 0.30 m or a lateral one (0, 1, 6, 7)
  under 0.25 m.
- Along a straight motion p(t) = p0 + t·h, whether a sonar segment meets a
  rectangle can change only at a *critical time*: when one of the segment's two
  ends crosses the line of one of the rectangle's edges, or when one of the
  rectangle's corners crosses the segment's line (the edges of the Minkowski
  difference of segment and rectangle). Between two consecutive critical times
  the triggered state is constant, so it is read off at the midpoint. The first
  trigger time, and the end of a run of triggered time, are critical times.
  (Extra critical times only split intervals, so every edge line and corner of
  every nearby rectangle is used, without checking extents.)
- The body is a disk of radius 0.22 m; its first contact along a motion is the
  earliest of the times at which its centre reaches an edge line moved out by the
  radius or a circle of that radius round a corner, keeping only the times at
  which the centre really is one radius from the rectangle.

The rules, with EPS = 1e-6 m and CONTACT_GAP = 1e-3 m:

- TURN_CW / TURN_CCW: the bin k goes down / up by one; 0.5 s.
- FORWARD: drive along heading k until EPS past the boundary of the start cell,
  or stop at the first time a trigger reading holds, or CONTACT_GAP short of
  body contact, whichever comes first.
- Back-off, after a turn that ends triggered or a forward that stopped (a forward
  that did not stop ends trigger-free, as the first trigger time lies beyond it): drive
  backwards to EPS past the boundary of the current cell; while the pose there
  is triggered, go on to EPS past the end of that run of triggered poses; never
  more than 0.5 m, nor closer than CONTACT_GAP to body contact behind.
- Reward +1000 if the final cell is a goal cell (terminal), else −50 if the
  action backed off, else −1. Motions take distance / 0.3 m/s.

Plain Python floats throughout; no numba and nothing from the engine's kernels.
"""

from __future__ import annotations

import math

from . import engine, robot
from .engine import CONTACT_GAP, EPS, FORWARD, TURN_CCW, TURN_CW, TURN_SECONDS
from .lab import Lab
from .rng import SplitMix64
from .vocabulary import HEADINGS, reward, snap

INF = math.inf
# Slack when checking that a candidate contact time really puts the disk's centre
# one radius from a rectangle.
_CONTACT_SLACK = 1e-9
# Slack on the distance beyond which a rectangle cannot matter to a motion.
_PRUNE_SLACK = 1e-3


def point_rect_distance(px: float, py: float, rect: tuple[float, float, float, float]) -> float:
    """Euclidean distance from a point to a closed rectangle (0 inside or on it)."""
    x0, x1, y0, y1 = rect
    gx = max(x0 - px, 0.0, px - x1)
    gy = max(y0 - py, 0.0, py - y1)
    return math.hypot(gx, gy)


def ray_cast(ox: float, oy: float, dx: float, dy: float, rect) -> float:
    """Distance from (ox, oy) along the unit vector (dx, dy) to the closed rectangle:
    0 if the origin lies in it, else the nearest crossing of one of its four edges,
    INF if the ray misses it."""
    x0, x1, y0, y1 = rect
    if x0 <= ox <= x1 and y0 <= oy <= y1:
        return 0.0
    best = INF
    if dx != 0.0:
        for ex in (x0, x1):
            u = (ex - ox) / dx
            if 0.0 <= u < best and y0 <= oy + u * dy <= y1:
                best = u
    if dy != 0.0:
        for ey in (y0, y1):
            u = (ey - oy) / dy
            if 0.0 <= u < best and x0 <= ox + u * dx <= x1:
                best = u
    return best


class ReferenceEngine:
    """The action semantics of :mod:`hfdlab.sim.engine`, recomputed slowly and plainly."""

    def __init__(self, lab: Lab):
        self.lab = lab
        self.cell = float(lab.cell)
        self.nx = int(lab.nx)
        self.ny = int(lab.ny)
        self.rects = [(float(r.x0), float(r.x1), float(r.y0), float(r.y1)) for r in lab.rects]
        self.goal_cells = {
            (i, j) for j in range(self.ny) for i in range(self.nx) if bool(lab.goal[j, i])
        }
        # Start cells: reachable free cells outside the goal, as j·nx + i in row order.
        self.start_cells = [
            j * self.nx + i
            for j in range(self.ny)
            for i in range(self.nx)
            if bool(lab.reachable[j, i]) and not bool(lab.goal[j, i])
        ]
        dirs, sensors = engine.heading_tables()
        self.dirs = [(float(dirs[k, 0]), float(dirs[k, 1])) for k in range(HEADINGS)]
        # Trigger sonars per heading: (ox, oy, dx, dy, threshold), world frame offsets.
        self.trigger = [
            [tuple(float(v) for v in sensors[k, n]) for n in range(sensors.shape[1])]
            for k in range(HEADINGS)
        ]
        trigger_ids = list(robot.FRONTAL) + list(robot.LATERAL)
        # All 16 sonars per heading, (ox, oy, dx, dy); trigger sonars use the very
        # numbers of the engine's table.
        self.sonars = []
        for k in range(HEADINGS):
            c, s = self.dirs[k]
            th = k * 2.0 * math.pi / HEADINGS
            row = []
            for n in range(len(robot.SONARS)):
                if n in trigger_ids:
                    ox, oy, dx, dy, _ = self.trigger[k][trigger_ids.index(n)]
                else:
                    sx, sy, sdeg = (float(v) for v in robot.SONARS[n])
                    sth = math.radians(sdeg)
                    ox, oy = c * sx - s * sy, s * sx + c * sy
                    dx, dy = snap(math.cos(th + sth)), snap(math.sin(th + sth))
                row.append((ox, oy, dx, dy))
            self.sonars.append(row)
        # How far from the centre any trigger sonar can sense.
        self.reach = max(
            math.hypot(ox, oy) + length for row in self.trigger for ox, oy, _, _, length in row
        )

    # -- cells ----------------------------------------------------------------------

    def cell_of(self, x: float, y: float) -> tuple[int, int]:
        i = min(max(math.floor(x / self.cell), 0), self.nx - 1)
        j = min(max(math.floor(y / self.cell), 0), self.ny - 1)
        return i, j

    def _exit_distance(self, x: float, y: float, hx: float, hy: float) -> float:
        """How far along the unit vector h the centre goes to be EPS past its cell."""
        i, j = self.cell_of(x, y)
        dist = INF
        if hx > 0.0:
            dist = min(dist, ((i + 1) * self.cell - x) / hx)
        if hx < 0.0:
            dist = min(dist, (i * self.cell - x) / hx)
        if hy > 0.0:
            dist = min(dist, ((j + 1) * self.cell - y) / hy)
        if hy < 0.0:
            dist = min(dist, (j * self.cell - y) / hy)
        return max(dist, 0.0) + EPS

    # -- sonars ---------------------------------------------------------------------

    def readings(self, x: float, y: float, k: int) -> list[float]:
        """All 16 sonar readings at the pose, metres, capped at the sonar range."""
        out = []
        for ox, oy, dx, dy in self.sonars[k]:
            best = robot.SONAR_RANGE
            for rect in self.rects:
                best = min(best, ray_cast(x + ox, y + oy, dx, dy, rect))
            out.append(float(best))
        return out

    def triggered(self, x: float, y: float, k: int, rects=None) -> bool:
        """True when a frontal sonar reads under 0.30 m or a lateral one under 0.25 m."""
        rects = self.rects if rects is None else rects
        for ox, oy, dx, dy, length in self.trigger[k]:
            sx, sy = x + ox, y + oy
            for rect in rects:
                # A reading is at least the distance to the rectangle.
                if point_rect_distance(sx, sy, rect) >= length:
                    continue
                if ray_cast(sx, sy, dx, dy, rect) < length:
                    return True
        return False

    def _relevant_rects(self, x, y, hx, hy, t_hi):
        """Rectangles a trigger sonar could reach during the motion p + t·h, 0 ≤ t ≤ t_hi
        (the others are farther than the sonars reach from the box round the path)."""
        ex, ey = x + t_hi * hx, y + t_hi * hy
        bx0, bx1 = min(x, ex), max(x, ex)
        by0, by1 = min(y, ey), max(y, ey)
        keep = []
        for rect in self.rects:
            x0, x1, y0, y1 = rect
            gx = max(x0 - bx1, 0.0, bx0 - x1)
            gy = max(y0 - by1, 0.0, by0 - y1)
            if math.hypot(gx, gy) <= self.reach + _PRUNE_SLACK:
                keep.append(rect)
        return keep

    def _critical_times(self, x, y, k, hx, hy, rects, t_lo, t_hi):
        """Sorted times strictly inside (t_lo, t_hi) at which a trigger sonar segment of
        the moving robot can start or stop meeting one of `rects`."""
        times = set()
        for ox, oy, dx, dy, length in self.trigger[k]:
            ax, ay = x + ox, y + oy
            ends = ((ax, ay), (ax + length * dx, ay + length * dy))
            cross_dh = dx * hy - dy * hx
            for x0, x1, y0, y1 in rects:
                # An end of the segment crosses an edge line.
                for ex, ey in ends:
                    if hx != 0.0:
                        times.add((x0 - ex) / hx)
                        times.add((x1 - ex) / hx)
                    if hy != 0.0:
                        times.add((y0 - ey) / hy)
                        times.add((y1 - ey) / hy)
                # A corner crosses the segment's line: cross(d, c − a − t·h) = 0.
                if cross_dh != 0.0:
                    for cx in (x0, x1):
                        for cy in (y0, y1):
                            times.add((dx * (cy - ay) - dy * (cx - ax)) / cross_dh)
        return sorted(t for t in times if t_lo < t < t_hi)

    def _first_trigger(self, x, y, k, hx, hy, t_hi) -> float:
        """The earliest t in [0, t_hi) at which the robot moving along h is triggered,
        or INF. The triggered set is open, so this is the start of an interval."""
        rects = self._relevant_rects(x, y, hx, hy, t_hi)
        if not rects:
            return INF
        bounds = [0.0, *self._critical_times(x, y, k, hx, hy, rects, 0.0, t_hi), t_hi]
        for a, b in zip(bounds, bounds[1:], strict=False):
            mid = 0.5 * (a + b)
            if self.triggered(x + mid * hx, y + mid * hy, k, rects):
                return a
        return INF

    # -- the body -------------------------------------------------------------------

    def _contact_distance(self, x: float, y: float, hx: float, hy: float) -> float:
        """How far the body disk can move along the unit vector h before it touches a
        rectangle: 0 if it touches one already, INF if it never will."""
        r = robot.BODY_RADIUS
        best = INF
        for rect in self.rects:
            if point_rect_distance(x, y, rect) <= r:
                return 0.0
            x0, x1, y0, y1 = rect
            cands = []
            if hx != 0.0:
                cands += [(x0 - r - x) / hx, (x1 + r - x) / hx]
            if hy != 0.0:
                cands += [(y0 - r - y) / hy, (y1 + r - y) / hy]
            for cx in (x0, x1):
                for cy in (y0, y1):
                    # |p + t·h − c|² = r²
                    px, py = x - cx, y - cy
                    b = px * hx + py * hy
                    disc = b * b - (px * px + py * py - r * r)
                    if disc >= 0.0:
                        cands.append(-b - math.sqrt(disc))
            for t in cands:
                if 0.0 <= t < best:
                    d = point_rect_distance(x + t * hx, y + t * hy, rect)
                    if d <= r + _CONTACT_SLACK:
                        best = t
        return best

    # -- motions --------------------------------------------------------------------

    def _forward(self, x, y, k):
        """Distance a forward drives, and whether it stopped short of its cell's exit."""
        hx, hy = self.dirs[k]
        t_end = self._exit_distance(x, y, hx, hy)
        t_body = max(self._contact_distance(x, y, hx, hy) - CONTACT_GAP, 0.0)
        t_trig = self._first_trigger(x, y, k, hx, hy, t_end)
        t = min(t_end, t_body, t_trig)
        return t, t < t_end

    def _backoff(self, x, y, k) -> float:
        """Distance the passive back-off drives backwards from the pose."""
        hx, hy = self.dirs[k]
        bx, by = -hx, -hy
        s_cap = min(robot.BACKOFF_MAX, self._contact_distance(x, y, bx, by) - CONTACT_GAP)
        if s_cap <= 0.0:
            return 0.0
        s = self._exit_distance(x, y, bx, by)
        if s >= s_cap:
            return s_cap
        horizon = s_cap + 1.0
        rects = self._relevant_rects(x, y, bx, by, horizon)
        crit = self._critical_times(x, y, k, bx, by, rects, 0.0, horizon)
        while s < s_cap:
            if not self.triggered(x + s * bx, y + s * by, k, rects):
                return s
            # Walk on to the end of the run of triggered time that holds s.
            later = [t for t in crit if t > s] + [horizon]
            a = s
            for b in later:
                mid = 0.5 * (a + b)
                if not self.triggered(x + mid * bx, y + mid * by, k, rects):
                    break
                a = b
            s = a + EPS
        return s_cap

    def step(self, x: float, y: float, k: int, action: int):
        """One action from pose (x, y, bin k): (x, y, k, reward, backed_off, seconds,
        terminal), as :func:`hfdlab.sim.engine.step` returns it."""
        x, y, k, action = float(x), float(y), int(k), int(action)
        stopped = False
        if action == TURN_CCW:
            k = (k + 1) % HEADINGS
            seconds = TURN_SECONDS
        elif action == TURN_CW:
            k = (k - 1) % HEADINGS
            seconds = TURN_SECONDS
        elif action == FORWARD:
            t, stopped = self._forward(x, y, k)
            hx, hy = self.dirs[k]
            x += t * hx
            y += t * hy
            seconds = t / robot.FORWARD_SPEED
        else:
            raise ValueError(f"unknown action {action!r}")
        # A forward that did not stop swept [0, t_end) free of trigger readings, and the
        # triggered set is open, so its end pose is trigger-free: only a turn needs the
        # check at its final pose.
        backed_off = stopped if action == FORWARD else self.triggered(x, y, k)
        if backed_off:
            s = self._backoff(x, y, k)
            hx, hy = self.dirs[k]
            x -= s * hx
            y -= s * hy
            seconds += s / robot.FORWARD_SPEED
        terminal = self.cell_of(x, y) in self.goal_cells
        return x, y, k, reward(terminal, backed_off), bool(backed_off), float(seconds), terminal

    def random_start(self, rng: SplitMix64) -> tuple[float, float, int]:
        """A start pose drawn as the engine draws it: the cell, then the heading."""
        c = self.start_cells[rng.below(len(self.start_cells))]
        k = rng.below(HEADINGS)
        return (c % self.nx + 0.5) * self.cell, (c // self.nx + 0.5) * self.cell, k
