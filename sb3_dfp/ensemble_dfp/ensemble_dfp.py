import dataclasses
from collections.abc import Sequence
from typing import Any, ClassVar

import numpy as np
import torch as th
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.type_aliases import GymEnv, PyTorchObs, Schedule

from sb3_dfp.common.buffers import MultiHorizonReplayBuffer, MultiHorizonReplayBufferSamples
from sb3_dfp.common.contract import GOAL_KEY
from sb3_dfp.common.parameters import DEFAULT_FUTURE_STEPS, NetworkValues, as_float, as_int
from sb3_dfp.common.policies import goal_objective
from sb3_dfp.common.utils import masked_mse_loss
from sb3_dfp.dfp.dfp import DFP
from sb3_dfp.ensemble_dfp.policies import CnnPolicy, EnsembleDFPPolicy, MlpPolicy, MultiInputPolicy, most_uncertain_action


class EnsembleDFP(DFP):
    """
    Ensemble-DFP: DFP whose expectation and action streams are replicated ``ensemble_size`` times
    (the input modules are shared). While training it takes the action whose future the members
    disagree on most (see :func:`~sb3_dfp.most_uncertain_action`), with epsilon-greedy on top; at
    inference it uses the members' mean prediction and DFP's goal argmax.

    From the thesis "Solving Long Term Planning Problems with Direct Future Prediction"
    (University of Oslo, 2021), section 3.2; DFP: https://arxiv.org/abs/1611.01779

    :param policy: The policy model to use (MlpPolicy, CnnPolicy, MultiInputPolicy)
    :param env: The environment to learn from (if registered in Gym, can be str)
    :param ensemble_size: number of members
    :param min_prediction_scale: the thesis' v_l: an action's member predictions are divided by their
        largest absolute value unless it is below this threshold (near-zero predictions are noise)
    :param goal_directed_probability: the probability that a training episode (drawn per env when
        it starts) acts for its goal, as DFP does, instead of exploring by uncertainty (0: the thesis)
    :param uncertainty_exploration_end: the fraction of the training after which every episode
        that starts acts for its goal (1: the thesis, exploring until the end)
    :param kwargs: see :class:`~sb3_dfp.DFP`, whose parameters follow here in the same order
    """

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {
        "MlpPolicy": MlpPolicy,
        "CnnPolicy": CnnPolicy,
        "MultiInputPolicy": MultiInputPolicy,
    }
    policy: EnsembleDFPPolicy

    def __init__(
        self,
        policy: str | type[EnsembleDFPPolicy],
        env: GymEnv | str | None,
        ensemble_size: int = 5,
        min_prediction_scale: float = 0.05,
        goal_directed_probability: float = 0.0,
        uncertainty_exploration_end: float = 1.0,
        learning_rate: float | Schedule = 1e-4,
        buffer_size: int = 20_000,
        learning_starts: int = 1000,
        batch_size: int = 64,
        train_freq: int | tuple[int, str] = 4,
        gradient_steps: int = 1,
        future_steps: Sequence[int] = DEFAULT_FUTURE_STEPS,
        temporal_coefficients: Sequence[float] | str = "thesis",
        measurement_scales: Sequence[float] | None = None,
        measurement_input_scales: Sequence[float] | None = None,
        min_horizon: int = 1,
        lr_decay_factor: float = 0.2,
        lr_decay_fraction: float = 0.5,
        exploration_fraction: float = 0.5,
        exploration_initial_eps: float = 1.0,
        exploration_final_eps: float = 0.15,
        exploration_max_duration: int = 1,
        event_replay_fraction: float = 0.0,
        weight_averaging_tau: float = 1.0,
        replay_buffer_class: type[MultiHorizonReplayBuffer] | None = None,
        replay_buffer_kwargs: dict[str, Any] | None = None,
        stats_window_size: int = 100,
        tensorboard_log: str | None = None,
        policy_kwargs: dict[str, Any] | None = None,
        verbose: int = 0,
        seed: int | None = None,
        device: th.device | str = "auto",
        _init_setup_model: bool = True,
    ):
        super().__init__(
            policy,
            env,
            learning_rate=learning_rate,
            buffer_size=buffer_size,
            learning_starts=learning_starts,
            batch_size=batch_size,
            train_freq=train_freq,
            gradient_steps=gradient_steps,
            future_steps=future_steps,
            temporal_coefficients=temporal_coefficients,
            measurement_scales=measurement_scales,
            measurement_input_scales=measurement_input_scales,
            min_horizon=min_horizon,
            lr_decay_factor=lr_decay_factor,
            lr_decay_fraction=lr_decay_fraction,
            exploration_fraction=exploration_fraction,
            exploration_initial_eps=exploration_initial_eps,
            exploration_final_eps=exploration_final_eps,
            exploration_max_duration=exploration_max_duration,
            event_replay_fraction=event_replay_fraction,
            weight_averaging_tau=weight_averaging_tau,
            replay_buffer_class=replay_buffer_class,
            replay_buffer_kwargs=replay_buffer_kwargs,
            stats_window_size=stats_window_size,
            tensorboard_log=tensorboard_log,
            policy_kwargs=policy_kwargs,
            verbose=verbose,
            seed=seed,
            device=device,
            _init_setup_model=False,
        )
        self.ensemble_size = ensemble_size
        self.min_prediction_scale = min_prediction_scale
        self.goal_directed_probability = goal_directed_probability
        self.uncertainty_exploration_end = uncertainty_exploration_end
        # Per env: whether its current training episode acts for its goal (drawn when it starts)
        self._goal_directed_envs: np.ndarray
        if _init_setup_model:
            self._setup_model()

    def _check_hyperparameters(self) -> None:
        super()._check_hyperparameters()
        self.ensemble_size = as_int("ensemble_size (use DFP for a single predictor)", self.ensemble_size, minimum=2)
        self.min_prediction_scale = as_float("min_prediction_scale (v_l)", self.min_prediction_scale, low=0.0)
        self.goal_directed_probability = as_float(
            "goal_directed_probability", self.goal_directed_probability, low=0.0, high=1.0
        )
        self.uncertainty_exploration_end = as_float(
            "uncertainty_exploration_end", self.uncertainty_exploration_end, low=0.0, high=1.0
        )

    def _asked_network_values(self) -> NetworkValues:
        return dataclasses.replace(super()._asked_network_values(), ensemble_size=self.ensemble_size)

    def _setup_model(self) -> None:
        super()._setup_model()
        self._goal_directed_envs = np.zeros(self.n_envs, dtype=bool)

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "_goal_directed_envs"]

    def _on_episode_end(self, env_indices: np.ndarray) -> None:
        super()._on_episode_end(env_indices)
        self._goal_directed_envs[env_indices] = self._draw_goal_directed(len(env_indices))

    def _collect_actions(self, observation: PyTorchObs) -> th.Tensor:
        """
        The most uncertain action (:func:`~sb3_dfp.most_uncertain_action`), and in the episodes that act
        for their goal the goal argmax of the members' mean, from one forward pass of the trained weights.
        """
        predictions = self.policy.member_predictions(observation)
        actions = most_uncertain_action(predictions, self.min_prediction_scale)
        if self._goal_directed_envs.any():
            assert isinstance(observation, dict)
            mean_objective = goal_objective(
                predictions.mean(dim=1), observation[GOAL_KEY].float(), self.policy.temporal_coefficients
            )
            goal_directed = th.as_tensor(self._goal_directed_envs, device=actions.device)
            actions = th.where(goal_directed, mean_objective.argmax(dim=1), actions)
        return actions

    def _draw_goal_directed(self, n_episodes: int) -> np.ndarray:
        """Which of ``n_episodes`` starting now act for their goal instead of exploring by uncertainty."""
        exploring = 1.0 - self._current_progress_remaining <= self.uncertainty_exploration_end
        # The draw is made either way, so that a run's random stream does not depend on the cut-off
        draws = np.random.rand(n_episodes)
        return draws < self.goal_directed_probability if exploring else np.ones(n_episodes, dtype=bool)

    def _prediction_loss(
        self, replay_data: MultiHorizonReplayBufferSamples, with_statistics: bool = True
    ) -> tuple[th.Tensor, dict[str, float]]:
        # One shared batch; each member learns as one DFP would
        predictions = self.policy.member_predictions(replay_data.observations)
        index = replay_data.actions.long().view(-1, 1, 1, 1, 1).expand(-1, self.ensemble_size, 1, *predictions.shape[3:])
        taken = predictions.gather(2, index).squeeze(2)
        scaled_targets = replay_data.targets.unsqueeze(1) / self.policy.measurement_scales
        loss = masked_mse_loss(taken, scaled_targets, replay_data.target_mask.unsqueeze(1))
        if not with_statistics:
            return loss, {}
        # The members' disagreement on the same states, in scaled units: it fades as they learn
        disagreement = predictions.detach().var(dim=1, unbiased=False).mean().item()
        return loss, {**self._statistics(predictions.mean(dim=1), replay_data), "ensemble_variance": disagreement}

    def predict_member_futures(self, observation: dict[str, np.ndarray]) -> np.ndarray:
        """
        Every member's predicted changes of the measurements, in measurement units, with the trained
        weights (those that explore while collecting).

        :param observation: a dict observation, of one env or of a VecEnv
        :return: shape (n_envs, ensemble_size, n_actions, len(future_steps), n_measurements),
            without the first dimension for the observation of a single env
        """
        return self._in_measurement_units(observation, self.policy.member_predictions)
