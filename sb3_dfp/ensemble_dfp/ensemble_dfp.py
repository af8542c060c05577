from typing import Any, ClassVar

import numpy as np
import torch as th
from stable_baselines3.common.policies import BasePolicy

from sb3_dfp.common.buffers import MultiHorizonReplayBuffer, MultiHorizonReplayBufferSamples
from sb3_dfp.common.contract import as_float, as_int, check_choice
from sb3_dfp.dfp.dfp import DFP
from sb3_dfp.ensemble_dfp.buffers import BootstrapReplayBuffer, BootstrapReplayBufferSamples
from sb3_dfp.ensemble_dfp.policies import EXPLORATION_SCORES, CnnPolicy, EnsembleDFPPolicy, MlpPolicy, MultiInputPolicy


class EnsembleDFP(DFP):
    """
    Ensemble-DFP: DFP whose expectation and action streams are replicated ``ensemble_size`` times
    (the input modules are shared). While training it is purely exploratory: it takes the action
    whose future the members disagree on most (see :func:`~sb3_dfp.most_uncertain_action`), with
    epsilon-greedy on top; at inference it uses the members' mean prediction and DFP's goal argmax.

    From the thesis "Solving Long Term Planning Problems with Direct Future Prediction"
    (University of Oslo, 2021), section 3.2; DFP: https://arxiv.org/abs/1611.01779

    :param ensemble_size: number of members
    :param min_prediction_scale: the thesis' v_l: an action's member predictions are divided by their
        largest absolute value unless it is below this threshold (near-zero predictions are noise)
    :param uncertainty_exploration: explore by the most uncertain action (the thesis); if False,
        by the ordinary goal-directed policy, to compare the two
    :param exploration_score: how the uncertainty is measured: ``"thesis"`` (the variance of all the
        members' normalised predictions, with v_l) or ``"disagreement"`` (the members' variance per
        output, in scaled units), see :func:`~sb3_dfp.ensemble_dfp.policies.exploration_scores`
    :param goal_directed_episodes: the fraction of training episodes (drawn per env when an episode
        starts) that act for their goal, as DFP does (goal argmax, epsilon-greedy), instead of
        exploring by uncertainty; 0, the thesis, explores in every episode. Once the members predict a
        rare measurement change, these episodes go back for it, so it is met again and kept in the data
    :param uncertainty_exploration_fraction: the fraction of the training (of ``total_timesteps``)
        whose episodes may explore by uncertainty; every episode that starts after it acts for its
        goal, so that the data the final predictions learn from is the greedy policy's own (DFP's
        predictions are of the behaviour's future). 1.0, the thesis, explores until the end
    :param bootstrap: give each member its own share of the data (a ``BootstrapReplayBuffer``: a
        mask per stored transition and member, Bernoulli(0.5), or ``bootstrap_probability`` in
        ``replay_buffer_kwargs``); the batches are still shared
    :param kwargs: every parameter of :class:`~sb3_dfp.DFP`
    """

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {
        "MlpPolicy": MlpPolicy,
        "CnnPolicy": CnnPolicy,
        "MultiInputPolicy": MultiInputPolicy,
    }
    policy: EnsembleDFPPolicy
    owned_policy_kwargs = (
        *DFP.owned_policy_kwargs,
        "ensemble_size",
        "min_prediction_scale",
        "uncertainty_exploration",
        "exploration_score",
    )
    owned_replay_buffer_kwargs = (*DFP.owned_replay_buffer_kwargs, "n_members")
    ensemble = True
    network_shape_parameters = (*DFP.network_shape_parameters, "ensemble_size")

    def __init__(
        self,
        policy: str | type[EnsembleDFPPolicy],
        env: Any,
        ensemble_size: int = 5,
        min_prediction_scale: float = 0.05,
        uncertainty_exploration: bool = True,
        exploration_score: str = "thesis",
        goal_directed_episodes: float = 0.0,
        uncertainty_exploration_fraction: float = 1.0,
        bootstrap: bool = False,
        _init_setup_model: bool = True,
        **kwargs: Any,
    ):
        super().__init__(policy, env, _init_setup_model=False, **kwargs)
        self.ensemble_size = ensemble_size
        self.min_prediction_scale = min_prediction_scale
        self.uncertainty_exploration = uncertainty_exploration
        self.exploration_score = exploration_score
        self.goal_directed_episodes = goal_directed_episodes
        self.uncertainty_exploration_fraction = uncertainty_exploration_fraction
        self.bootstrap = bootstrap
        self._goal_directed_envs: np.ndarray | None = None
        if _init_setup_model:
            self._setup_model()

    def _check_hyperparameters(self) -> None:
        super()._check_hyperparameters()
        self.ensemble_size = as_int("ensemble_size (use DFP for a single predictor)", self.ensemble_size, minimum=2)
        self.min_prediction_scale = as_float("min_prediction_scale (v_l)", self.min_prediction_scale, low=0.0)
        self.exploration_score = check_choice("exploration_score", self.exploration_score, EXPLORATION_SCORES)
        self.goal_directed_episodes = as_float("goal_directed_episodes", self.goal_directed_episodes, low=0.0, high=1.0)
        self.uncertainty_exploration_fraction = as_float(
            "uncertainty_exploration_fraction", self.uncertainty_exploration_fraction, low=0.0, high=1.0
        )
        if self.bootstrap and not issubclass(self.replay_buffer_class, BootstrapReplayBuffer):  # type: ignore[arg-type]
            if self.replay_buffer_class is not MultiHorizonReplayBuffer:
                raise ValueError(
                    f"bootstrap=True needs a BootstrapReplayBuffer (or a subclass), got {self.replay_buffer_class}."
                )
            self.replay_buffer_class = BootstrapReplayBuffer

    def _owned_policy_kwargs(self) -> dict[str, Any]:
        return dict(
            super()._owned_policy_kwargs(),
            ensemble_size=self.ensemble_size,
            min_prediction_scale=self.min_prediction_scale,
            uncertainty_exploration=self.uncertainty_exploration,
            exploration_score=self.exploration_score,
        )

    def _owned_replay_buffer_kwargs(self) -> dict[str, Any]:
        owned = super()._owned_replay_buffer_kwargs()
        if issubclass(self.replay_buffer_class, BootstrapReplayBuffer):  # type: ignore[arg-type]
            owned["n_members"] = self.ensemble_size
        return owned

    @classmethod
    def _check_load_overrides(cls, saved: dict[str, Any], overrides: dict[str, Any]) -> None:
        super()._check_load_overrides(saved, overrides)
        if "ensemble_size" in overrides and overrides["ensemble_size"] != saved["ensemble_size"]:
            raise ValueError(
                f"The saved network has {saved['ensemble_size']} members, got ensemble_size={overrides['ensemble_size']} "
                "at load: keep it, or train a new model."
            )

    def _setup_learn(self, total_timesteps: int, *args: Any, **kwargs: Any) -> tuple[int, Any]:
        result = super()._setup_learn(total_timesteps, *args, **kwargs)
        if self._goal_directed_envs is None or len(self._goal_directed_envs) != self.n_envs:
            self._goal_directed_envs = self._draw_goal_directed(self.n_envs)
        return result

    def _sample_action(self, *args: Any, **kwargs: Any) -> tuple[np.ndarray, np.ndarray]:
        # The policy reads which envs are in a goal-directed episode for this one call
        self.policy.goal_directed_rows = self._goal_directed_envs
        try:
            return super()._sample_action(*args, **kwargs)
        finally:
            self.policy.goal_directed_rows = None

    def _store_transition(
        self,
        replay_buffer: Any,
        buffer_action: np.ndarray,
        new_obs: Any,
        reward: np.ndarray,
        dones: np.ndarray,
        infos: list[dict[str, Any]],
    ) -> None:
        super()._store_transition(replay_buffer, buffer_action, new_obs, reward, dones, infos)
        if self._goal_directed_envs is not None and dones.any():
            self._goal_directed_envs[dones] = self._draw_goal_directed(int(dones.sum()))

    def _draw_goal_directed(self, n_episodes: int) -> np.ndarray:
        """Which of ``n_episodes`` starting now act for their goal instead of exploring by uncertainty."""
        exploring = 1.0 - self._current_progress_remaining <= self.uncertainty_exploration_fraction
        # The draw is made either way, so that a run's random stream does not depend on the fraction
        draws = np.random.rand(n_episodes)
        return draws < self.goal_directed_episodes if exploring else np.ones(n_episodes, dtype=bool)

    def _prediction_loss(
        self, replay_data: MultiHorizonReplayBufferSamples, with_statistics: bool = True
    ) -> tuple[th.Tensor, dict[str, float]]:
        # One shared batch; each member learns as one DFP would (on its own share with bootstrap)
        predictions = self.policy.member_predictions(replay_data.observations)
        index = replay_data.actions.long().view(-1, 1, 1, 1, 1).expand(-1, self.ensemble_size, 1, *predictions.shape[3:])
        taken = predictions.gather(2, index).squeeze(2)
        mask = replay_data.target_mask.unsqueeze(1)
        if self.bootstrap and isinstance(replay_data, BootstrapReplayBufferSamples):
            mask = mask & replay_data.member_mask.unsqueeze(2)
        loss = self._masked_mse(taken, self._targets(replay_data).unsqueeze(1), mask)
        if not with_statistics:
            return loss, {}
        # The members' disagreement on the same states, in scaled units: it fades as they learn
        return loss, {"ensemble_variance": predictions.detach().var(dim=1, unbiased=False).mean().item()}

    def predict_member_futures(self, observation: dict[str, np.ndarray]) -> np.ndarray:
        """
        Every member's predicted changes of the measurements, in measurement units, with the trained
        weights (those that explore while collecting, also with weight averaging).

        :param observation: a dict observation, of one env or of a VecEnv
        :return: shape (n_envs, ensemble_size, n_actions, len(future_steps), n_measurements),
            without the first dimension for the observation of a single env
        """
        return self._in_measurement_units(observation, self.policy.member_predictions)
