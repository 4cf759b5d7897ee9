"""Demonstrations (SPEC §6) and the scripted teacher.

A demonstration is the sequence of (state, action) pairs from a start pose to
the goal, with the continuous pose before and after every action for replay.

The teacher is compiled (:func:`teacher_demonstration`, about 0.1 ms a
demonstration, so that thousands can be drawn to find sets of a given coverage);
:func:`teacher_demonstration_reference` is the same teacher in plain Python, and the
tests hold the two to the same demonstrations.
"""

from __future__ import annotations

import heapq
import math
from collections import defaultdict
from dataclasses import dataclass

import numpy as np

from hfdlab.sim import engine
from hfdlab.sim.compiled import njit
from hfdlab.sim.lab import Lab
from hfdlab.sim.rng import SplitMix64, below, derive_seed, seed_state
from hfdlab.sim.robot import Action
from hfdlab.sim.vocabulary import HEADINGS

TEACHER_MAX_ACTIONS = 5_000
LOOKAHEAD = 3  # the teacher aims at the cell this many steps down its path


@dataclass(frozen=True)
class Demonstration:
    """A teacher's run: states[t] and actions[t] for each action t, and poses[t] =
    (x, y, heading bin) before action t (poses has one row more: the end)."""

    states: np.ndarray  # (n,) int64
    actions: np.ndarray  # (n,) int64
    poses: np.ndarray  # (n + 1, 3) float64: x, y, k
    source: str = "teacher"

    def __len__(self) -> int:
        return len(self.actions)

    @property
    def reached_goal(self) -> bool:
        return len(self.actions) > 0

    def pairs(self) -> list[tuple[int, int]]:
        return list(zip(self.states.tolist(), self.actions.tolist(), strict=True))


class Recorder:
    """Builds a demonstration one action at a time (the keyboard's and the teacher's)."""

    def __init__(self, lab: Lab, x: float, y: float, k: int):
        self.lab = lab
        self.states: list[int] = []
        self.actions: list[int] = []
        self.poses: list[tuple[float, float, int]] = [(x, y, k)]

    @property
    def pose(self) -> tuple[float, float, int]:
        return self.poses[-1]

    def record(self, action: int, x: float, y: float, k: int) -> None:
        """Note that `action` was taken from the current pose and led to (x, y, k)."""
        px, py, pk = self.pose
        self.states.append(int(engine.state_index(self.lab.world, px, py, pk)))
        self.actions.append(int(action))
        self.poses.append((x, y, k))

    def finish(self, source: str) -> Demonstration:
        return Demonstration(
            np.array(self.states, dtype=np.int64),
            np.array(self.actions, dtype=np.int64),
            np.array(self.poses, dtype=np.float64).reshape(-1, 3),
            source,
        )


def goal_distances(lab: Lab) -> np.ndarray:
    """Metres from each free cell to the goal's free cells, moving between free
    cell centres (8 neighbours; Dijkstra). inf where cut off or not free."""
    dist = np.full((lab.ny, lab.nx), np.inf)
    heap = []
    for j, i in zip(*np.nonzero(lab.free & lab.goal), strict=True):
        dist[j, i] = 0.0
        heap.append((0.0, int(i), int(j)))
    heapq.heapify(heap)
    while heap:
        d, i, j = heapq.heappop(heap)
        if d > dist[j, i]:
            continue
        for di in (-1, 0, 1):
            for dj in (-1, 0, 1):
                ni, nj = i + di, j + dj
                if (di or dj) and 0 <= ni < lab.nx and 0 <= nj < lab.ny and lab.free[nj, ni]:
                    if di and dj and not (lab.free[j, ni] and lab.free[nj, i]):
                        continue
                    nd = d + lab.cell * math.hypot(di, dj)
                    if nd < dist[nj, ni]:
                        dist[nj, ni] = nd
                        heapq.heappush(heap, (nd, ni, nj))
    return dist


def _downhill(dist: np.ndarray, i: int, j: int) -> tuple[int, int]:
    """The neighbour (or the cell itself) nearest to the goal."""
    ny, nx = dist.shape
    best = (dist[j, i], i, j)
    for di in (-1, 0, 1):
        for dj in (-1, 0, 1):
            ni, nj = i + di, j + dj
            if 0 <= ni < nx and 0 <= nj < ny and dist[nj, ni] < best[0]:
                best = (dist[nj, ni], ni, nj)
    return best[1], best[2]


