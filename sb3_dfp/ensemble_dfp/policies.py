from typing import TypeVar

import numpy as np
import torch as th
from stable_baselines3.common.torch_layers import CombinedExtractor

from sb3_dfp.common.policies import BaseDFPPolicy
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
    expectation and action streams are replicated ``network_values.ensemble_size`` times (as batched
    layers). It acts as DFP's on the members' mean prediction; how the members explore while
    training is the algorithm's (see :class:`~sb3_dfp.EnsembleDFP`). See
    :class:`~sb3_dfp.common.policies.BaseDFPPolicy` for the network and the parameters.
    """

    is_ensemble = True


MlpPolicy = EnsembleDFPPolicy


class CnnPolicy(EnsembleDFPPolicy):
    """Ensemble-DFP policy with the DFP paper's CNN, see :class:`EnsembleDFPPolicy`."""

    default_features_extractor_class = DFPCnn


class MultiInputPolicy(EnsembleDFPPolicy):
    """Ensemble-DFP policy reading any dict of inputs, see :class:`EnsembleDFPPolicy`."""

    default_features_extractor_class = CombinedExtractor
