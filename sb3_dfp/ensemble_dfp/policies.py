from typing import Any, TypeVar

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.torch_layers import CombinedExtractor
from stable_baselines3.common.type_aliases import PyTorchObs, Schedule

from sb3_dfp.common.contract import GOAL_KEY, as_float, as_int, check_choice
from sb3_dfp.common.torch_layers import DFPCnn, PredictionStreams
from sb3_dfp.dfp.policies import DFPPolicy, goal_objective

ArrayOrTensor = TypeVar("ArrayOrTensor", np.ndarray, th.Tensor)


EXPLORATION_SCORES = ("thesis", "disagreement")


def exploration_scores(predictions: th.Tensor, min_prediction_scale: float = 0.05, score: str = "thesis") -> th.Tensor:
    """
    How uncertain the ensemble is about each action's future, as Ensemble-DFP explores by it.

    - ``"thesis"`` (section 3.2.2): each action's member predictions are divided by their largest
      absolute value, so that large measurements do not dominate, unless that value is below
      ``min_prediction_scale`` (the thesis' v_l: near-zero predictions vary by orders of
      magnitude, so they are left as they are and their variance stays near zero); the score is
      the variance over all members and outputs. It also counts how much the members' mean
      prediction varies across offsets and measurements, which is no disagreement.
    - ``"disagreement"`` (an option of this package): the members' variance of each output, in
      the scaled units of ``measurement_scales``, averaged over the outputs; no v_l.

    :param predictions: shape (batch, n_members, n_actions, n_future_steps, n_measurements)
    :param min_prediction_scale: the thesis' v_l (``"thesis"`` only)
    :param score: ``"thesis"`` or ``"disagreement"``
    :return: shape (batch, n_actions)
    """
    # (batch, n_actions, n_members, everything a member predicts for that action)
    per_action = predictions.transpose(1, 2).flatten(3)
    if score == "disagreement":
        return per_action.var(dim=2, unbiased=False).mean(dim=2)
    scale = per_action.abs().amax(dim=(2, 3), keepdim=True)
    scale = th.where(scale < min_prediction_scale, th.ones_like(scale), scale)
    return (per_action / scale).flatten(2).var(dim=2, unbiased=False)


def most_uncertain_action(
    predictions: ArrayOrTensor, min_prediction_scale: float = 0.05, score: str = "thesis"
) -> ArrayOrTensor:
    """
    Ensemble-DFP's training-phase action: the action with the largest
    :func:`exploration_scores` (by default the thesis' rule, section 3.2.2).

    :param predictions: shape (batch, n_members, n_actions, n_future_steps, n_measurements),
        a numpy array or a torch tensor
    :param min_prediction_scale: the thesis' v_l
    :param score: ``"thesis"`` or ``"disagreement"``, see :func:`exploration_scores`
    :return: the most uncertain action of each batch row, shape (batch,), of the input's kind
    """
    actions = exploration_scores(th.as_tensor(predictions), min_prediction_scale, score).argmax(dim=1)
    return actions.numpy() if isinstance(predictions, np.ndarray) else actions


class EnsembleDFPPolicy(DFPPolicy):
    """
    Policy class for Ensemble-DFP: the perception, measurement and goal modules are shared, the
    expectation and action streams are replicated ``ensemble_size`` times (as batched layers).
    Acting greedily (``deterministic=True``) uses the members' mean prediction and DFP's goal
    argmax; acting otherwise (the training phase) picks the most uncertain action.

    :param ensemble_size: number of members
    :param min_prediction_scale: the thesis' v_l, see :func:`most_uncertain_action`
    :param uncertainty_exploration: explore by the most uncertain action (the thesis); if False,
        by the ordinary goal-directed policy, as DFP does
    :param exploration_score: how uncertainty is measured, ``"thesis"`` or ``"disagreement"``
        (see :func:`exploration_scores`)

    See :class:`~sb3_dfp.dfp.policies.DFPPolicy` for the other parameters.
    """

    ensemble = True

    def __init__(
        self,
        observation_space: spaces.Dict,
        action_space: spaces.Discrete,
        lr_schedule: Schedule,
        ensemble_size: int = 5,
        min_prediction_scale: float = 0.05,
        uncertainty_exploration: bool = True,
        exploration_score: str = "thesis",
        **kwargs: Any,
    ):
        # Read by the network's construction in DFPPolicy.__init__
        self.ensemble_size = as_int("ensemble_size (use DFP for a single predictor)", ensemble_size, minimum=2)
        self.min_prediction_scale = as_float("min_prediction_scale (v_l)", min_prediction_scale, low=0.0)
        self.uncertainty_exploration = uncertainty_exploration
        self.exploration_score = check_choice("exploration_score", exploration_score, EXPLORATION_SCORES)
        # Set by EnsembleDFP while it collects: the rows (envs) that act for their goal instead of exploring
        self.goal_directed_rows: np.ndarray | None = None
        super().__init__(observation_space, action_space, lr_schedule, **kwargs)

    def _make_streams(self, joint_dim: int, n_copies: int = 1) -> PredictionStreams:
        # One copy of both streams per member, run as batched layers
        return super()._make_streams(joint_dim, n_copies=self.ensemble_size)

    def _combine(self, predictions: th.Tensor) -> th.Tensor:
        # The members' mean
        return predictions.mean(dim=1)

    def member_predictions(self, obs: PyTorchObs) -> th.Tensor:
        """
        Predicted changes of the (scaled) measurements by every member.

        :param obs: Observation
        :return: shape (batch, ensemble_size, n_actions, n_future_steps, n_measurements)
        """
        return self._split_outputs(self.streams(self._joint(obs)))

    def _predict(self, observation: PyTorchObs, deterministic: bool = True) -> th.Tensor:
        if deterministic or not self.uncertainty_exploration:
            return super()._predict(observation, deterministic)
        predictions = self.member_predictions(observation)
        actions = most_uncertain_action(predictions, self.min_prediction_scale, self.exploration_score)
        if self.goal_directed_rows is not None and self.goal_directed_rows.any():
            # The goal argmax of the members' mean, from the same forward pass
            assert isinstance(observation, dict)
            greedy = goal_objective(self._combine(predictions), observation[GOAL_KEY].float(), self.temporal).argmax(dim=1)
            actions = th.where(th.as_tensor(self.goal_directed_rows, device=actions.device), greedy, actions)
        return actions

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(
            ensemble_size=self.ensemble_size,
            min_prediction_scale=self.min_prediction_scale,
            uncertainty_exploration=self.uncertainty_exploration,
            exploration_score=self.exploration_score,
        )
        return data


MlpPolicy = EnsembleDFPPolicy


class CnnPolicy(EnsembleDFPPolicy):
    """Ensemble-DFP policy with the DFP paper's CNN, see :class:`EnsembleDFPPolicy`."""

    default_features_extractor_class = DFPCnn


class MultiInputPolicy(EnsembleDFPPolicy):
    """Ensemble-DFP policy reading any dict of inputs, see :class:`EnsembleDFPPolicy`."""

    default_features_extractor_class = CombinedExtractor
