"""The env each id makes for DFP, for the tools that make an env by its id (pictures)."""

from typing import Any

import gymnasium as gym
from gymnasium import spaces

from sb3_dfp.common.contract import MEASUREMENTS_KEY
from sb3_dfp.common.wrappers import MeasurementWrapper
from sb3_dfp.envs.mountain_car import MountainCarEnergyMeasurements

# Envs with their own measurements (as in hyperparams/dfp.yml); any other env uses its cumulative reward
MEASUREMENT_WRAPPERS: dict[str, type[MeasurementWrapper]] = {"MountainCar-v0": MountainCarEnergyMeasurements}


def make_dfp_env(env_id: str, **kwargs: Any) -> gym.Env:
    """
    The env with its DFP measurements: the project's for it, the cumulative reward for another
    env, or the env as it is when it already speaks DFP (``MiniGridDFP-*``, ``VizdoomDFP-*``).

    :param env_id: gymnasium env id
    :param kwargs: passed to ``gym.make``
    """
    env = gym.make(env_id, **kwargs)
    if isinstance(env.observation_space, spaces.Dict) and MEASUREMENTS_KEY in env.observation_space.spaces:
        return env
    return MEASUREMENT_WRAPPERS.get(env_id, MeasurementWrapper)(env)
