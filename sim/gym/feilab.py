"""The lab as Gymnasium environments: ``hfdlab/FEILab-v0`` (the paper's MDP, the state
index as the observation) and ``hfdlab/FEILabSonar-v0`` (the same robot, observed by
its 16 sonars and its pose, for function approximation).

Both are the world of SPEC §2–4 seen through a standard API, and nothing of learning:
an action is FORWARD, TURN_CW or TURN_CCW executed until the discrete state changes
(the fast engine's semantics, or the physics engine's), the reward −1 / −50 after a
back-off / +1000 in the goal, ``terminated`` when the robot's cell lies in the goal.
``truncated`` comes from Gymnasium's TimeLimit at ``max_episode_steps`` (registered as
the experiment's cap, 100,000 actions).

Seeding: ``reset(seed=s)`` seeds the stream of start poses, SplitMix64 seeded with s,
from which every following ``reset()`` draws with ``engine.random_start``: exactly the
start poses that the learning loop meets for the same stream, e.g.
``s = derive_seed(seed, session, STREAM_STARTS)`` for a session of ``hfdlab train``. The
actions themselves are deterministic, so the same seed and actions give the same
episodes, bit for bit.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from hfdlab.sim import robot
from hfdlab.sim.engine import N_ACTIONS
from hfdlab.sim.lab import Lab
from hfdlab.sim.maps import parse_map
from hfdlab.sim.rng import seed_state
from hfdlab.sim.robot import Action
from hfdlab.sim.vocabulary import BIN

from . import kernels, render
from .kernels import BACKED_OFF, OUTCOME, REWARD, SECONDS, STATE, TERMINAL, THETA, K, X, Y

ENGINES = ("fast", "physics")
# The experiment's cap on an episode (core.params.Params.max_steps; sim cannot import it).
MAX_EPISODE_STEPS = 100_000
ACTION_NAMES = tuple(a.name for a in Action)  # FORWARD, TURN_CW, TURN_CCW
# The sonar observation: 16 readings, then the pose.
SONAR_OBSERVATION = tuple(f"sonar {n}" for n in range(kernels.N_SONARS)) + ("x", "y", "theta")


def make_lab(map: str | Path | Lab | None = None, map_toml: str | None = None) -> Lab:
    """The lab of an environment: a map file (None: the built-in lab), a ready Lab, or
    a map's TOML text (how a dataset names its map wherever it is read)."""
    if map_toml is not None:
        if map is not None:
            raise ValueError("give map= or map_toml=, not both")
        return Lab.from_map(parse_map(map_toml, "map_toml"))
    if isinstance(map, Lab):
        return map
    return Lab.load(map)


