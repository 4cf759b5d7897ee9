"""The fast engine: SPEC §4's action semantics computed analytically and compiled.

One call of :func:`step` executes one discrete action from a continuous pose and
returns the new pose, the reward and the robot time it took:

- TURN_CW / TURN_CCW rotate in place by exactly one heading bin (22.5°), so the
  heading always sits at a bin centre and is carried as the bin k.
- FORWARD drives along the heading until the centre leaves its cell, or until a
  trigger sonar would read under its threshold (or the body would touch), where
  it stops.
- The passive back-off follows any action that ends with a trigger reading (or a
  forward that stopped): the robot drives backwards until its cell has changed
  and no trigger reading remains, at most 0.5 m, stopping short of anything
  behind it.
- Reward −1, or −50 for an action that ended in a back-off, or +1000 when the
  final cell lies in the goal (terminal).

All functions take the world as a :data:`FastWorld` of arrays, built by
:class:`hfdlab.sim.lab.Lab`, and are plain Python under ``@njit``. They are
inlined into their compiled callers (``inline="always"``), and a loop that runs
them is compiled with :data:`hot_loop`: numba's reference counting increfs every
array taken out of the world tuple, which costs more than an action in open
floor (3.5 → 14 million actions per second once it is off). A hot loop
therefore allocates nothing; its caller passes in every array it fills.
"""

from __future__ import annotations

import math
from collections import namedtuple

import numpy as np

from . import robot, vocabulary
from .compiled import njit
from .geometry import INF, disk_contact, segment_hits_rect, sweep_interval
from .rng import below
from .robot import Action
from .vocabulary import HEADINGS, N_ACTIONS, snap

FastWorld = namedtuple(
    "FastWorld",
    [
        "rects",  # (n, 4) float64: x0, x1, y0, y1 of walls and obstacles
        "near_start",  # (cells + 1,) int64: CSR offsets into near_items
        "near_items",  # int64: for each cell, the rects within near_margin() of it,
        "near_gap",  # float64: ... nearest first, with their distance from the cell
        "goal",  # (cells,) bool: the cell's centre lies in the goal rectangle
        "start_cells",  # int64: free cells from which the goal can be reached
        "dirs",  # (16, 2) float64: the unit vector of each heading bin
        "sensors",  # (16, 8, 5) float64: per heading, trigger sonars as ox, oy, dx, dy, length
        "cell",  # float: cell edge, metres
        "nx",  # int: columns
        "ny",  # int: rows
    ],
)

# The decorator of compiled loops that run the engine: no reference counting
# (so no allocation inside), no GIL, cached on disk.
hot_loop = njit(cache=True, nogil=True, _nrt=False)

FORWARD = int(Action.FORWARD)
TURN_CW = int(Action.TURN_CW)
TURN_CCW = int(Action.TURN_CCW)

# The vocabulary's reward rule, compiled into the callers.
_reward = njit(cache=True, nogil=True, inline="always")(vocabulary.reward)

# How far past a cell boundary a motion ends, so that the new cell is unambiguous.
EPS = 1e-6
# A motion that would touch an obstacle with the body stops this far short of it.
CONTACT_GAP = 1e-3
TURN_SECONDS = (2.0 * math.pi / HEADINGS) / robot.TURN_SPEED
# Farthest reach of a trigger sonar from the robot's centre (origin + threshold).
REACH = max(math.hypot(x, y) + t for x, y, _, t in robot.trigger_sonars()) + 1e-3


# A sonar's swept band or the body's path whose bounding box clears a rectangle by
# more than this cannot meet it: the exact test (sweep_interval, disk_contact) is
# skipped. Far above their rounding (1e-15 m here), so skipping changes no result.
APART = 1e-6


def near_margin(cell: float) -> float:
    """How far from a cell an obstacle can matter to a motion that starts in it: a
    forward moves at most a cell diagonal, a back-off at most BACKOFF_MAX, and the
    sonars reach REACH beyond the centre."""
    return max(robot.BACKOFF_MAX, cell * math.sqrt(2.0) + EPS) + REACH + 0.05


