"""Steps per second through Gymnasium's API beside the fast engine's own rate, in one run.

- the fast engine itself: engine.random_walk, compiled, random actions;
- one environment, `gymnasium.make("hfdlab/FEILab-v0")` with its wrappers (TimeLimit,
  OrderEnforcing, PassiveEnvChecker), `env.step(a)` from a Python loop that resets at
  the end of each episode (target ≥ 100 k steps/s), and the same unwrapped, and the
  sonar environment;
- the vector environment, `gymnasium.make_vec(..., num_envs=1024)` (target ≥ 5 M
  robot-steps/s), for both observations, beside Gymnasium's own vectorised CartPole
  (`gymnasium.make_vec("CartPole-v1", num_envs=1024)`: its numpy CartPoleVectorEnv, or
  SyncVectorEnv where the installed Gymnasium has none) at as many envs, and the ratio
  of the two (target ≥ 1.0×).

Actions are uniformly random, drawn before the clock starts; each figure is the best
of three runs, by the wall clock and by the process's CPU time (on a machine shared
with other work, the second says more; the load average is printed too). The vector
env and CartPole take turns, `--turns` runs each (best of them), so that other load
on the machine falls on both alike.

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


def best_of(runs: int, work) -> tuple[float, float]:
    """The shortest wall-clock and the shortest CPU time of `runs` runs of work() (s)."""
    wall = cpu = float("inf")
    for _ in range(runs):
        t, c = time.perf_counter(), time.process_time()
        work()
        wall = min(wall, time.perf_counter() - t)
        cpu = min(cpu, time.process_time() - c)
    return wall, cpu


def rates(n: int, times: tuple[float, float]) -> tuple[float, float]:
    return n / times[0], n / times[1]


def engine_rate(n: int) -> tuple[float, float]:
    lab = gym.make(lab_gym.ENV_ID).unwrapped.lab
    engine.random_walk(lab.world, 1000, seed_state(0))
    return rates(n, best_of(3, lambda: engine.random_walk(lab.world, n, seed_state(1))))


def single_rate(env, n: int) -> tuple[float, float]:
    actions = np.random.default_rng(0).integers(0, 3, n).tolist()
    env.reset(seed=0)

    def work():
        step, reset = env.step, env.reset
        for a in actions:
            _, _, terminated, truncated, _ = step(a)
            if terminated or truncated:
                reset()

    work()  # warm
    return rates(n, best_of(3, work))


def vector_work(env_id: str, robots: int, steps: int, mode: str = "vector_entry_point"):
    """`steps` steps of uniformly random actions (drawn beforehand) of a vector env."""
    env = gym.make_vec(env_id, num_envs=robots, vectorization_mode=mode)
    actions = np.random.default_rng(0).integers(0, env.single_action_space.n, (steps, robots))
    env.reset(seed=0)

    def work():
        step = env.step
        for a in actions:
            step(a)

    work()
    return work


def vector_rate(env_id: str, robots: int, steps: int,
                mode: str = "vector_entry_point") -> tuple[float, float]:  # fmt: skip
    return rates(steps * robots, best_of(3, vector_work(env_id, robots, steps, mode)))


def head_to_head(works: dict, n: int, turns: int) -> dict[str, tuple[float, float]]:
    """The best of `turns` runs of each work, the works taking turns (so that a burst of
    other load on the machine falls on both alike): rates by wall and by CPU."""
    best = {name: (float("inf"), float("inf")) for name in works}
    for _ in range(turns):
        for name, work in works.items():
            wall, cpu = best_of(1, work)
            best[name] = (min(best[name][0], wall), min(best[name][1], cpu))
    return {name: rates(n, times) for name, times in best.items()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--steps", type=int, default=300_000, help="single-env steps per run")
    parser.add_argument("--robots", type=int, default=1024)
    parser.add_argument("--vector-steps", type=int, default=1_000, help="vector steps per run")
    parser.add_argument("--turns", type=int, default=9,
                        help="runs of the vector env and CartPole, in turns (best of them)")
    args = parser.parse_args()
    load = os.getloadavg()[0]
    own = engine_rate(args.robots * args.vector_steps)
    wrapped = single_rate(gym.make(lab_gym.ENV_ID), args.steps)
    bare = single_rate(gym.make(lab_gym.ENV_ID).unwrapped, args.steps)
    sonar = single_rate(gym.make(lab_gym.SONAR_ENV_ID), args.steps // 3)
    vector_sonar = vector_rate(lab_gym.SONAR_ENV_ID, args.robots, args.vector_steps // 3)
    own_vector = gym.envs.registry["CartPole-v1"].vector_entry_point is not None
    paired = head_to_head({
        "lab": vector_work(lab_gym.ENV_ID, args.robots, args.vector_steps),
        "cartpole": vector_work("CartPole-v1", args.robots, args.vector_steps,
                                "vector_entry_point" if own_vector else "sync"),
    }, args.robots * args.vector_steps, args.turns)  # fmt: skip
    vector, cartpole = paired["lab"], paired["cartpole"]

    def line(name: str, rate: tuple[float, float], target: float | None = None) -> None:
        (wall, cpu), (own_wall, own_cpu) = rate, own
        goal = "" if target is None else (f"   target ≥ {target / 1e6:g} M: wall "
                                          + ("met" if wall >= target else "NOT met") + ", cpu "
                                          + ("met" if cpu >= target else "NOT met"))  # fmt: skip
        print(f"{name:<42} {wall / 1e6:7.3f} {cpu / 1e6:7.3f}   {wall / own_wall:6.1%} "
              f"{cpu / own_cpu:6.1%}{goal}")

    print(f"load average {load:.1f} on {os.cpu_count()} cores; best of 3 runs")
    print(f"{'':<42} {'M steps/s':>15}   {'of the engine':>13}")
    print(f"{'':<42} {'wall':>7} {'cpu':>7}   {'wall':>6} {'cpu':>6}")
    line("fast engine (compiled random walk)", own)
    line("FEILab-v0 env.step (gymnasium.make)", wrapped, 100_000)
    line("FEILab-v0 env.step (unwrapped)", bare)
    line("FEILabSonar-v0 env.step (gymnasium.make)", sonar)
    line(f"FEILab-v0 vector env, {args.robots:,} robots", vector, 5_000_000)
    line(f"FEILabSonar-v0 vector env, {args.robots:,} robots", vector_sonar)
    kind = "CartPoleVectorEnv" if own_vector else "SyncVectorEnv"
    line(f"CartPole-v1 {kind}, {args.robots:,} envs", cartpole)
    print(f"FEILab-v0 vector env / CartPole-v1 {kind}: wall {vector[0] / cartpole[0]:.2f}×, "
          f"cpu {vector[1] / cartpole[1]:.2f}×   target ≥ 1.0×; load average "
          f"{os.getloadavg()[0]:.1f}")  # fmt: skip


if __name__ == "__main__":
    main()
