"""Many robots in one lab, stepped in compiled code through Gymnasium's vector API.

``FEILabVectorEnv(num_envs)`` is robot i = ``FEILabEnv`` (or ``FEILabSonarEnv``) seeded
``seed + i`` (or ``seed[i]``), as ``SyncVectorEnv`` seeds its copies, but one call of
:func:`kernels.step_many` moves all of them: a batch of 1,024 robots steps at the
fast engine's own rate. Its observations, rewards, flags and infos equal those of
``gymnasium.vector.SyncVectorEnv`` over the single environment, step for step.

Autoreset (``autoreset_mode``, Gymnasium's two modes):

- ``"NextStep"`` (Gymnasium's default): when robot i's episode ends (terminated or
  truncated) the step reports it as usual; on the *next* step robot i ignores its
  action, starts a new episode and reports its start: reward 0, terminated and
  truncated False, info of a reset.
- ``"SameStep"``: robot i is reset in the step that ends its episode; the step reports
  that step's reward and flags with the *new* start's observation and info, and the
  last observation and info of the episode in ``infos["final_obs"]`` (an object array,
  None for robots that did not end) and ``infos["final_info"]``, masked by
  ``infos["_final_obs"]`` / ``infos["_final_info"]``. This is how the learning loop
  itself moves on: no step is spent on a reset.

Episodes are truncated after ``max_episode_steps`` actions (default the experiment's
cap), counted here: Gymnasium's TimeLimit wraps single environments only.
``infos`` holds ``pose`` (n, 3), ``backed_off`` (n,) and ``robot_seconds`` (n,), each
with its all-True mask ``_pose`` … as SyncVectorEnv builds them. Only the fast engine
runs here (the physics engine steps one robot at a time in Python).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from hfdlab.sim.engine import N_ACTIONS
from hfdlab.sim.lab import Lab
from hfdlab.sim.rng import seed_state
from hfdlab.sim.vocabulary import BIN

from . import kernels
from .feilab import MAX_EPISODE_STEPS, make_lab, sonar_space

MAX_ENVS = 1 << 22
_POSE_SCALE = np.array([1.0, 1.0, BIN])  # a pose row (x, y, bin) to (x, y, radians)


class FEILabVectorEnv(VectorEnv):
    """``num_envs`` robots of ``hfdlab/FEILab-v0`` (``observation="state"``) or of
    ``hfdlab/FEILabSonar-v0`` (``observation="sonar"``); see the module doc."""

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": []}

    def __init__(self, num_envs: int = 1, map: str | Path | Lab | None = None,
                 engine: str = "fast", observation: str = "state",
                 max_episode_steps: int | None = None, autoreset_mode: str | AutoresetMode =
                 AutoresetMode.NEXT_STEP, map_toml: str | None = None,
                 render_mode: str | None = None):  # fmt: skip
        if engine != "fast":
            raise ValueError(f"the vector environment runs the fast engine only, not {engine!r}")
        if observation not in ("state", "sonar"):
            raise ValueError(f"unknown observation {observation!r} (choose state or sonar)")
        if render_mode is not None:
            raise ValueError("the vector environment does not render; render a single one")
        if not (isinstance(num_envs, int) and 1 <= num_envs <= MAX_ENVS):
            raise ValueError(f"num_envs = {num_envs!r} must be between 1 and {MAX_ENVS:,}")
        if max_episode_steps is None:
            max_episode_steps = MAX_EPISODE_STEPS
        if not (isinstance(max_episode_steps, int) and max_episode_steps >= 1):
            raise ValueError(f"max_episode_steps = {max_episode_steps!r} must be a whole "
                             "number ≥ 1")  # fmt: skip
        mode = AutoresetMode(autoreset_mode)
        if mode == AutoresetMode.DISABLED:
            raise ValueError("autoreset_mode Disabled is not offered: use NextStep or SameStep")
        self.metadata = {**self.metadata, "autoreset_mode": mode}
        self.lab = make_lab(map, map_toml)
        self.num_envs = num_envs
        self.max_episode_steps = max_episode_steps
        self.render_mode = None
        self._sonar = observation == "sonar"
        self._same_step = mode == AutoresetMode.SAME_STEP
        self.single_action_space = spaces.Discrete(N_ACTIONS)
        self.single_observation_space = (sonar_space(self.lab) if self._sonar
                                         else spaces.Discrete(self.lab.n_states))  # fmt: skip
        self.action_space = batch_space(self.single_action_space, num_envs)
        self.observation_space = batch_space(self.single_observation_space, num_envs)

        n, r = num_envs, kernels.N_SONARS
        self._floats, self._ints = kernels.pack(self.lab.world, kernels.sonar_table())
        self._rngs: np.ndarray | None = None
        self._poses = np.zeros((n, 3))
        self._steps = np.zeros(n, dtype=np.int64)
        self._pending = np.zeros(n, dtype=np.bool_)
        self._obs = np.zeros(n, dtype=np.int64)
        self._rewards = np.zeros(n)
        self._terminated = np.zeros(n, dtype=np.bool_)
        self._truncated = np.zeros(n, dtype=np.bool_)
        self._backed = np.zeros(n, dtype=np.bool_)
        self._seconds = np.zeros(n)
        self._readings = np.zeros((n, r) if self._sonar else (1, r))
        self._final = np.zeros((n, 5) if self._same_step else (1, 5))
        self._final_obs = np.zeros(n if self._same_step else 1, dtype=np.int64)
        self._final_readings = np.zeros((n, r) if self._same_step and self._sonar else (1, r))
        self._all = np.ones(n, dtype=np.bool_)

    def reset(self, *, seed: int | list[int] | None = None,
              options: dict[str, Any] | None = None):  # fmt: skip
        """Every robot starts a new episode. `seed` s seeds robot i with s + i (a list:
        robot i with seed[i]), as SyncVectorEnv does; without one, each robot draws from
        its own stream where it left off (seeded at random the first time)."""
        if options:
            raise ValueError(f"FEILab takes no reset options (got {sorted(options)})")
        if isinstance(seed, (list, tuple, np.ndarray)):
            seeds = [int(s) for s in seed]
            if len(seeds) != self.num_envs:
                raise ValueError(f"{len(seeds)} seeds for {self.num_envs} robots")
            super().reset(seed=seeds[0])
        else:
            super().reset(seed=seed)
            first = self.np_random_seed if seed is not None or self._rngs is None else None
            seeds = None if first is None else [first + i for i in range(self.num_envs)]
        if seeds is not None:
            for s in seeds:
                if s < 0:
                    raise ValueError(f"seed {s} must be ≥ 0")
            self._rngs = np.array([seed_state(s)[0] for s in seeds], dtype=np.uint64)
        self._pending[:] = False
        # New arrays: the last step handed its own out (see step).
        n = self.num_envs
        self._obs, self._backed, self._seconds = (np.empty(n, dtype=np.int64),
                                                  np.zeros(n, dtype=np.bool_), np.zeros(n))
        kernels.reset_many(self._floats, self._ints, self._rngs, self._sonar, self._poses,
                           self._steps, self._obs, self._readings)  # fmt: skip
        return self._observation(self._obs, self._poses, self._readings), self._infos()

    def step(self, actions):
        if self._rngs is None:
            raise gym.error.ResetNeeded("call reset() before step()")
        actions = np.asarray(actions)
        if actions.shape != (self.num_envs,):
            raise ValueError(f"actions must have shape ({self.num_envs},), not {actions.shape}")
        if actions.dtype != np.int64:
            if actions.dtype.kind not in "iub" and not (actions == actions.round()).all():
                raise ValueError("actions must be whole numbers 0 FORWARD, 1 TURN_CW, 2 TURN_CCW")
            actions = actions.astype(np.int64)
        # The kernel fills every robot's entry of these: new arrays each step, handed out
        # as they are (not copied again), and never written once handed out.
        n = self.num_envs
        obs, rewards, seconds = np.empty(n, dtype=np.int64), np.empty(n), np.empty(n)
        terminated, truncated, backed = (np.empty(n, dtype=np.bool_) for _ in range(3))
        bad = kernels.step_many(
            self._floats, self._ints, self._rngs, actions, self.max_episode_steps,
            self._same_step, self._sonar, self._poses, self._steps, self._pending, obs,
            rewards, terminated, truncated, backed, seconds,
            self._readings, self._final, self._final_obs, self._final_readings,
        )  # fmt: skip
        if bad >= 0:
            raise ValueError(f"action {int(actions[bad])} of robot {bad} is not one of "
                             "0 FORWARD, 1 TURN_CW, 2 TURN_CCW")  # fmt: skip
        self._obs, self._rewards, self._terminated, self._truncated = (obs, rewards, terminated,
                                                                       truncated)  # fmt: skip
        self._backed, self._seconds = backed, seconds
        infos = self._infos()
        if self._same_step:
            ended = terminated | truncated
            if ended.any():
                infos.update(self._final_infos(ended))
        if self._sonar:
            obs = self._observation(obs, self._poses, self._readings)
        return obs, rewards, terminated, truncated, infos

    # -- inside -----------------------------------------------------------------------

    def _observation(self, obs: np.ndarray, poses: np.ndarray, readings: np.ndarray):
        if not self._sonar:
            return obs.copy()
        out = np.empty((len(obs), kernels.N_SONARS + 3), dtype=np.float32)
        out[:, : kernels.N_SONARS] = readings
        out[:, -3:-1] = poses[:, :2]
        out[:, -1] = poses[:, 2] * BIN
        return out

    def _infos(self) -> dict[str, np.ndarray]:
        """The infos of the robots' current step: `_backed` and `_seconds` are new arrays
        of this step (or reset), handed out as they are."""
        pose = self._poses * _POSE_SCALE  # x·1 is x: only the heading bin becomes radians
        every = self._all
        return {"pose": pose, "_pose": every.copy(),
                "backed_off": self._backed, "_backed_off": every.copy(),
                "robot_seconds": self._seconds, "_robot_seconds": every.copy()}

    def _final_infos(self, ended: np.ndarray) -> dict[str, Any]:
        """SyncVectorEnv's final_obs / final_info for the robots whose episode ended."""
        final = self._final
        obs = self._observation(self._final_obs[ended], final[ended, :3],
                                self._final_readings[ended] if self._sonar else None)
        final_obs = np.full(self.num_envs, None, dtype=object)
        for slot, i in enumerate(np.flatnonzero(ended)):
            final_obs[i] = obs[slot] if self._sonar else int(obs[slot])
        pose = np.zeros((self.num_envs, 3))
        pose[ended] = final[ended, :3]
        pose[:, 2] *= BIN
        backed = np.zeros(self.num_envs, dtype=np.bool_)
        backed[ended] = final[ended, 3] != 0.0
        seconds = np.zeros(self.num_envs)
        seconds[ended] = final[ended, 4]
        info = {"pose": pose, "_pose": ended.copy(), "backed_off": backed,
                "_backed_off": ended.copy(), "robot_seconds": seconds,
                "_robot_seconds": ended.copy()}  # fmt: skip
        return {"final_obs": final_obs, "_final_obs": ended.copy(), "final_info": info,
                "_final_info": ended.copy()}  # fmt: skip


class FEILabSonarVectorEnv(FEILabVectorEnv):
    """``num_envs`` robots of ``hfdlab/FEILabSonar-v0``: FEILabVectorEnv observing sonars."""

    def __init__(self, num_envs: int = 1, map: str | Path | Lab | None = None,
                 engine: str = "fast", max_episode_steps: int | None = None,
                 autoreset_mode: str | AutoresetMode = AutoresetMode.NEXT_STEP,
                 map_toml: str | None = None, render_mode: str | None = None):  # fmt: skip
        super().__init__(num_envs, map, engine, "sonar", max_episode_steps, autoreset_mode,
                         map_toml, render_mode)  # fmt: skip