def heading_tables() -> tuple[np.ndarray, np.ndarray]:
    """The heading unit vectors and the trigger sonars in the world frame, per bin.

    Components within 1e-12 of 0 or ±1 are snapped, so that axis-parallel rays
    are exactly axis-parallel."""
    dirs = np.empty((HEADINGS, 2))
    sensors = np.empty((HEADINGS, 8, 5))
    table = robot.trigger_sonars()
    for k in range(HEADINGS):
        th = k * 2.0 * math.pi / HEADINGS
        c, s = snap(math.cos(th)), snap(math.sin(th))
        dirs[k] = c, s
        for n, (sx, sy, sth, length) in enumerate(table):
            sensors[k, n] = (
                c * sx - s * sy,
                s * sx + c * sy,
                snap(math.cos(th + sth)),
                snap(math.sin(th + sth)),
                length,
            )
    return dirs, sensors


@njit(cache=True, nogil=True, inline="always")
def cell_of(world, x, y):
    """The index j·nx + i of the cell holding (x, y)."""
    # Centres stay inside the room, so truncation is floor here.
    i = min(max(int(x / world.cell), 0), world.nx - 1)
    j = min(max(int(y / world.cell), 0), world.ny - 1)
    return j * world.nx + i


@njit(cache=True, nogil=True, inline="always")
def state_index(world, x, y, k):
    """The learner's state: (cell, heading) as one int, cell·16 + k."""
    return cell_of(world, x, y) * HEADINGS + k


@njit(cache=True, nogil=True, inline="always")
def _cell_exit(world, x, y, hx, hy):
    """Distance along h from (x, y) to just past the boundary of its cell."""
    c = cell_of(world, x, y)
    i = c % world.nx
    j = c // world.nx
    t = INF
    if hx > 0.0:
        t = min(t, ((i + 1) * world.cell - x) / hx)
    elif hx < 0.0:
        t = min(t, (i * world.cell - x) / hx)
    if hy > 0.0:
        t = min(t, ((j + 1) * world.cell - y) / hy)
    elif hy < 0.0:
        t = min(t, (j * world.cell - y) / hy)
    return max(t, 0.0) + EPS


@njit(cache=True, nogil=True, inline="always")
def triggered(world, x, y, k):
    """True when a frontal sonar reads under 0.30 m or a lateral one under 0.25 m."""
    rects = world.rects
    near_start = world.near_start
    near_items = world.near_items
    near_gap = world.near_gap
    c = cell_of(world, x, y)
    sens = world.sensors[k]
    for n in range(near_start[c], near_start[c + 1]):
        if near_gap[n] > REACH:
            break
        r = near_items[n]
        x0 = rects[r, 0]
        x1 = rects[r, 1]
        y0 = rects[r, 2]
        y1 = rects[r, 3]
        if x0 > x + REACH or x1 < x - REACH or y0 > y + REACH or y1 < y - REACH:
            continue
        for s in range(sens.shape[0]):
            ax = x + sens[s, 0]
            ay = y + sens[s, 1]
            bx = ax + sens[s, 2] * sens[s, 4]
            by = ay + sens[s, 3] * sens[s, 4]
            if min(ax, bx) > x1 or max(ax, bx) < x0 or min(ay, by) > y1 or max(ay, by) < y0:
                continue
            if segment_hits_rect(ax, ay, sens[s, 2], sens[s, 3], sens[s, 4], x0, x1, y0, y1):
                return True
    return False


@njit(cache=True, nogil=True, inline="always")
def _band_apart(ax, ay, dx, dy, length, hx, hy, tlo, thi, x0, x1, y0, y1):
    """True when the band {a + t·h + u·d : tlo ≤ t ≤ thi, 0 ≤ u ≤ length} (a sonar
    carried along a motion) clears the rectangle by more than APART."""
    ux = length * dx
    uy = length * dy
    lo_x = ax + min(tlo * hx, thi * hx) + min(0.0, ux)
    hi_x = ax + max(tlo * hx, thi * hx) + max(0.0, ux)
    lo_y = ay + min(tlo * hy, thi * hy) + min(0.0, uy)
    hi_y = ay + max(tlo * hy, thi * hy) + max(0.0, uy)
    return lo_x > x1 + APART or hi_x < x0 - APART or lo_y > y1 + APART or hi_y < y0 - APART


@njit(cache=True, nogil=True, inline="always")
def _path_apart(x, y, hx, hy, t, x0, x1, y0, y1):
    """True when the body, driven t along h from (x, y), stays more than APART clear
    of the rectangle (so disk_contact would find it farther than t)."""
    ex = x + t * hx
    ey = y + t * hy
    r = robot.BODY_RADIUS
    return (min(x, ex) - r > x1 + APART or max(x, ex) + r < x0 - APART
            or min(y, ey) - r > y1 + APART or max(y, ey) + r < y0 - APART)  # fmt: skip


