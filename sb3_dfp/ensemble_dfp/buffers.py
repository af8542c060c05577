"""The replay buffer of Ensemble-DFP's bootstrap: a fixed mask per stored transition and member."""

from typing import Any, NamedTuple

import numpy as np
import torch as th
from stable_baselines3.common.type_aliases import TensorDict
from stable_baselines3.common.vec_env import VecNormalize

from sb3_dfp.common.buffers import MultiHorizonReplayBuffer
from sb3_dfp.common.contract import as_float, as_int


class BootstrapReplayBufferSamples(NamedTuple):
    observations: TensorDict
    actions: th.Tensor
    targets: th.Tensor
    target_mask: th.Tensor
    # (batch, n_members): which members learn from each sampled transition
    member_mask: th.Tensor
    # As MultiHorizonReplayBufferSamples'
    later_observations: TensorDict | None = None
    later_mask: th.Tensor | None = None


class BootstrapReplayBuffer(MultiHorizonReplayBuffer):
    """
    ``MultiHorizonReplayBuffer`` whose transitions each carry a mask per ensemble member, drawn once
    when the transition is stored (Bernoulli(``bootstrap_probability``), as in Bootstrapped DQN,
    https://arxiv.org/abs/1602.04621): a member learns only from the transitions in its mask, so
    over the training every member sees its own share of the data, while a batch is still one set
    of states for all of them (their disagreement is measured on the same states).

    :param n_members: number of ensemble members
    :param bootstrap_probability: probability that a member learns from a given transition
    :param args: see :class:`~sb3_dfp.MultiHorizonReplayBuffer`
    :param kwargs: see :class:`~sb3_dfp.MultiHorizonReplayBuffer`
    """

    def __init__(self, *args: Any, n_members: int = 5, bootstrap_probability: float = 0.5, **kwargs: Any):
        super().__init__(*args, **kwargs)
        self.n_members = as_int("n_members", n_members, minimum=2)
        self.bootstrap_probability = as_float("bootstrap_probability", bootstrap_probability, low=0.0, high=1.0, low_open=True)
        self.member_masks = np.zeros((self.buffer_size, self.n_envs, self.n_members), dtype=bool)

    def add(self, *args: Any, **kwargs: Any) -> None:
        # Written before the parent moves the position on
        self.member_masks[self.pos] = np.random.rand(self.n_envs, self.n_members) < self.bootstrap_probability
        super().add(*args, **kwargs)

    def _get_samples(  # type: ignore[override]
        self,
        rows: np.ndarray,
        env_indices: np.ndarray,
        episode_end: np.ndarray,
        n_written: np.ndarray,
        env: VecNormalize | None = None,
    ) -> BootstrapReplayBufferSamples:
        samples = super()._get_samples(rows, env_indices, episode_end, n_written, env)
        member_mask = self.to_torch(self._take(self.member_masks, rows * self.n_envs + env_indices), copy=False)
        return BootstrapReplayBufferSamples(member_mask=member_mask, **samples._asdict())
