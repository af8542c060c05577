"""CartPole-v1 with DFP measurements: the cart's distance to the track's edge beside the return."""

from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np

from sb3_dfp.common.wrappers import CumulativeReward, MeasurementWrapper

# gymnasium's CartPoleEnv ends an episode once the cart is this far (m) from the centre
_TRACK_HALF_LENGTH = 2.4


class CartPoleMeasure(CumulativeReward):
    """
    CartPole-v1's measurements, from its observation [x, x', theta, theta']:

    - ``edge_distance``: how far the cart is from the nearer end of the track (m), in [0, 2.4]. The
      return grows by one a step for every action until the pole is about to fall, so it cannot tell
      the actions apart while the cart drifts towards an end (over some 200 steps in the
      benchmark's runs); this measurement changes with that drift within the horizon;
    - ``return``: the episode's reward so far (+1 a step).
    """

    n_measurements = 2
    names = ("edge_distance", "return")

    def __call__(self, observation: Any, reward: float, info: dict[str, Any]) -> np.ndarray:
        (episode_return,) = super().__call__(observation, reward, info)
        return np.array([_TRACK_HALF_LENGTH - abs(float(observation[0])), episode_return], dtype=np.float32)


class CartPoleMeasurements(MeasurementWrapper):
    """
    CartPole-v1 for DFP: the measurements [edge distance, return] of :class:`CartPoleMeasure`, the
    env's observation kept as the perception input. Usable as an RL Zoo ``env_wrapper``.

    :param env: a CartPole env
    :param goal: the fixed goal, one weight per measurement (default: both)
    """

    def __init__(self, env: gym.Env, goal: Sequence[float] = (1.0, 1.0)):
        super().__init__(env, CartPoleMeasure, goal=goal)