@njit(cache=True, nogil=True, inline="always")
def _forward_stop(world, x, y, k, t_end):
    """How far a forward from (x, y) goes before it must stop (≤ t_end), and whether
    it stopped at a threshold (True) or got all the way to t_end (False)."""
    rects = world.rects
    near_start = world.near_start
    near_items = world.near_items
    near_gap = world.near_gap
    c = cell_of(world, x, y)
    hx = world.dirs[k, 0]
    hy = world.dirs[k, 1]
    sens = world.sensors[k]
    # The region the sonars sweep, for cheap rejection of far obstacles.
    ex = x + t_end * hx
    ey = y + t_end * hy
    bx0 = min(x, ex) - REACH
    bx1 = max(x, ex) + REACH
    by0 = min(y, ey) - REACH
    by1 = max(y, ey) + REACH
    t_stop = t_end
    reach = t_end + REACH
    for n in range(near_start[c], near_start[c + 1]):
        if near_gap[n] > reach:
            break
        r = near_items[n]
        x0 = rects[r, 0]
        x1 = rects[r, 1]
        y0 = rects[r, 2]
        y1 = rects[r, 3]
        if x0 > bx1 or x1 < bx0 or y0 > by1 or y1 < by0:
            continue
        for s in range(sens.shape[0]):
            ax = x + sens[s, 0]
            ay = y + sens[s, 1]
            if _band_apart(ax, ay, sens[s, 2], sens[s, 3], sens[s, 4], hx, hy, 0.0, t_stop,
                           x0, x1, y0, y1):  # fmt: skip
                continue
            t_in, t_out = sweep_interval(
                ax, ay, sens[s, 2], sens[s, 3], sens[s, 4],
                hx, hy, x0, x1, y0, y1, 0.0, t_stop,
            )  # fmt: skip
            if t_in <= t_out:
                t_stop = t_in
        if _path_apart(x, y, hx, hy, t_stop + CONTACT_GAP, x0, x1, y0, y1):
            continue
        t_body = disk_contact(x, y, hx, hy, robot.BODY_RADIUS, x0, x1, y0, y1) - CONTACT_GAP
        if t_body < t_stop:
            t_stop = max(t_body, 0.0)
    return t_stop, t_stop < t_end


@njit(cache=True, nogil=True, inline="always")
def _backoff_distance(world, x, y, k):
    """How far the back-off drives backwards from (x, y): to the first point past
    the cell boundary with no trigger reading, at most BACKOFF_MAX, and short of
    anything behind the robot."""
    rects = world.rects
    near_start = world.near_start
    near_items = world.near_items
    near_gap = world.near_gap
    c = cell_of(world, x, y)
    bx = -world.dirs[k, 0]
    by = -world.dirs[k, 1]
    sens = world.sensors[k]
    s_cap = robot.BACKOFF_MAX
    for n in range(near_start[c], near_start[c + 1]):
        if near_gap[n] > s_cap + robot.BODY_RADIUS:
            break
        r = near_items[n]
        if _path_apart(x, y, bx, by, s_cap + CONTACT_GAP,
                       rects[r, 0], rects[r, 1], rects[r, 2], rects[r, 3]):  # fmt: skip
            continue
        contact = disk_contact(
            x, y, bx, by, robot.BODY_RADIUS,
            rects[r, 0], rects[r, 1], rects[r, 2], rects[r, 3],
        )  # fmt: skip
        s_cap = min(s_cap, contact - CONTACT_GAP)
    if s_cap <= 0.0:
        return 0.0
    # The trigger readings hold on a union of intervals of s; step past those
    # that cover the candidate until it is free of them.
    s_goal = _cell_exit(world, x, y, bx, by)
    ax0 = min(x, x + s_cap * bx) - REACH
    ax1 = max(x, x + s_cap * bx) + REACH
    ay0 = min(y, y + s_cap * by) - REACH
    ay1 = max(y, y + s_cap * by) + REACH
    reach = s_cap + REACH
    moved = True
    while moved and s_goal < s_cap:
        moved = False
        for n in range(near_start[c], near_start[c + 1]):
            if near_gap[n] > reach:
                break
            r = near_items[n]
            x0 = rects[r, 0]
            x1 = rects[r, 1]
            y0 = rects[r, 2]
            y1 = rects[r, 3]
            if x0 > ax1 or x1 < ax0 or y0 > ay1 or y1 < ay0:
                continue
            for s in range(sens.shape[0]):
                ax = x + sens[s, 0]
                ay = y + sens[s, 1]
                if _band_apart(ax, ay, sens[s, 2], sens[s, 3], sens[s, 4], bx, by, s_goal,
                               s_cap + 1.0, x0, x1, y0, y1):  # fmt: skip
                    continue
                t_in, t_out = sweep_interval(
                    ax, ay, sens[s, 2], sens[s, 3], sens[s, 4],
                    bx, by, x0, x1, y0, y1, s_goal, s_cap + 1.0,
                )  # fmt: skip
                if t_in <= t_out and t_in <= s_goal:
                    s_goal = t_out + EPS
                    moved = True
    return min(s_goal, s_cap)


