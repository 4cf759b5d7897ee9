"""Steps per second through Gymnasium's API beside the fast engine's own rate, in one run.

- the fast engine itself: engine.random_walk, compiled, random actions;
- one environment, `gymnasium.make("hfdlab/FEILab-v0")` with its wrappers (TimeLimit,
  OrderEnforcing, PassiveEnvChecker), `env.step(a)` from a Python loop that resets at
  the end of each episode (target ≥ 100 k steps/s), and the same unwrapped, and the
  sonar environment;
- the vector environment, `gymnasium.make_vec(..., num_envs=1024)` (target ≥ 5 M
  robot-steps/s), for both observations.

Actions are uniformly random, drawn before the clock starts; each figure is the best
of three runs. The machine's load average is printed too: the figures are wall-clock.

    .venv/bin/python benchmarks/gym.py [--steps N] [--robots N] [--vector-steps N]
"""

from __future__ import annotations

import argparse
import os
import time

import gymnasium as gym
import numpy as np

import hfdlab.sim.gym as lab_gym
from hfdlab.sim import engine
from hfdlab.sim.rng import seed_state


def best_of(runs: int, work) -> float:
    """The shortest of `runs` timings of work() (seconds)."""
    best = float("inf")
    for _ in range(runs):
        t = time.perf_counter()
        work()
        best = min(best, time.perf_counter() - t)
    return best


def engine_rate(n: int) -> float:
    lab = gym.make(lab_gym.ENV_ID).unwrapped.lab
    engine.random_walk(lab.world, 1000, seed_state(0))
    return n / best_of(3, lambda: engine.random_walk(lab.world, n, seed_state(1)))


def single_rate(env, n: int) -> float:
    actions = np.random.default_rng(0).integers(0, 3, n).tolist()
    env.reset(seed=0)

    def work():
        step, reset = env.step, env.reset
        for a in actions:
            _, _, terminated, truncated, _ = step(a)
            if terminated or truncated:
                reset()

    work()  # warm
    return n / best_of(3, work)


def vector_rate(env_id: str, robots: int, steps: int) -> float:
    env = gym.make_vec(env_id, num_envs=robots, vectorization_mode="vector_entry_point")
    actions = np.random.default_rng(0).integers(0, 3, (steps, robots))
    env.reset(seed=0)

    def work():
        step = env.step
        for a in actions:
            step(a)

    work()
    return steps * robots / best_of(3, work)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--steps", type=int, default=300_000, help="single-env steps per run")
    parser.add_argument("--robots", type=int, default=1024)
    parser.add_argument("--vector-steps", type=int, default=1_000, help="vector steps per run")
    args = parser.parse_args()
    load = os.getloadavg()[0]
    own = engine_rate(args.robots * args.vector_steps)
    wrapped = single_rate(gym.make(lab_gym.ENV_ID), args.steps)
    bare = single_rate(gym.make(lab_gym.ENV_ID).unwrapped, args.steps)
    sonar = single_rate(gym.make(lab_gym.SONAR_ENV_ID), args.steps // 3)
    vector = vector_rate(lab_gym.ENV_ID, args.robots, args.vector_steps)
    vector_sonar = vector_rate(lab_gym.SONAR_ENV_ID, args.robots, args.vector_steps // 3)

    def line(name: str, rate: float, target: float | None = None) -> None:
        goal = "" if target is None else (f"   target ≥ {target / 1e6:g} M: "
                                          + ("met" if rate >= target else "NOT met"))  # fmt: skip
        print(f"{name:<44} {rate / 1e6:8.3f} M steps/s  {rate / own:7.1%} of the engine{goal}")

    print(f"load average {load:.1f} on {os.cpu_count()} cores (wall-clock figures, best of 3)")
    line("fast engine (compiled random walk)", own)
    line("FEILab-v0 env.step (gymnasium.make)", wrapped, 100_000)
    line("FEILab-v0 env.step (unwrapped)", bare)
    line("FEILabSonar-v0 env.step (gymnasium.make)", sonar)
    line(f"FEILab-v0 vector env, {args.robots:,} robots", vector, 5_000_000)
    line(f"FEILabSonar-v0 vector env, {args.robots:,} robots", vector_sonar)


if __name__ == "__main__":
    main()
