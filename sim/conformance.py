"""Conformance of the two engines (SPEC §8): the fast engine is correct only if it
agrees with the physics engine.

:func:`compare` draws random poses and actions, runs :func:`engine.step` and
:meth:`PhysicsEngine.step` from each, and reports how often they agree on the next
state (cell and heading bin) and the reward, how far apart their poses end, the
worst cases, and where the disagreements lie (next to a cell boundary, a sonar
threshold, an obstacle, the back-off's 0.5 m cap).

Poses come from three sources, a third each by default:

- ``cell``: a random free cell, a uniformly random point in it where the body
  fits, a random heading bin;
- ``edge``: the same in the cells next to walls and obstacles that are not free
  (the robot fits but some heading triggers a back-off), where the stopping rules
  and the back-off are exercised;
- ``walk``: the poses a fast-engine random walk visits, which is where learning
  spends its time: right after back-offs, a micrometre past a boundary or a
  threshold.
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass, field

import numpy as np

from . import engine, robot
from .geometry import disk_contact, ray_distance
from .lab import Lab
from .physics import Outcome, PhysicsEngine, sonar_rays
from .rng import SplitMix64, derive_seed
from .robot import Action
from .vocabulary import BIN, BIN_DEGREES, HEADINGS

TOLERANCE = 0.01  # metres: poses closer than this agree
NEAR = 1e-3  # metres: "next to" a boundary, a threshold or an obstacle
# Poses this close are the same pose: if the engines still disagree on its cell,
# floating-point rounding at a cell edge decided it.
TIE = 1e-9
SOURCES = ("cell", "edge", "walk")


@dataclass(frozen=True)
class Sample:
    """A pose (x, y, heading bin k) and an action to run from it."""

    x: float
    y: float
    k: int
    action: int
    source: str  # "cell" | "edge" | "walk" (or "follow")


@dataclass(frozen=True)
class Case:
    """One sample with both engines' outcomes."""

    sample: Sample
    fast: Outcome
    physics: Outcome
    pose_error: float  # metres between the two final positions
    state_agrees: bool  # same cell and heading bin
    reward_agrees: bool
    where: tuple[str, ...] = ()  # for a disagreement: what it lies next to

    def agrees(self, tolerance: float = TOLERANCE) -> bool:
        return self.state_agrees and self.reward_agrees and self.pose_error <= tolerance

    def describe(self) -> str:
        s = self.sample
        lines = [
            f"{s.source} pose x={s.x!r} y={s.y!r} k={s.k} "
            f"({s.k * BIN_DEGREES:g}°), action {Action(s.action).name}",
            f"  fast    {_outcome_text(self.fast)}",
            f"  physics {_outcome_text(self.physics)}",
            f"  pose error {self.pose_error:.3g} m" + (f"; near {', '.join(self.where)}" if
                                                        self.where else ""),
        ]  # fmt: skip
        return "\n".join(lines)


@dataclass
class Report:
    """What :func:`compare` found."""

    map_name: str
    samples: int
    seed: int
    tolerance: float
    state_agreement: float  # share with the same next (cell, heading)
    reward_agreement: float  # share with the same reward
    agreement: float  # share agreeing on state and reward with poses within tolerance
    pose_error_mean: float
    pose_error_p99: float
    pose_error_max: float
    seconds_error_max: float  # robot seconds
    reading_error_max: float  # metres, physics sonar vs analytic ray at the sample poses
    backed_off: float  # share of samples that backed off (fast engine)
    disagreements: int  # samples that do not agree (state, reward or pose)
    worst: list[Case] = field(default_factory=list)
    where: Counter = field(default_factory=Counter)  # disagreements by what they lie next to
    by_action: Counter = field(default_factory=Counter)  # disagreements by action name

    def summary(self) -> str:
        """A few lines for a person to read."""
        lines = [
            f"{self.map_name}: {self.samples} samples (seed {self.seed}), "
            f"{self.backed_off:.1%} backed off",
            f"  next state agrees {self.state_agreement:.2%}, reward {self.reward_agreement:.2%}, "
            f"both with poses within {self.tolerance * 100:g} cm {self.agreement:.2%}",
            f"  pose error mean {self.pose_error_mean:.2e} m, 99th percentile "
            f"{self.pose_error_p99:.2e} m, max {self.pose_error_max:.2e} m",
            f"  robot seconds error max {self.seconds_error_max:.2e} s; "
            f"sonar reading error max {self.reading_error_max:.2e} m",
        ]
        if self.where:
            near = ", ".join(f"{name} {count}" for name, count in self.where.most_common())
            lines.append(f"  {self.disagreements} disagreements, next to: {near}")
            acts = ", ".join(f"{name} {count}" for name, count in self.by_action.most_common())
            lines.append(f"  by action: {acts}")
        else:
            lines.append("  no disagreements")
        if self.worst:
            lines.append("  worst cases:")
            lines += ["    " + line for c in self.worst for line in c.describe().splitlines()]
        return "\n".join(lines)


