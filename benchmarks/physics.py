"""How fast the physics engine runs, beside the fast engine, on the same lab.

    .venv/bin/python benchmarks/physics.py [MAP.toml] [ACTIONS]

Prints the physics engine's actions per second and its real-time factor (robot
seconds per wall second), with and without animation frames; the fast engine's
actions per second on the same actions (called one by one from Python) and in its
compiled random walk (the training workload); and the ratios.
"""

from __future__ import annotations

import sys
import time

from hfdlab.sim import engine
from hfdlab.sim.lab import Lab
from hfdlab.sim.physics import PhysicsEngine
from hfdlab.sim.rng import SplitMix64, seed_state

SEED = 2024
FAST_WALK = 2_000_000  # actions of the compiled random walk
FPS = 30  # animation frames per robot second


def episode_actions(lab: Lab, n: int, seed: int) -> tuple[list, list[int]]:
    """Start poses and uniformly random actions, as a random walk that restarts
    at the goal would use (the restarts are found with the fast engine)."""
    rng = SplitMix64(seed)

    def start():
        c = int(lab.world.start_cells[rng.below(lab.world.start_cells.size)])
        return (*lab.centre(c % lab.nx, c // lab.nx), rng.below(16))

    starts = {0: start()}
    actions = []
    x, y, k = starts[0]
    for step in range(n):
        a = rng.below(engine.N_ACTIONS)
        actions.append(a)
        x, y, k, _, _, _, terminal = engine.step(lab.world, x, y, k, a)
        if terminal:
            starts[step + 1] = x, y, k = start()
    return starts, actions


def time_physics(lab: Lab, starts: dict, actions: list[int], frame_dt: float | None):
    physics = PhysicsEngine(lab)
    seconds = 0.0
    frames = 0
    t0 = time.perf_counter()
    for step, a in enumerate(actions):
        if step in starts:
            physics.reset(*starts[step])
        if frame_dt is None:
            out = physics.step(a)
        else:
            shown = list(physics.run(a, frame_dt))
            frames += len(shown)
            out = shown[-1].outcome
        seconds += out.seconds
    return time.perf_counter() - t0, seconds, frames


def time_fast_steps(lab: Lab, starts: dict, actions: list[int]):
    x, y, k = starts[0]
    t0 = time.perf_counter()
    for step, a in enumerate(actions):
        if step in starts:
            x, y, k = starts[step]
        x, y, k, *_ = engine.step(lab.world, x, y, k, a)
    return time.perf_counter() - t0


def main() -> None:
    path = sys.argv[1] if len(sys.argv) > 1 else None
    n = int(sys.argv[2]) if len(sys.argv) > 2 else 3000
    lab = Lab.load(path)
    starts, actions = episode_actions(lab, n, SEED)
    engine.random_walk(lab.world, 1000, seed_state(SEED))  # compile (or load the cache)
    print(f"map: {lab.map.name} ({lab.nx} x {lab.ny} cells), {n} random actions")

    wall, robot_s, _ = time_physics(lab, starts, actions, None)
    physics_rate = n / wall
    print(
        f"physics engine, step():        {physics_rate:10,.0f} actions/s   "
        f"real-time factor {robot_s / wall:,.0f}x  ({robot_s:,.0f} robot s in {wall:.2f} s)"
    )
    wall_f, robot_f, frames = time_physics(lab, starts, actions, 1.0 / FPS)
    print(
        f"physics engine, run() {FPS} fps:  {n / wall_f:10,.0f} actions/s   "
        f"real-time factor {robot_f / wall_f:,.0f}x  ({frames / wall_f:,.0f} frames/s)"
    )

    wall_s = time_fast_steps(lab, starts, actions)
    steps_rate = n / wall_s
    print(f"fast engine, step() from Python: {steps_rate:10,.0f} actions/s")

    t0 = time.perf_counter()
    goals, backoffs, walk_s = engine.random_walk(lab.world, FAST_WALK, seed_state(SEED))
    wall_w = time.perf_counter() - t0
    walk_rate = FAST_WALK / wall_w
    print(
        f"fast engine, compiled walk:    {walk_rate:10,.0f} actions/s   "
        f"real-time factor {walk_s / wall_w:,.0f}x  ({goals} goals, "
        f"{backoffs / FAST_WALK:.1%} back-offs)"
    )
    print(
        f"ratio fast/physics: {steps_rate / physics_rate:,.0f}x action by action, "
        f"{walk_rate / physics_rate:,.0f}x compiled"
    )


if __name__ == "__main__":
    main()