class _Robot(gym.Env):
    """What both observations share: the lab, the engine, seeding, info and rendering."""

    metadata = {"render_modes": ["ansi", "rgb_array"], "render_fps": 4}
    _sonar = False

    def __init__(self, map: str | Path | Lab | None = None, engine: str = "fast",
                 render_mode: str | None = None, map_toml: str | None = None):  # fmt: skip
        if engine not in ENGINES:
            raise ValueError(f"unknown engine {engine!r} (choose from {', '.join(ENGINES)})")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"unknown render_mode {render_mode!r} "
                             f"(choose from {', '.join(self.metadata['render_modes'])})")
        self.lab = make_lab(map, map_toml)
        self.engine = engine
        self.render_mode = render_mode
        self.action_space = spaces.Discrete(N_ACTIONS)
        self._floats, self._ints = kernels.pack(self.lab.world, kernels.sonar_table())
        self._buf = np.zeros(OUTCOME + kernels.N_SONARS)
        self._rng: np.ndarray | None = None
        self._physics = None
        if engine == "physics":
            from hfdlab.sim.physics import PhysicsEngine

            self._physics = PhysicsEngine(self.lab)
        self._steps = 0
        self._trail: list[tuple[float, float]] = []
        self._kinds = render.cell_kinds(self.lab) if render_mode else None
        self._room = None

    # -- the API --------------------------------------------------------------------

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        """A start pose from the stream; `seed` starts the stream anew (module doc)."""
        super().reset(seed=seed)
        if options:
            raise ValueError(f"FEILab takes no reset options (got {sorted(options)})")
        if seed is not None or self._rng is None:
            self._rng = seed_state(self.np_random_seed)
        s = kernels.reset_one(self._floats, self._ints, self._rng, self._sonar, self._buf)
        if self._physics is not None and self._sonar:
            self._physics_readings()
        self._steps = 0
        self._trail = []
        if self.render_mode is not None:
            self._trail.append((self._buf[X], self._buf[Y]))
        return self._observation(s), self._info()

    def step(self, action):
        if self._rng is None:
            raise gym.error.ResetNeeded("call reset() before step()")
        a = int(action)
        if a != action or not 0 <= a < N_ACTIONS:
            raise ValueError(f"action {action!r} is not one of 0 FORWARD, 1 TURN_CW, 2 TURN_CCW")
        if self._physics is None:
            s = kernels.step_one(self._floats, self._ints, a, self._sonar, self._buf)
        else:
            s = self._physics_step(a)
        self._steps += 1
        x, y, _, _, reward, backed, seconds, terminal, _ = self._buf[:OUTCOME].tolist()
        if self.render_mode is not None:
            self._trail.append((x, y))
        info = {"pose": self._buf[:3].copy(), "backed_off": backed != 0.0, "robot_seconds": seconds}
        return self._observation(s), reward, terminal != 0.0, False, info

    def render(self):
        if self.render_mode is None:
            gym.logger.warn("render() needs render_mode='ansi' or 'rgb_array' at make()")
            return None
        buf = self._buf
        pose = None if self._rng is None else (buf[X], buf[Y], buf[THETA])
        if self.render_mode == "ansi":
            status = ""
            if pose is not None:
                status = (f"step {self._steps:,}  x {pose[0]:.3f} m  y {pose[1]:.3f} m  "
                          f"θ {math.degrees(pose[2]):.1f}°  reward {buf[REWARD]:g}"
                          + ("  backed off" if buf[BACKED_OFF] else ""))  # fmt: skip
            return render.text(self.lab, self._kinds, pose, self._trail[:-1], status)
        if self._room is None:
            self._room = render.room_raster(self.lab, self._kinds)
        return render.raster(self.lab, self._room, pose, self._trail, bool(buf[BACKED_OFF]))

    def get_action_meanings(self) -> list[str]:
        """The paper's names of the actions, by index (as Atari environments offer)."""
        return list(ACTION_NAMES)

    # -- inside -----------------------------------------------------------------------

    def _info(self) -> dict[str, Any]:
        """The info of a reset: the start pose (x, y in metres, θ in radians)."""
        return {"pose": self._buf[:3].copy(), "backed_off": False, "robot_seconds": 0.0}

    def _physics_step(self, a: int) -> int:
        """One action on the physics engine, from the pose the last one left (placed
        anew, as training on the physics engine does)."""
        buf = self._buf
        k = int(buf[K])
        self._physics.reset(buf[X], buf[Y], k)
        x, y, k, reward, backed, seconds, terminal = self._physics.step(a)
        buf[X], buf[Y], buf[THETA], buf[K] = x, y, k * BIN, k
        buf[REWARD], buf[BACKED_OFF] = reward, backed
        buf[SECONDS], buf[TERMINAL] = seconds, terminal
        s = self.lab.pose_state(x, y, k * BIN)
        buf[STATE] = s
        if self._sonar:
            self._physics_readings()
        return s

    def _physics_readings(self) -> None:
        buf = self._buf
        buf[OUTCOME:] = self._physics.readings_at(buf[X], buf[Y], buf[THETA])

    def _observation(self, s: int):
        raise NotImplementedError


class FEILabEnv(_Robot):
    """``hfdlab/FEILab-v0``: the paper's MDP. The observation is the state index
    ``(j·nx + i)·16 + k`` (cell column i, row j, heading bin k), ``Discrete(n_states)``;
    the actions ``Discrete(3)`` are FORWARD, TURN_CW, TURN_CCW (``ACTION_NAMES``).
    ``info`` holds the pose (x, y in metres, θ in radians), whether the action ended in
    a back-off, and the robot seconds it took."""

    def __init__(self, map: str | Path | Lab | None = None, engine: str = "fast",
                 render_mode: str | None = None, map_toml: str | None = None):  # fmt: skip
        super().__init__(map, engine, render_mode, map_toml)
        self.observation_space = spaces.Discrete(self.lab.n_states)

    def _observation(self, s: int) -> int:
        return int(s)


class FEILabSonarEnv(_Robot):
    """``hfdlab/FEILabSonar-v0``: the same robot and rewards, observed as a float32 Box of
    19 numbers (``SONAR_OBSERVATION``): the 16 sonar readings in metres, in [0, 5]
    (sonar 0–7 at the front, 8–15 at the back, Stage's pioneer.inc order), then the
    pose: x in [0, width] m, y in [0, height] m, θ in [0, 2π) radians at a heading
    bin's centre (a multiple of 22.5°)."""

    _sonar = True

    def __init__(self, map: str | Path | Lab | None = None, engine: str = "fast",
                 render_mode: str | None = None, map_toml: str | None = None):  # fmt: skip
        super().__init__(map, engine, render_mode, map_toml)
        self.observation_space = sonar_space(self.lab)

    def _observation(self, s: int) -> np.ndarray:
        buf = self._buf
        obs = np.empty(kernels.N_SONARS + 3, dtype=np.float32)
        obs[: kernels.N_SONARS] = buf[OUTCOME:]
        obs[-3:] = buf[:3]
        return obs


def sonar_space(lab: Lab) -> spaces.Box:
    """The documented bounds of the sonar observation on a lab."""
    n = kernels.N_SONARS
    low = np.zeros(n + 3, dtype=np.float32)
    pose = [lab.map.width, lab.map.height, 2.0 * math.pi]
    high = np.concatenate([np.full(n, robot.SONAR_RANGE), pose]).astype(np.float32)
    return spaces.Box(low, high, dtype=np.float32)
