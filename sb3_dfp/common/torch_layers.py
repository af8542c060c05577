"""Network layers shared by DFP and Ensemble-DFP."""

import itertools
import math

import torch as th
from gymnasium import spaces
from stable_baselines3.common.preprocessing import is_image_space
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from torch import nn

# What the perception module reads: one tensor, a dict of them (MultiInputPolicy), or nothing
PerceptionObs = th.Tensor | dict[str, th.Tensor] | None


class DFPLeakyReLU(nn.LeakyReLU):
    """Leaky ReLU with the negative slope of the DFP paper (0.2)."""

    def __init__(self) -> None:
        super().__init__(negative_slope=0.2)


class DFPCnn(BaseFeaturesExtractor):
    """
    The DFP paper's perception module for images: conv 32@8x8/4, 64@4x4/2, 64@3x3/1, then fc 512,
    with leaky ReLUs.

    :param observation_space: an image space, channels first
    :param features_dim: size of the last layer
    :param normalized_image: the images are already floats in [0, 1] (the policy sets it when
        ``normalize_images=False``), as for SB3's ``NatureCNN``
    """

    # The three convolutions need at least this many pixels per side to give one output
    min_image_size = 36

    def __init__(self, observation_space: spaces.Box, features_dim: int = 512, normalized_image: bool = False) -> None:
        if not is_image_space(observation_space, check_channels=False, normalized_image=normalized_image):
            expected = "(C, H, W)" if normalized_image else "uint8, (C, H, W); pass normalize_images=False for float images"
            raise ValueError(f"CnnPolicy needs an image 'observation' ({expected}), got {observation_space}.")
        if min(observation_space.shape[1:]) < self.min_image_size:
            raise ValueError(
                f"The DFP CNN needs images of at least {self.min_image_size}x{self.min_image_size} pixels, got "
                f"{observation_space.shape[1:]}: resize them (gymnasium's ResizeObservation) or use MlpPolicy."
            )
        super().__init__(observation_space, features_dim)
        n_channels = observation_space.shape[0]
        self.cnn = nn.Sequential(
            nn.Conv2d(n_channels, 32, kernel_size=8, stride=4),
            DFPLeakyReLU(),
            nn.Conv2d(32, 64, kernel_size=4, stride=2),
            DFPLeakyReLU(),
            nn.Conv2d(64, 64, kernel_size=3, stride=1),
            DFPLeakyReLU(),
            nn.Flatten(),
        )
        with th.no_grad():
            n_flatten = self.cnn(th.as_tensor(observation_space.sample()[None]).float()).shape[1]
        self.linear = nn.Sequential(nn.Linear(n_flatten, features_dim), DFPLeakyReLU())

    def forward(self, observations: th.Tensor) -> th.Tensor:
        return self.linear(self.cnn(observations))


class EnsembleLinear(nn.Module):
    """
    ``n_layers`` independent linear layers applied in one batched matmul.

    :param n_layers: number of independent layers
    :param in_features: input size of each
    :param out_features: output size of each
    """

    def __init__(self, n_layers: int, in_features: int, out_features: int) -> None:
        super().__init__()
        self.weight = nn.Parameter(th.empty(n_layers, in_features, out_features))
        self.bias = nn.Parameter(th.empty(n_layers, 1, out_features))
        # nn.Linear's default initialisation, drawn independently for every member
        bound = 1.0 / math.sqrt(in_features)
        nn.init.uniform_(self.weight, -bound, bound)
        nn.init.uniform_(self.bias, -bound, bound)

    def forward(self, x: th.Tensor, members: slice | None = None) -> th.Tensor:
        """
        :param x: input of shape (n_layers, batch, in_features), with ``members`` (n_selected, ...)
        :param members: which of the layers to apply (all if None)
        :return: output of shape (n_layers, batch, out_features), with ``members`` (n_selected, ...)
        """
        if members is None:
            return th.baddbmm(self.bias, x, self.weight)
        return th.baddbmm(self.bias[members], x, self.weight[members])


