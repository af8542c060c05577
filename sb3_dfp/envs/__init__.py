from collections.abc import Callable
from typing import Any

import gymnasium as gym
from gymnasium import spaces

from sb3_dfp.common.contract import MEASUREMENTS_KEY
from sb3_dfp.common.wrappers import MeasurementWrapper
from sb3_dfp.envs.acrobot import AcrobotMeasure, AcrobotMeasurements
from sb3_dfp.envs.cartpole import CartPoleMeasure, CartPoleMeasurements
from sb3_dfp.envs.mountain_car import MountainCarEnergyMeasurements, MountainCarMeasure, MountainCarMeasurements

# String entry points: minigrid is only imported when a map is made. (The module's name avoids
# "minigrid": the RL Zoo evaluates envs whose entry point has it with stochastic actions.)
for _map_name in ("Small", "Medium", "Large"):
    gym.register(
        f"MiniGridDFP-{_map_name}-v0",
        entry_point="sb3_dfp.envs.two_goal_maps:make_map",
        kwargs={"map_name": _map_name.lower()},
    )

for _scenario in ("HealthGathering", "HealthGatheringSupreme"):
    gym.register(
        f"VizdoomDFP-{_scenario}-v1",
        entry_point="sb3_dfp.envs.vizdoom:make_health_gathering",
        kwargs={"env_id": f"Vizdoom{_scenario}-v1"},
    )

gym.register("VizdoomDFP-DefendTheCenter-v1", entry_point="sb3_dfp.envs.vizdoom:make_defend_the_center")


def _mountain_car(env: gym.Env) -> gym.Env:
    # As hyperparams/dfp.yml's MountainCar-v0 entry: an action every 4 env steps, the energy measurements
    return MountainCarEnergyMeasurements(gym.wrappers.RepeatAction(env, 4), goal=[0.0, 0.0, 1.0, 4.0])


def _lunar_lander(env: gym.Env) -> gym.Env:
    # As hyperparams/dfp.yml's LunarLander-v3 entry: an action every 4 env steps, the cumulative reward
    return MeasurementWrapper(gym.wrappers.RepeatAction(env, 4))


# The standard envs as the shipped entries wrap them; any other env uses its cumulative reward
MEASUREMENT_WRAPPERS: dict[str, Callable[[gym.Env], gym.Env]] = {
    "MountainCar-v0": _mountain_car,
    "Acrobot-v1": AcrobotMeasurements,
    "CartPole-v1": CartPoleMeasurements,
    "LunarLander-v3": _lunar_lander,
}


def make_dfp_env(env_id: str, **kwargs: Any) -> gym.Env:
    """
    The env with its DFP measurements: as the shipped hyperparameter entry makes it (MountainCar-v0:
    an action every 4 env steps, the energy measurements; Acrobot-v1: height, energy and return;
    CartPole-v1: the cart's distance to the track's edge and the return; LunarLander-v3: an action
    every 4 env steps, the return),
    the cumulative reward for another env, or
    the env as it is when it already speaks DFP (``MiniGridDFP-*``, ``VizdoomDFP-*``).

    :param env_id: gymnasium env id
    :param kwargs: passed to ``gym.make``
    """
    env = gym.make(env_id, **kwargs)
    if isinstance(env.observation_space, spaces.Dict) and MEASUREMENTS_KEY in env.observation_space.spaces:
        return env
    return MEASUREMENT_WRAPPERS.get(env_id, MeasurementWrapper)(env)


__all__ = [
    "AcrobotMeasure",
    "AcrobotMeasurements",
    "CartPoleMeasure",
    "CartPoleMeasurements",
    "MountainCarEnergyMeasurements",
    "MountainCarMeasure",
    "MountainCarMeasurements",
    "make_dfp_env",
]
