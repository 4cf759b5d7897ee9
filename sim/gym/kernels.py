"""Compiled kernels behind the Gymnasium environments: one action of one robot, a batch
of robots in one call, and the 16 sonar readings.

Crossing from Python into compiled code costs about half a microsecond per array
argument (numba checks and unboxes each one), and the fast engine's world is a tuple
of eight arrays: 15 µs a call, more than a hundred actions cost inside. A single
environment therefore hands the kernels the world *packed* into two flat arrays
(:func:`pack`), which :func:`unpack` turns back into the same :data:`FastWorld` of
views inside compiled code, for nothing. The vector kernels take the world as it is:
one call moves every robot.
"""

from __future__ import annotations

import math

import numpy as np

from hfdlab.sim import engine, robot
from hfdlab.sim.compiled import njit
from hfdlab.sim.engine import FastWorld, hot_loop
from hfdlab.sim.vocabulary import BIN, HEADINGS, snap

N_SONARS = len(robot.SONARS)
# Slots of the pose-and-outcome buffer that the single-robot kernels fill.
X, Y, THETA, K, REWARD, BACKED_OFF, SECONDS, TERMINAL, STATE = range(9)
OUTCOME = 9  # length of that buffer, before the readings
# The header of the packed integers: how long each packed array is.
_HEADER = 6


def sonar_table() -> np.ndarray:
    """(16 headings, 16 sonars, 4): each sonar's offset from the centre and the unit
    vector of its ray in the world frame, per heading bin; the trigger sonars take the
    very numbers of the engine's own table (as the reference engine does)."""
    dirs, sensors = engine.heading_tables()
    trigger_ids = list(robot.FRONTAL) + list(robot.LATERAL)
    table = np.empty((HEADINGS, N_SONARS, 4))
    for k in range(HEADINGS):
        c, s = dirs[k]
        th = k * 2.0 * math.pi / HEADINGS
        for n in range(N_SONARS):
            if n in trigger_ids:
                table[k, n] = sensors[k, trigger_ids.index(n), :4]
                continue
            sx, sy, sdeg = (float(v) for v in robot.SONARS[n])
            sth = math.radians(sdeg)
            table[k, n] = (c * sx - s * sy, s * sx + c * sy,
                           snap(math.cos(th + sth)), snap(math.sin(th + sth)))  # fmt: skip
    return table


