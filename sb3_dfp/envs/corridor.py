"""A tiny two-goal task for tests and diagnoses: a corridor with a green end and a blue end."""

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

LEFT, STAY, RIGHT = 0, 1, 2


class TwoGoalCorridor(gym.Env):
    """
    Cells 0..length-1; the agent starts in the middle. Reaching cell 0 counts a green goal,
    reaching the last cell a blue goal; either puts the agent back in the middle (the episode goes on).

    Actions: 0 left, 1 stay, 2 right. Measurements (for :class:`~sb3_dfp.MeasurementWrapper`):
    :func:`goal_counts`, [green goals, blue goals], or :func:`corridor_measurements`, which adds
    minus the steps taken (it only decreases, so a network that cannot output negative changes
    cannot predict it).

    :param length: number of cells (the agent starts at ``length // 2``)
    :param max_steps: episode length (a time-limit truncation)
    """

    def __init__(self, length: int = 7, max_steps: int = 30):
        self.length, self.max_steps = length, max_steps
        self.observation_space = spaces.Discrete(length)
        self.action_space = spaces.Discrete(3)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[int, dict[str, Any]]:
        super().reset(seed=seed)
        self.position, self.steps, self.counts = self.length // 2, 0, np.zeros(2)
        return self.position, self._info()

    def _info(self) -> dict[str, Any]:
        return {"counts": self.counts.copy(), "steps": self.steps}

    def step(self, action: int) -> tuple[int, float, bool, bool, dict[str, Any]]:
        self.position = int(np.clip(self.position + int(action) - 1, 0, self.length - 1))
        self.steps += 1
        if self.position in (0, self.length - 1):
            self.counts[int(self.position != 0)] += 1
            self.position = self.length // 2
        return self.position, 0.0, False, self.steps >= self.max_steps, self._info()


def goal_counts(observation: Any, reward: float, info: dict[str, Any]) -> np.ndarray:
    """[green goals, blue goals] reached so far."""
    return info["counts"].astype(np.float32)


def corridor_measurements(observation: Any, reward: float, info: dict[str, Any]) -> np.ndarray:
    """[green goals, blue goals, minus the steps taken]."""
    return np.array([info["counts"][0], info["counts"][1], -info["steps"]], dtype=np.float32)