def sample_poses(
    lab: Lab, n: int, seed: int = 0, sources: tuple[str, ...] = SOURCES
) -> list[Sample]:
    """`n` seeded random samples, shared equally among `sources` (see the module
    docstring)."""
    unknown = set(sources) - set(SOURCES)
    if unknown or not sources:
        raise ValueError(f"sources must be some of {SOURCES}, not {sources!r}")
    rng = SplitMix64(derive_seed(seed, 0xC0F0))
    fits = _fits_mask(lab)
    samples: list[Sample] = []
    for m, source in enumerate(sources):
        count = n * (m + 1) // len(sources) - n * m // len(sources)
        if source == "walk":
            samples += _walk_samples(lab, count, rng)
        else:
            cells = lab.free if source == "cell" else fits & ~lab.free
            samples += _cell_samples(lab, np.flatnonzero(cells.ravel()), count, source, rng)
    return samples


def _cell_samples(lab: Lab, cells: np.ndarray, n: int, source: str, rng) -> list[Sample]:
    """Uniformly random points of the given cells where the body fits (fewer than
    `n` if such points are too rare to find)."""
    samples: list[Sample] = []
    tries = 0
    while len(samples) < n and cells.size and tries < 100 * n + 1000:
        tries += 1
        c = int(cells[rng.below(cells.size)])
        x = (c % lab.nx + rng.uniform()) * lab.cell
        y = (c // lab.nx + rng.uniform()) * lab.cell
        k = rng.below(HEADINGS)
        action = rng.below(engine.N_ACTIONS)
        if _fits(lab, x, y):
            samples.append(Sample(x, y, k, action, source))
    return samples


def _fits_mask(lab: Lab) -> np.ndarray:
    """Cells in which the body fits somewhere: those whose square, grown by the
    body's radius, is not entirely inside one rectangle."""
    fits = np.ones((lab.ny, lab.nx), dtype=bool)
    r = robot.BODY_RADIUS
    for j in range(lab.ny):
        for i in range(lab.nx):
            x0, x1 = i * lab.cell - r, (i + 1) * lab.cell + r
            y0, y1 = j * lab.cell - r, (j + 1) * lab.cell + r
            fits[j, i] = not any(
                q.x0 <= x0 and x1 <= q.x1 and q.y0 <= y0 and y1 <= q.y1 for q in lab.rects
            )
    return fits


def _walk_samples(lab: Lab, n: int, rng: SplitMix64) -> list[Sample]:
    """The poses and actions of a uniformly random walk, restarting at the goal."""
    samples = []
    x, y, k = _start(lab, rng)
    while len(samples) < n:
        action = rng.below(engine.N_ACTIONS)
        samples.append(Sample(x, y, k, action, "walk"))
        x, y, k, _, _, _, terminal = engine.step(lab.world, x, y, k, action)
        if terminal:
            x, y, k = _start(lab, rng)
    return samples


def _fits(lab: Lab, x: float, y: float) -> bool:
    return all(
        disk_contact(x, y, 1.0, 0.0, robot.BODY_RADIUS, r.x0, r.x1, r.y0, r.y1) > 0.0
        for r in lab.rects
    )


def compare(
    lab: Lab,
    n: int = 2000,
    seed: int = 0,
    *,
    sources: tuple[str, ...] = SOURCES,
    tolerance: float = TOLERANCE,
    worst: int = 5,
    physics: PhysicsEngine | None = None,
) -> Report:
    """Run both engines from `n` seeded random samples and report their agreement."""
    physics = PhysicsEngine(lab) if physics is None else physics
    samples = sample_poses(lab, n, seed, sources)
    cases = []
    reading_error = 0.0
    for s in samples:
        fast = Outcome(*engine.step(lab.world, s.x, s.y, s.k, s.action))
        physics.reset(s.x, s.y, s.k)
        reading_error = max(reading_error, _reading_error(lab, physics, s))
        phys = physics.step(s.action)
        cases.append(_case(lab, physics, s, fast, phys, tolerance))

    errors = np.array([c.pose_error for c in cases])
    bad = [c for c in cases if not c.agrees(tolerance)]
    ranked = sorted(
        cases, key=lambda c: (c.agrees(tolerance), -c.pose_error)
    )  # disagreements first, then the largest pose errors
    return Report(
        map_name=lab.map.name,
        samples=len(cases),
        seed=seed,
        tolerance=tolerance,
        state_agreement=float(np.mean([c.state_agrees for c in cases])),
        reward_agreement=float(np.mean([c.reward_agrees for c in cases])),
        agreement=float(np.mean([c.agrees(tolerance) for c in cases])),
        pose_error_mean=float(errors.mean()),
        pose_error_p99=float(np.percentile(errors, 99)),
        pose_error_max=float(errors.max()),
        seconds_error_max=max(abs(c.fast.seconds - c.physics.seconds) for c in cases),
        reading_error_max=reading_error,
        backed_off=float(np.mean([c.fast.backed_off for c in cases])),
        disagreements=len(bad),
        worst=ranked[:worst],
        where=Counter(name for c in bad for name in c.where),
        by_action=Counter(Action(c.sample.action).name for c in bad),
    )


@dataclass
class Follow:
    """What :func:`follow` found along one long run of random actions."""

    actions: int
    agreed: int  # actions on which both engines agree
    ties: int  # disagreements with poses within TIE: rounding decides the cell
    pose_error_max: float  # metres, over the agreed actions
    disagreements: list[Case] = field(default_factory=list)  # the first few, ties included

    def summary(self) -> str:
        lines = [
            f"followed {self.actions} random actions: {self.agreed} agree, "
            f"{self.ties} rounding ties, {self.actions - self.agreed - self.ties} other "
            f"disagreements; pose error max {self.pose_error_max:.2e} m"
        ]
        lines += [c.describe() for c in self.disagreements]
        return "\n".join(lines)


def follow(
    lab: Lab,
    n: int = 1000,
    seed: int = 0,
    *,
    tolerance: float = TOLERANCE,
    physics: PhysicsEngine | None = None,
    keep: int = 3,
) -> Follow:
    """Drive both engines through the same `n` random actions from the same random
    start, each from the pose it reached itself (as a replay follows a run),
    restarting both at the goal. After a disagreement the physics engine is put
    back on the fast engine's pose, and the run goes on."""
    physics = PhysicsEngine(lab) if physics is None else physics
    rng = SplitMix64(derive_seed(seed, 0xF011))
    x, y, k = _start(lab, rng)
    physics.reset(x, y, k)
    agreed = ties = 0
    worst = 0.0
    kept: list[Case] = []
    for _ in range(n):
        action = rng.below(engine.N_ACTIONS)
        fast = Outcome(*engine.step(lab.world, x, y, k, action))
        px, py, _ = physics.pose
        phys = physics.step(action)
        case = _case(lab, physics, Sample(px, py, k, action, "follow"), fast, phys, tolerance)
        if case.agrees(tolerance):
            agreed += 1
            worst = max(worst, case.pose_error)
        else:
            ties += case.pose_error <= TIE
            if len(kept) < keep:
                kept.append(case)
        x, y, k = fast.x, fast.y, fast.k
        if fast.terminal:
            x, y, k = _start(lab, rng)
        if fast.terminal or not case.agrees(tolerance):
            physics.reset(x, y, k)
    return Follow(n, agreed, ties, worst, kept)


def _start(lab: Lab, rng: SplitMix64) -> tuple[float, float, int]:
    """A start pose as episodes use: a start cell's centre, a random heading bin."""
    c = int(lab.world.start_cells[rng.below(lab.world.start_cells.size)])
    x, y = lab.centre(c % lab.nx, c // lab.nx)
    return x, y, rng.below(HEADINGS)


def _case(lab, physics, s: Sample, fast: Outcome, phys: Outcome, tolerance: float) -> Case:
    state_agrees = lab.cell_of(fast.x, fast.y) == lab.cell_of(phys.x, phys.y) and fast.k == phys.k
    reward_agrees = fast.reward == phys.reward
    error = math.hypot(fast.x - phys.x, fast.y - phys.y)
    case = Case(s, fast, phys, error, state_agrees, reward_agrees)
    if case.agrees(tolerance):
        return case
    return Case(s, fast, phys, error, state_agrees, reward_agrees, _where(lab, physics, case))


def _where(lab: Lab, physics: PhysicsEngine, case: Case) -> tuple[str, ...]:
    """What a disagreement lies next to, at the start pose or either final pose.
    (It runs the physics engine from the sample again.)"""
    s = case.sample
    poses = [(s.x, s.y, s.k), (case.fast.x, case.fast.y, case.fast.k),
             (case.physics.x, case.physics.y, case.physics.k)]  # fmt: skip
    found = []
    if case.pose_error <= TIE:
        found.append("rounding tie")
    if any(_near_boundary(lab, x, y) for x, y, _ in poses):
        found.append("cell boundary")
    if any(_near_threshold(physics, x, y, k) for x, y, k in poses):
        found.append("sonar threshold")
    if any(_clearance(lab, x, y) < NEAR for x, y, _ in poses):
        found.append("obstacle")
    stop = _backoff_start(physics, s)
    if stop is not None and any(
        out.backed_off
        and abs(math.hypot(out.x - stop[0], out.y - stop[1]) - robot.BACKOFF_MAX) < NEAR
        for out in (case.fast, case.physics)
    ):
        found.append("back-off cap")
    return tuple(found) or ("open floor",)


def _backoff_start(physics: PhysicsEngine, s: Sample) -> tuple[float, float] | None:
    """Where the physics engine's back-off began for this sample, if it backed off."""
    physics.reset(s.x, s.y, s.k)
    frames = list(physics.run(s.action, math.inf))  # no frames in motion: stops and the end
    return (frames[0].x, frames[0].y) if len(frames) > 1 else None


def _near_boundary(lab: Lab, x: float, y: float) -> bool:
    return any(min(v % lab.cell, lab.cell - v % lab.cell) < NEAR for v in (x, y))


def _near_threshold(physics: PhysicsEngine, x: float, y: float, k: int) -> bool:
    readings = physics.readings_at(x, y, k * BIN)
    return any(
        abs(readings[n] - threshold) < NEAR
        for group, threshold in ((robot.FRONTAL, robot.FRONTAL_THRESHOLD),
                                 (robot.LATERAL, robot.LATERAL_THRESHOLD))
        for n in group
    )  # fmt: skip


def _clearance(lab: Lab, x: float, y: float) -> float:
    """Distance from the body's edge to the nearest rectangle."""
    gaps = []
    for r in lab.rects:
        dx = max(r.x0 - x, 0.0, x - r.x1)
        dy = max(r.y0 - y, 0.0, y - r.y1)
        gaps.append(math.hypot(dx, dy) - robot.BODY_RADIUS)
    return min(gaps)


def _reading_error(lab: Lab, physics: PhysicsEngine, s: Sample) -> float:
    """Largest gap between the physics engine's sonar readings and analytic rays
    against every rectangle, at the sample's pose."""
    theta = s.k * BIN
    readings = physics.readings_at(s.x, s.y, theta)
    worst = 0.0
    for n, (ox, oy, dx, dy) in enumerate(sonar_rays(s.x, s.y, theta)):
        exact = min(
            (ray_distance(ox, oy, dx, dy, r.x0, r.x1, r.y0, r.y1) for r in lab.rects),
            default=math.inf,
        )
        worst = max(worst, abs(readings[n] - min(exact, robot.SONAR_RANGE)))
    return worst


def _outcome_text(o: Outcome) -> str:
    return (
        f"x={o.x!r} y={o.y!r} k={o.k} reward={o.reward:g} "
        f"backed_off={bool(o.backed_off)} seconds={o.seconds:.4f} terminal={bool(o.terminal)}"
    )
