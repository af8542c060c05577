"""Acrobot-v1 with DFP measurements: the worked example of the guide "DFP on your own env"."""

from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np

from sb3_dfp.common.wrappers import CumulativeReward, MeasurementWrapper

# Acrobot's constants (gymnasium's AcrobotEnv): both links 1 kg, 1 m, centre of mass halfway, inertia 1
_GRAVITY = 9.8
_UPRIGHT_ENERGY = _GRAVITY * (1.5 + 0.5)  # both links straight up, at rest: the largest potential energy
# [height, energy, return]: energy and return, the guide's test goal that asks for the top
TOP_GOAL = (0.0, 1.0, 1.0)


class AcrobotMeasure(CumulativeReward):
    """
    Acrobot-v1's measurements, computed from its observation [cos t1, sin t1, cos t2, sin t2, w1, w2]:

    - ``height``: the tip's height ``-cos(t1) - cos(t1 + t2)``, in [-2, 2]; the episode ends (the
      goal) once it is above 1, so no state that goes on is higher than the goal;
    - ``energy``: the mechanical energy (J) of the two links, potential plus kinetic. It is kept
      without torque, so only the actions change it, and it grows swing after swing while the tip
      is still far from the line: it moves within DFP's horizon where the return does not. Capped
      at the upright-at-rest energy, which it also takes at the goal, so that reaching the goal is
      worth at least as much energy as any swing that goes on;
    - ``return``: the episode's reward so far (-1 per env step until the goal).
    """

    n_measurements = 3
    names = ("height", "energy", "return")

    def __call__(self, observation: Any, reward: float, info: dict[str, Any]) -> np.ndarray:
        (episode_return,) = super().__call__(observation, reward, info)
        cos1, sin1, cos2, sin2, w1, w2 = (float(value) for value in observation)
        cos12 = cos1 * cos2 - sin1 * sin2  # cos(t1 + t2)
        height = -cos1 - cos12
        potential = -_GRAVITY * (1.5 * cos1 + 0.5 * cos12)
        # The links' inertia matrix (gymnasium's d1, d2 and m2 lc2^2 + I2) applied to the velocities
        kinetic = 0.5 * ((3.5 + cos2) * w1**2 + 2 * (1.25 + 0.5 * cos2) * w1 * w2 + 1.25 * w2**2)
        energy = _UPRIGHT_ENERGY if height > 1.0 else min(potential + kinetic, _UPRIGHT_ENERGY)
        return np.array([height, energy, episode_return], dtype=np.float32)


class AcrobotMeasurements(MeasurementWrapper):
    """
    Acrobot-v1 for DFP: the measurements [height, energy, return] of :class:`AcrobotMeasure`, the
    env's observation kept as the perception input. Usable as an RL Zoo ``env_wrapper``.

    :param env: an Acrobot env
    :param goal: the fixed goal, one weight per measurement (default: energy and return, the
        guide's goal "top", unless ``goal_space`` is given)
    :param goal_space: draw a goal per episode instead (see :class:`~sb3_dfp.common.wrappers.MeasurementWrapper`)
    """

    def __init__(self, env: gym.Env, goal: Sequence[float] | None = None, goal_space: str | None = None):
        if goal is None and goal_space is None:
            goal = TOP_GOAL
        super().__init__(env, AcrobotMeasure, goal=goal, goal_space=goal_space)