def _nearest_on_path(dist: np.ndarray, i: int, j: int, reach: int = 4) -> tuple[int, int]:
    """The cell itself if it lies on the free floor, else the nearest one that does."""
    if np.isfinite(dist[j, i]):
        return i, j
    ny, nx = dist.shape
    best = (math.inf, i, j)
    for nj in range(max(0, j - reach), min(ny, j + reach + 1)):
        for ni in range(max(0, i - reach), min(nx, i + reach + 1)):
            if np.isfinite(dist[nj, ni]) and math.hypot(ni - i, nj - j) < best[0]:
                best = (math.hypot(ni - i, nj - j), ni, nj)
    return best[1], best[2]


def teacher_action(lab: Lab, dist: np.ndarray, x: float, y: float, k: int) -> int:
    """What the scripted teacher does at a pose: it "tries to drive the robot directly
    to the goal", turning towards a cell a few steps down the shortest path over
    free cells and then driving forward; its path is good, not optimal."""
    i, j = lab.cell_of(x, y)
    ti, tj = _nearest_on_path(dist, i, j)
    # On the free floor look a few cells ahead; off it, first get back onto it.
    for _ in range(LOOKAHEAD if (ti, tj) == (i, j) else 1):
        ti, tj = _downhill(dist, ti, tj)
    tx, ty = lab.centre(ti, tj)
    if (ti, tj) == (i, j):  # in the goal already: head for the goal's centre
        g = lab.map.goal
        tx, ty = (g.x0 + g.x1) / 2, (g.y0 + g.y1) / 2
    want = round(math.atan2(ty - y, tx - x) / (2 * math.pi / HEADINGS)) % HEADINGS
    turn = (want - k) % HEADINGS
    if turn == 0:
        return int(Action.FORWARD)
    return int(Action.TURN_CCW if turn <= HEADINGS // 2 else Action.TURN_CW)


def teacher_demonstration_reference(lab: Lab, seed: int,
                                    dist: np.ndarray | None = None) -> Demonstration:  # fmt: skip
    """One scripted demonstration from a seeded random start pose to the goal."""
    dist = goal_distances(lab) if dist is None else dist
    x, y, k = engine.random_start(lab.world, seed_state(seed))
    rec = Recorder(lab, x, y, k)
    # A teacher caught in a loop (the same state and choice again and again, at a
    # corner it keeps cutting) tries something else, as a person would.
    seen: dict[tuple[int, int], int] = defaultdict(int)
    gen = SplitMix64(seed)
    for _ in range(TEACHER_MAX_ACTIONS):
        action = teacher_action(lab, dist, x, y, k)
        key = (int(engine.state_index(lab.world, x, y, k)), action)
        seen[key] += 1
        if seen[key] > 2:
            action = gen.below(3)
        x, y, k, _, _, _, terminal = engine.step(lab.world, x, y, k, action)
        rec.record(action, x, y, k)
        if terminal:
            return rec.finish("teacher")
    raise RuntimeError(f"the scripted teacher did not reach the goal from seed {seed}")


def teacher_demonstration(lab: Lab, seed: int, dist: np.ndarray | None = None) -> Demonstration:
    """One scripted demonstration from a seeded random start pose to the goal
    (compiled; the same as :func:`teacher_demonstration_reference`)."""
    dist = goal_distances(lab) if dist is None else dist
    g = lab.map.goal
    states = np.zeros(TEACHER_MAX_ACTIONS, dtype=np.int64)
    actions = np.zeros(TEACHER_MAX_ACTIONS, dtype=np.int64)
    poses = np.zeros((TEACHER_MAX_ACTIONS + 1, 3))
    n = _teach(lab.world, dist, (g.x0 + g.x1) / 2, (g.y0 + g.y1) / 2, seed_state(seed),
               seed_state(seed), states, actions, poses)  # fmt: skip
    if n < 0:
        raise RuntimeError(f"the scripted teacher did not reach the goal from seed {seed}")
    return Demonstration(states[:n].copy(), actions[:n].copy(), poses[: n + 1].copy(), "teacher")


@njit(cache=True, nogil=True)
def _teach(world, dist, gx, gy, start_rng, loop_rng, states, actions, poses):
    """The teacher's loop of teacher_demonstration_reference, compiled; the number of
    actions, or -1 if it did not reach the goal within the arrays' length."""
    ny, nx = dist.shape
    seen = np.zeros(nx * ny * HEADINGS * 3, dtype=np.int64)
    x, y, k = engine.random_start(world, start_rng)
    poses[0, 0], poses[0, 1], poses[0, 2] = x, y, k
    for t in range(states.shape[0]):
        action = _teacher_choice(world, dist, gx, gy, x, y, k)
        s = engine.state_index(world, x, y, k)
        seen[s * 3 + action] += 1
        if seen[s * 3 + action] > 2:
            action = below(loop_rng, 3)
        states[t], actions[t] = s, action
        x, y, k, _, _, _, terminal = engine.step(world, x, y, k, action)
        poses[t + 1, 0], poses[t + 1, 1], poses[t + 1, 2] = x, y, k
        if terminal:
            return t + 1
    return -1


@njit(cache=True, nogil=True, inline="always")
def _teacher_choice(world, dist, gx, gy, x, y, k):
    """teacher_action, compiled."""
    ny, nx = dist.shape
    c = engine.cell_of(world, x, y)
    i, j = c % nx, c // nx
    ti, tj = _nearest_on_path_compiled(dist, i, j)
    steps = LOOKAHEAD if (ti == i and tj == j) else 1
    for _ in range(steps):
        ti, tj = _downhill_compiled(dist, ti, tj)
    tx, ty = (ti + 0.5) * world.cell, (tj + 0.5) * world.cell
    if ti == i and tj == j:
        tx, ty = gx, gy
    want = int(np.rint(math.atan2(ty - y, tx - x) / (2 * math.pi / HEADINGS))) % HEADINGS
    turn = (want - k) % HEADINGS
    if turn == 0:
        return 0
    if turn <= HEADINGS // 2:
        return 2  # TURN_CCW
    return 1  # TURN_CW


@njit(cache=True, nogil=True)
def _policy(world, dist, gx, gy, out):
    ny, nx = dist.shape
    for j in range(ny):
        for i in range(nx):
            for k in range(HEADINGS):
                out[j, i, k] = _teacher_choice(world, dist, gx, gy, (i + 0.5) * world.cell,
                                               (j + 0.5) * world.cell, k)  # fmt: skip


def teacher_policy(lab: Lab, dist: np.ndarray | None = None) -> np.ndarray:
    """(ny, nx, 16): what the teacher does at each cell's centre and heading (the
    action it chooses before any loop-breaking), for comparing H with the teacher."""
    dist = goal_distances(lab) if dist is None else dist
    g = lab.map.goal
    out = np.zeros((lab.ny, lab.nx, HEADINGS), dtype=np.int64)
    _policy(lab.world, dist, (g.x0 + g.x1) / 2, (g.y0 + g.y1) / 2, out)
    return out


@njit(cache=True, nogil=True, inline="always")
def _downhill_compiled(dist, i, j):
    ny, nx = dist.shape
    best, bi, bj = dist[j, i], i, j
    for di in (-1, 0, 1):
        for dj in (-1, 0, 1):
            ni, nj = i + di, j + dj
            if 0 <= ni < nx and 0 <= nj < ny and dist[nj, ni] < best:
                best, bi, bj = dist[nj, ni], ni, nj
    return bi, bj


@njit(cache=True, nogil=True, inline="always")
def _nearest_on_path_compiled(dist, i, j):
    if np.isfinite(dist[j, i]):
        return i, j
    ny, nx = dist.shape
    best, bi, bj = np.inf, i, j
    for nj in range(max(0, j - 4), min(ny, j + 4 + 1)):
        for ni in range(max(0, i - 4), min(nx, i + 4 + 1)):
            if np.isfinite(dist[nj, ni]) and math.hypot(ni - i, nj - j) < best:
                best, bi, bj = math.hypot(ni - i, nj - j), ni, nj
    return bi, bj


def teacher_demonstrations(lab: Lab, count: int, seed: int) -> list[Demonstration]:
    """`count` scripted demonstrations from seeded random starts."""
    dist = goal_distances(lab)
    return [teacher_demonstration(lab, derive_seed(seed, n), dist) for n in range(count)]
