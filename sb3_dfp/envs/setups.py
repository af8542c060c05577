"""The project's DFP setup of each env: its measurements and the DFP settings that go with them."""

from typing import Any, NamedTuple

import gymnasium as gym
from gymnasium import spaces

from sb3_dfp.common.buffers import MEASUREMENTS_KEY
from sb3_dfp.common.wrappers import MeasurementWrapper
from sb3_dfp.envs.mountain_car import MountainCarMeasurements


class EnvSetup(NamedTuple):
    """An env's DFP measurements (a wrapper and its kwargs) and the DFP settings that go with them."""

    wrapper: type[gym.Wrapper] = MeasurementWrapper
    wrapper_kwargs: dict[str, Any] | None = None
    dfp_kwargs: dict[str, Any] | None = None


# Envs with their own measurements; any other env uses its cumulative reward as the one measurement
ENV_SETUPS = {
    "MountainCar-v0": EnvSetup(
        MountainCarMeasurements,
        # The thesis' [position, velocity, return] never sees the flag within 32 steps from the valley;
        # the mechanical energy changes within the horizon while the car swings up
        dict(measurements=("position", "velocity", "energy", "return"), goal=(0.0, 0.0, 1.0, 1.0)),
        dict(measurement_scales=(0.5, 0.05, 0.0005, 10.0), batch_size=128, train_freq=16, gradient_steps=8),
    ),
}


def make_dfp_env(env_id: str, **kwargs: Any) -> gym.Env:
    """
    The env with its DFP measurements: the project's setup for it, the cumulative reward for
    another env, or the env as it is when it already speaks DFP (``MiniGridDFP-*``, ``VizdoomDFP-*``).

    :param env_id: gymnasium env id
    :param kwargs: passed to ``gym.make``
    """
    env = gym.make(env_id, **kwargs)
    if isinstance(env.observation_space, spaces.Dict) and MEASUREMENTS_KEY in env.observation_space.spaces:
        return env
    setup = ENV_SETUPS.get(env_id, EnvSetup())
    return setup.wrapper(env, **(setup.wrapper_kwargs or {}))