class PredictionStreams(nn.Module):
    """
    DFP's expectation stream E and action stream A on the joint vector, replicated ``ensemble_size``
    times: ``prediction[a] = E + (A[a] - mean over actions of A)``.

    The hidden layers of both streams of every member run as one batched layer
    (groups ``0..ensemble_size-1`` are the expectation streams, the next ones the action streams).

    :param joint_dim: size of the joint vector
    :param stream_arch: hidden layer sizes of each stream
    :param n_actions: number of discrete actions
    :param n_outputs: predictions per action (future steps x measurements)
    :param ensemble_size: number of ensemble members
    :param activation_fn: activation after each hidden layer (the output layers are linear)
    """

    def __init__(
        self,
        joint_dim: int,
        stream_arch: list[int],
        n_actions: int,
        n_outputs: int,
        ensemble_size: int = 1,
        activation_fn: type[nn.Module] = DFPLeakyReLU,
    ) -> None:
        super().__init__()
        self.ensemble_size = ensemble_size
        self.n_actions = n_actions
        self.n_outputs = n_outputs
        sizes = [joint_dim, *stream_arch]
        hidden: list[nn.Module] = []
        for in_features, out_features in itertools.pairwise(sizes):
            hidden += [EnsembleLinear(2 * ensemble_size, in_features, out_features), activation_fn()]
        self.hidden = nn.Sequential(*hidden)
        self.expectation = EnsembleLinear(ensemble_size, sizes[-1], n_outputs)
        self.action = EnsembleLinear(ensemble_size, sizes[-1], n_actions * n_outputs)

    def _hidden_features(self, joint: th.Tensor, groups: slice | None = None) -> th.Tensor:
        """The hidden layers' output for the given groups (all if None), shape (n_groups, batch, stream_arch[-1])."""
        n_groups = 2 * self.ensemble_size if groups is None else len(range(2 * self.ensemble_size)[groups])
        features = joint.expand(n_groups, *joint.shape)
        for layer in self.hidden:
            features = layer(features, groups) if isinstance(layer, EnsembleLinear) else layer(features)
        return features

    def forward(self, joint: th.Tensor) -> th.Tensor:
        """
        :param joint: the joint vector, shape (batch, joint_dim)
        :return: predictions of shape (batch, ensemble_size, n_actions, n_outputs)
        """
        features = self._hidden_features(joint)
        expectation = self.expectation(features[: self.ensemble_size])
        action = self._action_stream(features[self.ensemble_size :])
        prediction = expectation.unsqueeze(2) + action - action.mean(dim=2, keepdim=True)
        return prediction.transpose(0, 1)

    def _action_stream(self, features: th.Tensor) -> th.Tensor:
        return self.action(features).view(self.ensemble_size, features.shape[1], self.n_actions, self.n_outputs)

    def action_stream(self, joint: th.Tensor) -> th.Tensor:
        """
        The action stream alone, before its mean over actions is subtracted. It ranks the actions
        as the full predictions do, for any goal (the expectation stream and the mean over actions
        add the same to every action's objective), at a fraction of the cost when acting.

        :param joint: the joint vector, shape (batch, joint_dim)
        :return: shape (batch, ensemble_size, n_actions, n_outputs)
        """
        # The expectation streams' hidden layers are not needed: half the streams' work when acting
        features = self._hidden_features(joint, slice(self.ensemble_size, None))
        return self._action_stream(features).transpose(0, 1)


class DFPNetwork(nn.Module):
    """
    DFP's predictor: the perception (when there is a perception input), measurement and goal
    modules, whose outputs form the joint vector, and the prediction streams on it.

    :param perception: the perception module S (features extractor, then MLP), or None
    :param measurement_net: the measurement module M
    :param goal_net: the goal module G
    :param streams: the expectation and action streams
    """

    def __init__(
        self, perception: nn.Module | None, measurement_net: nn.Module, goal_net: nn.Module, streams: PredictionStreams
    ) -> None:
        super().__init__()
        self.perception = perception
        self.measurement_net = measurement_net
        self.goal_net = goal_net
        self.streams = streams

    def joint(self, perception_obs: PerceptionObs, measurements: th.Tensor, goal: th.Tensor) -> th.Tensor:
        """
        The input modules' outputs, concatenated.

        :param perception_obs: the perception input (None without a perception module)
        :param measurements: the measurements, as the measurement module reads them (scaled)
        :param goal: the goal module's input
        """
        inputs = [] if self.perception is None else [self.perception(perception_obs)]
        return th.cat([*inputs, self.measurement_net(measurements), self.goal_net(goal)], dim=1)

    def forward(self, perception_obs: PerceptionObs, measurements: th.Tensor, goal: th.Tensor) -> th.Tensor:
        """:return: the streams' predictions, shape (batch, ensemble_size, n_actions, n_outputs)"""
        return self.streams(self.joint(perception_obs, measurements, goal))

    def action_stream(self, perception_obs: PerceptionObs, measurements: th.Tensor, goal: th.Tensor) -> th.Tensor:
        """:return: the action stream alone (it ranks the actions), shape (batch, ensemble_size, n_actions, n_outputs)"""
        return self.streams.action_stream(self.joint(perception_obs, measurements, goal))