@njit(cache=True, nogil=True, inline="always")
def step(world, x, y, k, action):
    """Execute one action from pose (x, y, bin k).

    Returns (x, y, k, reward, backed_off, seconds, terminal)."""
    seconds = 0.0
    must_back_off = False
    if action == TURN_CCW:
        k = (k + 1) % HEADINGS
        seconds = TURN_SECONDS
    elif action == TURN_CW:
        k = (k + HEADINGS - 1) % HEADINGS
        seconds = TURN_SECONDS
    else:
        hx = world.dirs[k, 0]
        hy = world.dirs[k, 1]
        t_end = _cell_exit(world, x, y, hx, hy)
        t, must_back_off = _forward_stop(world, x, y, k, t_end)
        x += t * hx
        y += t * hy
        seconds = t / robot.FORWARD_SPEED
    # A forward that did not stop swept [0, t_end] free of trigger readings, so
    # only a turn needs the check at its final pose.
    backed_off = must_back_off or (action != FORWARD and triggered(world, x, y, k))
    if backed_off:
        s = _backoff_distance(world, x, y, k)
        x -= s * world.dirs[k, 0]
        y -= s * world.dirs[k, 1]
        seconds += s / robot.FORWARD_SPEED
    terminal = world.goal[cell_of(world, x, y)]
    return x, y, k, _reward(terminal, backed_off), backed_off, seconds, terminal


@njit(cache=True, nogil=True)
def free_cells(world):
    """(ny, nx) bool: cells where the robot, centred in the cell, fits and triggers no
    back-off whatever its heading."""
    free = np.zeros((world.ny, world.nx), dtype=np.bool_)
    rects = world.rects
    for j in range(world.ny):
        for i in range(world.nx):
            x = (i + 0.5) * world.cell
            y = (j + 0.5) * world.cell
            ok = True
            for r in range(rects.shape[0]):
                contact = disk_contact(x, y, 1.0, 0.0, robot.BODY_RADIUS,
                                       rects[r, 0], rects[r, 1], rects[r, 2], rects[r, 3])
                if contact <= 0.0:
                    ok = False
                    break
            k = 0
            while ok and k < HEADINGS:
                ok = not triggered(world, x, y, k)
                k += 1
            free[j, i] = ok
    return free


@njit(cache=True, nogil=True, inline="always")
def random_start(world, rng):
    """A start pose: a random reachable free cell, at its centre, with a random
    heading at its bin centre. Draws two numbers from `rng`."""
    c = world.start_cells[below(rng, world.start_cells.shape[0])]
    k = below(rng, HEADINGS)
    x = (c % world.nx + 0.5) * world.cell
    y = (c // world.nx + 0.5) * world.cell
    return x, y, k


@hot_loop
def random_walk(world, n_actions, rng):
    """Uniformly random actions from random starts, restarting at the goal: the
    benchmark's workload. Returns (goals reached, back-offs, robot seconds)."""
    x, y, k = random_start(world, rng)
    goals = 0
    backoffs = 0
    seconds = 0.0
    for _ in range(n_actions):
        x, y, k, _, backed, dt, terminal = step(world, x, y, k, below(rng, N_ACTIONS))
        backoffs += backed
        seconds += dt
        if terminal:
            goals += 1
            x, y, k = random_start(world, rng)
    return goals, backoffs, seconds