def rects_by_distance(world: FastWorld) -> tuple[np.ndarray, np.ndarray]:
    """Per cell, every rectangle nearest first, and its distance from the cell: a sonar
    ray can stop looking once the rest lie farther than what it has seen."""
    r = world.rects[None, :, :]
    cells = np.arange(world.nx * world.ny)
    lo_x = (cells % world.nx * world.cell)[:, None]
    lo_y = (cells // world.nx * world.cell)[:, None]
    gx = np.maximum(0.0, np.maximum(r[..., 0] - (lo_x + world.cell), lo_x - r[..., 1]))
    gy = np.maximum(0.0, np.maximum(r[..., 2] - (lo_y + world.cell), lo_y - r[..., 3]))
    gap = np.hypot(gx, gy)  # (cells, rects)
    order = np.argsort(gap, axis=1, kind="stable").astype(np.int64)
    return order, np.take_along_axis(gap, order, axis=1)


def pack(world: FastWorld, sonars: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The world, the sonar table and rects_by_distance as one float64 and one int64
    array."""
    order, gaps = rects_by_distance(world)
    floats = np.concatenate([
        [world.cell], world.rects.ravel(), world.near_gap, world.dirs.ravel(),
        world.sensors.ravel(), sonars.ravel(), gaps.ravel(),
    ]).astype(np.float64)  # fmt: skip
    header = [len(world.rects), world.nx * world.ny, len(world.near_items),
              len(world.start_cells), world.nx, world.ny]  # fmt: skip
    ints = np.concatenate([
        header, world.near_start, world.near_items, world.start_cells,
        world.goal.astype(np.int64), order.ravel(),
    ]).astype(np.int64)  # fmt: skip
    return floats, ints


@njit(cache=True, nogil=True, inline="always")
def unpack(floats, ints):
    """The world and the sonar tables (sonars, order, gaps) that :func:`pack` packed,
    as views of its arrays."""
    n_rects = ints[0]
    n_cells = ints[1]
    n_items = ints[2]
    n_starts = ints[3]
    a = 1
    rects = floats[a:a + 4 * n_rects].reshape((n_rects, 4))
    a += 4 * n_rects
    near_gap = floats[a:a + n_items]
    a += n_items
    dirs = floats[a:a + 2 * HEADINGS].reshape((HEADINGS, 2))
    a += 2 * HEADINGS
    sensors = floats[a:a + HEADINGS * 8 * 5].reshape((HEADINGS, 8, 5))
    a += HEADINGS * 8 * 5
    sonars = floats[a:a + HEADINGS * N_SONARS * 4].reshape((HEADINGS, N_SONARS, 4))
    a += HEADINGS * N_SONARS * 4
    gaps = floats[a:a + n_cells * n_rects].reshape((n_cells, n_rects))
    b = _HEADER
    near_start = ints[b:b + n_cells + 1]
    b += n_cells + 1
    near_items = ints[b:b + n_items]
    b += n_items
    start_cells = ints[b:b + n_starts]
    b += n_starts
    goal = ints[b:b + n_cells]
    b += n_cells
    order = ints[b:b + n_cells * n_rects].reshape((n_cells, n_rects))
    world = FastWorld(rects, near_start, near_items, near_gap, goal, start_cells, dirs,
                      sensors, floats[0], ints[4], ints[5])  # fmt: skip
    return world, (sonars, order, gaps)


@njit(cache=True, nogil=True, inline="always")
def _ray_cast(ox, oy, dx, dy, x0, x1, y0, y1):
    """Distance from (ox, oy) along (dx, dy) to a closed rectangle: 0 from inside it,
    else the nearest crossing of one of its edges, inf if the ray misses it. (The
    reference engine's ray_cast, compiled: the same numbers.)"""
    if x0 <= ox <= x1 and y0 <= oy <= y1:
        return 0.0
    best = math.inf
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


# How far a sonar sits from the robot's centre, at most (a reading starts there).
SONAR_OFFSET = float(np.hypot(robot.SONARS[:, 0], robot.SONARS[:, 1]).max()) + 1e-9


@njit(cache=True, nogil=True, inline="always")
def readings(world, tables, x, y, k, out):
    """The 16 sonar readings at (x, y, bin k) into out[0:16]: metres to the first
    wall or obstacle along each ray, at most the sonar range. Rectangles are met
    nearest first; once the next lies farther from the robot's cell than a ray's
    reading plus the sonar's offset, none beyond can shorten it."""
    sonars, order, gaps = tables
    rects = world.rects
    c = engine.cell_of(world, x, y)
    for n in range(N_SONARS):
        ox = x + sonars[k, n, 0]
        oy = y + sonars[k, n, 1]
        dx = sonars[k, n, 2]
        dy = sonars[k, n, 3]
        best = robot.SONAR_RANGE
        for m in range(order.shape[1]):
            if gaps[c, m] - SONAR_OFFSET > best:
                break
            r = order[c, m]
            d = _ray_cast(ox, oy, dx, dy, rects[r, 0], rects[r, 1], rects[r, 2], rects[r, 3])
            if d < best:
                best = d
        out[n] = best


@njit(cache=True, nogil=True, inline="always")
def _outcome(world, tables, x, y, k, reward, backed, seconds, terminal, with_sonar, buf):
    buf[X] = x
    buf[Y] = y
    buf[THETA] = k * BIN
    buf[K] = k
    buf[REWARD] = reward
    buf[BACKED_OFF] = backed
    buf[SECONDS] = seconds
    buf[TERMINAL] = terminal
    s = engine.state_index(world, x, y, k)
    buf[STATE] = s
    if with_sonar:
        readings(world, tables, x, y, k, buf[OUTCOME:])
    return s


@hot_loop
def reset_one(floats, ints, rng, with_sonar, buf):
    """A start pose drawn from `rng` (engine.random_start: the learning loop's draws)
    into buf; returns its state."""
    world, tables = unpack(floats, ints)
    x, y, k = engine.random_start(world, rng)
    return _outcome(world, tables, x, y, k, 0.0, False, 0.0, False, with_sonar, buf)


@hot_loop
def step_one(floats, ints, action, with_sonar, buf):
    """One action from the pose in buf, its outcome written back; returns the state."""
    world, tables = unpack(floats, ints)
    x, y, k, reward, backed, seconds, terminal = engine.step(
        world, buf[X], buf[Y], int(buf[K]), action
    )
    return _outcome(world, tables, x, y, k, reward, backed, seconds, terminal, with_sonar, buf)


@hot_loop
def readings_at(floats, ints, x, y, k, out):
    """The 16 sonar readings at a pose (for a pose that another engine produced)."""
    world, tables = unpack(floats, ints)
    readings(world, tables, x, y, k, out)


@hot_loop
def reset_many(floats, ints, rngs, with_sonar, poses, steps, obs, readings_out):
    """Draw a start pose for every robot i from its own stream rngs[i]."""
    world, tables = unpack(floats, ints)
    for i in range(rngs.shape[0]):
        x, y, k = engine.random_start(world, rngs[i:i + 1])
        poses[i, 0] = x
        poses[i, 1] = y
        poses[i, 2] = k
        steps[i] = 0
        obs[i] = engine.state_index(world, x, y, k)
        if with_sonar:
            readings(world, tables, x, y, k, readings_out[i])


@hot_loop
def step_many(
    floats, ints, rngs, actions, max_steps, same_step, with_sonar,
    poses, steps, pending, obs, rewards, terminated, truncated, backed_off, seconds,
    readings_out, final, final_obs, final_readings,
):  # fmt: skip
    """One step of every robot, with Gymnasium's autoreset (see vector.py); returns
    the index of the first action that is not 0, 1 or 2 (and moves nobody), or -1.

    Next-step mode (same_step False): a robot whose episode ended on the previous step
    (pending[i]) is reset instead of acting: its start pose, reward 0, not terminated,
    not truncated. Same-step mode: a robot whose episode ends now reports the reward,
    terminated and truncated of that step, its final observation in final_obs /
    final_readings and its final pose in final (x, y, k, backed off, seconds), and is
    reset at once, so obs holds its new start."""
    for i in range(actions.shape[0]):
        if actions[i] < 0 or actions[i] >= engine.N_ACTIONS:
            return i
    world, tables = unpack(floats, ints)
    for i in range(rngs.shape[0]):
        if pending[i]:
            pending[i] = False
            x, y, k = engine.random_start(world, rngs[i:i + 1])
            steps[i] = 0
            reward = 0.0
            backed = False
            dt = 0.0
            ended = False
            truncated[i] = False
            terminated[i] = False
        else:
            x, y, k, reward, backed, dt, terminal = engine.step(
                world, poses[i, 0], poses[i, 1], int(poses[i, 2]), actions[i]
            )
            steps[i] += 1
            terminated[i] = terminal
            truncated[i] = steps[i] >= max_steps
            ended = terminal or steps[i] >= max_steps
        rewards[i] = reward
        if ended and same_step:
            final[i, 0] = x
            final[i, 1] = y
            final[i, 2] = k
            final[i, 3] = backed
            final[i, 4] = dt
            final_obs[i] = engine.state_index(world, x, y, k)
            if with_sonar:
                readings(world, tables, x, y, k, final_readings[i])
            x, y, k = engine.random_start(world, rngs[i:i + 1])
            steps[i] = 0
            backed = False
            dt = 0.0
        elif ended:
            pending[i] = True
        poses[i, 0] = x
        poses[i, 1] = y
        poses[i, 2] = k
        backed_off[i] = backed
        seconds[i] = dt
        obs[i] = engine.state_index(world, x, y, k)
        if with_sonar:
            readings(world, tables, x, y, k, readings_out[i])
    return -1
