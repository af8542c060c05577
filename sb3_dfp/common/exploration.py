"""The random actions DFP collects with: epsilon-greedy, and held random actions."""

from collections.abc import Callable

import numpy as np


def epsilon_greedy(
    exploration_rate: float, n_actions: int, n_batch: int, policy_actions: Callable[[], np.ndarray]
) -> np.ndarray:
    """
    Each of ``n_batch`` rows takes a random action with probability ``exploration_rate``, the others
    the policy's (``policy_actions`` is called only when some row needs it: no forward pass otherwise).
    """
    if exploration_rate == 0.0:
        return policy_actions()
    explore = np.random.rand(n_batch) < exploration_rate
    random_actions = np.random.randint(n_actions, size=n_batch)
    if explore.all():
        return random_actions
    return np.where(explore, random_actions, policy_actions())


class HeldRandomActions:
    """
    Temporally-extended epsilon-greedy (Dabney et al., 2021, https://arxiv.org/abs/2006.01782): each
    env that holds no random action starts holding one with probability ``exploration_rate``, for a
    duration n in [1, ``max_duration``] with P(n) proportional to 1 / n^2 (a truncated zeta
    distribution); the envs holding one take it, the others the policy's action.

    :param n_envs: number of envs
    :param n_actions: number of discrete actions
    :param max_duration: the longest a random action is held
    """

    def __init__(self, n_envs: int, n_actions: int, max_duration: int) -> None:
        self.n_actions = n_actions
        self.durations = np.arange(1, max_duration + 1)
        probabilities = 1.0 / self.durations**2
        self.probabilities = probabilities / probabilities.sum()
        # Per env: the random action being held and for how many more steps
        self.actions = np.zeros(n_envs, dtype=np.int64)
        self.steps = np.zeros(n_envs, dtype=np.int64)

    def end_episodes(self, dones: np.ndarray) -> None:
        """A held random action ends with its episode."""
        self.steps[dones] = 0

    def __call__(self, exploration_rate: float, policy_actions: Callable[[], np.ndarray]) -> np.ndarray:
        starting = (self.steps == 0) & (np.random.rand(len(self.steps)) < exploration_rate)
        n_starting = int(starting.sum())
        if n_starting:
            self.steps[starting] = np.random.choice(self.durations, size=n_starting, p=self.probabilities)
            self.actions[starting] = np.random.randint(self.n_actions, size=n_starting)
        holding = self.steps > 0
        self.steps[holding] -= 1
        if holding.all():
            return self.actions.copy()
        return np.where(holding, self.actions, policy_actions())
