"""MountainCar-v0 with DFP measurements."""

from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np

from sb3_dfp.common.wrappers import CumulativeReward, MeasurementWrapper

# MountainCar's gravity term: velocity += ... - GRAVITY * cos(3 * position)
_GRAVITY = 0.0025
_GOAL_POSITION = 0.5
_MAX_SPEED = 0.07
# The largest energy of any state: the height term's peak plus the top speed's kinetic term
_MAX_ENERGY = _GRAVITY / 3 + _MAX_SPEED**2 / 2


class MountainCarMeasure(CumulativeReward):
    """
    Measurements of MountainCar's state, chosen by name:

    - ``position`` and ``velocity``: the observation;
    - ``return``: the cumulative reward of the episode (the thesis' third measurement);
    - ``energy``: the mechanical energy ``0.0025 * sin(3 p) / 3 + v^2 / 2``, which grows while
      the car swings up, so it changes within DFP's horizon even far from the flag. At the flag
      it is the largest energy of any state: otherwise one more swing, which gains more energy
      than the car keeps when it stops at the flag, would beat reaching the flag.

    :param names: which measurements, in order
    """

    available = ("position", "velocity", "return", "energy")

    def __init__(self, names: Sequence[str] = ("position", "velocity", "return")) -> None:
        unknown = [name for name in names if name not in self.available]
        if unknown or not names:
            raise ValueError(f"Unknown MountainCar measurements {unknown}: choose among {self.available}.")
        super().__init__()
        self.names = tuple(names)
        self.n_measurements = len(self.names)

    def __call__(self, observation: Any, reward: float, info: dict[str, Any]) -> np.ndarray:
        (episode_return,) = super().__call__(observation, reward, info)
        # (one state: plain floats, at a fraction of of_state's numpy overhead, paid at every env step)
        values = self._values(float(observation[0]), float(observation[1]), float(episode_return))
        return np.array([values[name] for name in self.names], dtype=np.float32)

    def of_state(self, position: np.ndarray, velocity: np.ndarray, episode_return: np.ndarray) -> np.ndarray:
        """
        The measurements of any states (arrays of the same shape), for pictures of the policy.

        :return: shape ``(*position.shape, n_measurements)``
        """
        values = self._values(position, velocity, episode_return)
        return np.stack([np.broadcast_to(values[name], position.shape) for name in self.names], axis=-1)

    @staticmethod
    def _values(position: Any, velocity: Any, episode_return: Any) -> dict[str, Any]:
        """Every available measurement, of floats or of arrays."""
        energy = np.where(position >= _GOAL_POSITION, _MAX_ENERGY, _GRAVITY * np.sin(3 * position) / 3 + velocity**2 / 2)
        return {"position": position, "velocity": velocity, "return": episode_return, "energy": energy}


class MountainCarMeasurements(MeasurementWrapper):
    """
    MountainCar-v0 for DFP. As in the thesis, the measurements are [position, velocity, return]
    and the observation is not kept (every observation entry is a measurement), so the network
    has no perception module. Usable as an RL Zoo ``env_wrapper``.

    :param env: a MountainCar env
    :param measurements: which measurements (see :class:`MountainCarMeasure`)
    :param goal: the fixed goal, one weight per measurement (default: only the return counts)
    :param goal_space: draw a goal per episode instead (see :class:`~sb3_dfp.common.wrappers.MeasurementWrapper`)
    :param keep_observation: also keep [position, velocity] as the ``observation`` input
    """

    def __init__(
        self,
        env: gym.Env,
        measurements: Sequence[str] = ("position", "velocity", "return"),
        goal: Sequence[float] | None = None,
        goal_space: str | None = None,
        keep_observation: bool = False,
    ):
        measure = MountainCarMeasure(measurements)
        if goal is None:
            goal = [1.0 if name == "return" else 0.0 for name in measure.names]
        super().__init__(env, measure, goal=goal, goal_space=goal_space, keep_observation=keep_observation)


class MountainCarEnergyMeasurements(MountainCarMeasurements):
    """
    MountainCar-v0 with the thesis' measurements and the mechanical energy,
    [position, velocity, energy, return]: the energy changes within DFP's 32-step horizon while
    the car swings up, which the thesis' measurements alone do not show from the valley. The
    default goal is the shipped entry's (``hyperparams/dfp.yml``), [0, 0, 1, 4]: the return weighs
    four times the energy.

    :param env: a MountainCar env
    :param goal: the fixed goal, one weight per measurement
    :param goal_space: draw a goal per episode instead (see :class:`~sb3_dfp.common.wrappers.MeasurementWrapper`)
    :param keep_observation: also keep [position, velocity] as the ``observation`` input
    """

    def __init__(
        self,
        env: gym.Env,
        goal: Sequence[float] = (0.0, 0.0, 1.0, 4.0),
        goal_space: str | None = None,
        keep_observation: bool = False,
    ):
        super().__init__(env, ("position", "velocity", "energy", "return"), goal, goal_space, keep_observation)
