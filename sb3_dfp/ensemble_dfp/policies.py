from typing import Any, TypeVar

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.torch_layers import CombinedExtractor
from stable_baselines3.common.type_aliases import PyTorchObs, Schedule

from sb3_dfp.common.contract import GOAL_KEY
from sb3_dfp.common.policies import BaseDFPPolicy, goal_objective
from sb3_dfp.common.torch_layers import DFPCnn

ArrayOrTensor = TypeVar("ArrayOrTensor", np.ndarray, th.Tensor)


def exploration_scores(predictions: th.Tensor, min_prediction_scale: float = 0.05) -> th.Tensor:
    """
    How uncertain the ensemble is about each action's future, as the thesis scores it (section
    3.2.2): each action's member predictions are divided by their largest absolute value, so that
    large measurements do not dominate, unless that value is below ``min_prediction_scale`` (v_l:
    near-zero predictions vary by orders of magnitude, so they are left as they are and their
    variance stays near zero); the score is the variance over all members and outputs.

    :param predictions: shape (batch, ensemble_size, n_actions, n_future_steps, n_measurements)
    :param min_prediction_scale: the thesis' v_l
    :return: shape (batch, n_actions)
    """
    # (batch, n_actions, ensemble_size, everything a member predicts for that action)
    per_action = predictions.transpose(1, 2).flatten(3)
    scale = per_action.abs().amax(dim=(2, 3), keepdim=True)
    scale = th.where(scale < min_prediction_scale, th.ones_like(scale), scale)
    return (per_action / scale).flatten(2).var(dim=2, unbiased=False)


def most_uncertain_action(predictions: ArrayOrTensor, min_prediction_scale: float = 0.05) -> ArrayOrTensor:
    """
    Ensemble-DFP's training-phase action: the action with the largest :func:`exploration_scores`.

    :param predictions: shape (batch, ensemble_size, n_actions, n_future_steps, n_measurements),
        a numpy array or a torch tensor
    :param min_prediction_scale: the thesis' v_l
    :return: the most uncertain action of each batch row, shape (batch,), of the input's kind
    """
    actions = exploration_scores(th.as_tensor(predictions), min_prediction_scale).argmax(dim=1)
    return actions.numpy() if isinstance(predictions, np.ndarray) else actions


class EnsembleDFPPolicy(BaseDFPPolicy):
    """
    Policy class for Ensemble-DFP: the perception, measurement and goal modules are shared, the
    expectation and action streams are replicated ``ensemble_size`` times (as batched layers).
    Acting greedily (``deterministic=True``) uses the members' mean prediction and DFP's goal
    argmax; acting otherwise (the training phase) picks the most uncertain action.

    :param ensemble_size: number of members
    :param min_prediction_scale: the thesis' v_l, see :func:`most_uncertain_action`
    :param kwargs: see :class:`~sb3_dfp.common.policies.BaseDFPPolicy`
    """

    def __init__(
        self,
        observation_space: spaces.Dict,
        action_space: spaces.Discrete,
        lr_schedule: Schedule,
        ensemble_size: int = 5,
        min_prediction_scale: float = 0.05,
        **kwargs: Any,
    ):
        # Read by the network's construction in BaseDFPPolicy.__init__
        self.ensemble_size = ensemble_size
        self.min_prediction_scale = min_prediction_scale
        super().__init__(observation_space, action_space, lr_schedule, **kwargs)

    def collect_actions(self, obs: PyTorchObs, goal_directed: np.ndarray | None = None) -> th.Tensor:
        """
        The most uncertain action, and the goal argmax of the members' mean in the ``goal_directed``
        rows (from the same forward pass), with the trained weights.

        :param obs: Observation
        :param goal_directed: the rows (envs) that act for their goal instead of exploring (none if None)
        """
        predictions = self.member_predictions(obs)
        actions = most_uncertain_action(predictions, self.min_prediction_scale)
        if goal_directed is not None and goal_directed.any():
            assert isinstance(obs, dict)
            objective = goal_objective(predictions.mean(dim=1), obs[GOAL_KEY].float(), self.temporal_coefficients)
            actions = th.where(th.as_tensor(goal_directed, device=actions.device), objective.argmax(dim=1), actions)
        return actions

    def _predict(self, observation: PyTorchObs, deterministic: bool = True) -> th.Tensor:
        if deterministic:
            return super()._predict(observation, deterministic)
        return self.collect_actions(observation)

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(ensemble_size=self.ensemble_size, min_prediction_scale=self.min_prediction_scale)
        return data


MlpPolicy = EnsembleDFPPolicy


class CnnPolicy(EnsembleDFPPolicy):
    """Ensemble-DFP policy with the DFP paper's CNN, see :class:`EnsembleDFPPolicy`."""

    default_features_extractor_class = DFPCnn


class MultiInputPolicy(EnsembleDFPPolicy):
    """Ensemble-DFP policy reading any dict of inputs, see :class:`EnsembleDFPPolicy`."""

    default_features_extractor_class = CombinedExtractor
