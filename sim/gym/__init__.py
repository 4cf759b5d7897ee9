"""The lab as Gymnasium environments; importing this module registers them:
``hfdlab/FEILab-v0`` (the paper's MDP) and ``hfdlab/FEILabSonar-v0`` (sonars and pose),
each with a compiled vector environment behind ``gymnasium.make_vec``."""

from __future__ import annotations

from gymnasium.envs.registration import register, registry

from .feilab import ACTION_NAMES, MAX_EPISODE_STEPS, FEILabEnv, FEILabSonarEnv
from .vector import FEILabSonarVectorEnv, FEILabVectorEnv

ENV_ID = "hfdlab/FEILab-v0"
SONAR_ENV_ID = "hfdlab/FEILabSonar-v0"

__all__ = ["ACTION_NAMES", "ENV_ID", "MAX_EPISODE_STEPS", "SONAR_ENV_ID", "FEILabEnv",
           "FEILabSonarEnv", "FEILabSonarVectorEnv", "FEILabVectorEnv"]  # fmt: skip

_CLASSES = ((ENV_ID, "FEILabEnv", "FEILabVectorEnv"),
            (SONAR_ENV_ID, "FEILabSonarEnv", "FEILabSonarVectorEnv"))
for _id, _single, _vector in _CLASSES:
    if _id not in registry:
        register(
            id=_id,
            entry_point=f"hfdlab.sim.gym.feilab:{_single}",
            vector_entry_point=f"hfdlab.sim.gym.vector:{_vector}",
            max_episode_steps=MAX_EPISODE_STEPS,
        )
