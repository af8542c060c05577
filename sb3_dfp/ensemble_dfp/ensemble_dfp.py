from typing import Any, ClassVar

import numpy as np
import torch as th
from stable_baselines3.common.policies import BasePolicy

from sb3_dfp.common.buffers import MultiHorizonReplayBufferSamples
from sb3_dfp.common.utils import set_owned_kwargs
from sb3_dfp.dfp.dfp import DFP
from sb3_dfp.ensemble_dfp.policies import CnnPolicy, EnsembleDFPPolicy, MlpPolicy, MultiInputPolicy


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
    :param bootstrap: train each member on its own sampled batch instead of a shared one
    :param kwargs: every parameter of :class:`~sb3_dfp.DFP`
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
        env: Any,
        ensemble_size: int = 5,
        min_prediction_scale: float = 0.05,
        uncertainty_exploration: bool = True,
        bootstrap: bool = False,
        _init_setup_model: bool = True,
        **kwargs: Any,
    ):
        super().__init__(policy, env, _init_setup_model=False, **kwargs)
        self.ensemble_size = ensemble_size
        self.min_prediction_scale = min_prediction_scale
        self.uncertainty_exploration = uncertainty_exploration
        self.bootstrap = bootstrap
        set_owned_kwargs(
            self.policy_kwargs,
            "policy_kwargs",
            ensemble_size=ensemble_size,
            min_prediction_scale=min_prediction_scale,
            uncertainty_exploration=uncertainty_exploration,
        )
        if _init_setup_model:
            self._setup_model()

    def _sample_replay(self, batch_size: int) -> MultiHorizonReplayBufferSamples:
        # With bootstrap, one batch per member, one after the other
        return super()._sample_replay(batch_size * self.ensemble_size if self.bootstrap else batch_size)

    def _loss_and_predictions(self, replay_data: MultiHorizonReplayBufferSamples) -> tuple[th.Tensor, th.Tensor]:
        if not self.bootstrap:
            return super()._loss_and_predictions(replay_data)
        # One batch per member: the shared input modules read all of them, each member's streams its own
        n_members = self.ensemble_size
        joint = self.policy._joint(replay_data.observations)
        predictions = self.policy._split_outputs(self.policy.streams(joint.view(n_members, -1, joint.shape[1])))

        def per_member(tensor: th.Tensor) -> th.Tensor:
            return tensor.view(n_members, -1, *tensor.shape[1:]).transpose(0, 1)

        loss = self._masked_mse(
            predictions,
            per_member(replay_data.actions.long().view(-1)),
            per_member(replay_data.targets),
            per_member(replay_data.target_mask),
        )
        return loss, predictions

    def _prediction_loss(self, replay_data: MultiHorizonReplayBufferSamples) -> tuple[th.Tensor, dict[str, float]]:
        loss, predictions = self._loss_and_predictions(replay_data)
        # The members' disagreement, in scaled units: it fades as they learn
        return loss, {"ensemble_variance": predictions.detach().var(dim=1, unbiased=False).mean().item()}

    def predict_member_futures(self, observation: dict[str, np.ndarray]) -> np.ndarray:
        """
        Every member's predicted changes of the measurements, in measurement units.

        :param observation: a dict observation, of one env or of a VecEnv
        :return: shape (n_envs, ensemble_size, n_actions, len(future_steps), n_measurements),
            without the first dimension for the observation of a single env
        """
        return self._predictions_in_units(observation, every_member=True)
