from collections.abc import Sequence
from typing import Any, ClassVar

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.preprocessing import preprocess_obs
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor, CombinedExtractor, FlattenExtractor, create_mlp
from stable_baselines3.common.type_aliases import PyTorchObs, Schedule
from torch import nn

from sb3_dfp.common.contract import (
    GOAL_KEY,
    MEASUREMENTS_KEY,
    OBSERVATION_KEY,
    check_measurement_space,
    check_observation,
    check_scales,
    check_temporal_coefficients,
)
from sb3_dfp.common.torch_layers import DFPCnn, DFPLeakyReLU, PredictionStreams

DEFAULT_TEMPORAL_COEFFICIENTS = (0.0, 0.0, 0.0, 0.5, 0.5, 1.0)
# The DFP paper feeds the measurements as x / 100 (apart from the targets' scales): a counter
# that grows all episode stays a small input, so its levels never seen early in training do not
# sway the action choice (they did, measured in docs/dfp.md, "Goal following")
DEFAULT_MEASUREMENT_INPUT_SCALE = 100.0


def goal_objective(predictions: th.Tensor, goal: th.Tensor, temporal_coefficients: th.Tensor) -> th.Tensor:
    """
    DFP's objective ``u(a) = sum_k sum_j temporal[k] * goal[j] * prediction[a, k, j]``.

    :param predictions: shape (batch, n_actions, n_future_steps, n_measurements)
    :param goal: shape (batch, n_measurements)
    :param temporal_coefficients: shape (n_future_steps,)
    :return: the objective of every action, shape (batch, n_actions)
    """
    weights = temporal_coefficients[:, None] * goal[:, None, :]
    # (einsum costs several times more than this at the batch of one used while acting)
    return (predictions * weights[:, None]).sum(dim=(2, 3))


class DFPPolicy(BasePolicy):
    """
    Policy class for DFP: predicts the future changes of the measurements for every action
    and acts by the goal-weighted argmax of these predictions.

    The network (Dosovitskiy & Koltun, 2017) has three input modules, perception S (on every
    observation entry but ``measurements`` and ``goal``; absent when there is none), measurement M
    and goal G, whose outputs form the joint vector; an expectation stream and a mean-subtracted
    action stream predict from it. Defaults are the thesis' layer sizes.

    :param observation_space: Observation space, a Dict with ``measurements``, ``goal`` and optional inputs
    :param action_space: Action space (Discrete)
    :param lr_schedule: Learning rate schedule (could be constant)
    :param n_future_steps: number of prediction offsets
    :param temporal_coefficients: weight of each offset in the objective
    :param measurement_scales: the measurements' changes (the targets) are divided by these
        per-measurement scales; the goal weights act on the scaled predictions
    :param measurement_input_scales: the measurement module reads the measurements divided by these
        per-measurement scales (default: 100 for every measurement, the DFP paper's input normalisation)
    :param perception_arch: layer sizes of the perception MLP, after the features extractor (only
        where there is a perception input)
    :param measurement_arch: layer sizes of the measurement module
    :param goal_arch: layer sizes of the goal module (its input is ``temporal_coefficients (x) goal``)
    :param goal_direction_input: feed the goal module the goal's direction (the goal divided by its
        length) instead of the goal itself. The argmax, and so the policy whose future is predicted,
        does not change when the goal is multiplied by a positive number: the direction is all the
        predictions depend on, and goals drawn per episode cover the directions more densely than
        the whole goal space (the zero goal stays zero). Off by default, as the DFP paper feeds the
        goal itself; recommended when goals are drawn per episode
    :param stream_arch: hidden layer sizes of the expectation and action streams
    :param activation_fn: Activation function (leaky ReLU of slope 0.2 by default)
    :param features_extractor_class: Features extractor for the perception inputs
        (default: the policy's ``default_features_extractor_class``)
    :param features_extractor_kwargs: Keyword arguments to pass to the features extractor
    :param normalize_images: Whether to divide images by 255
    :param optimizer_class: The optimizer to use, ``th.optim.Adam`` by default
    :param optimizer_kwargs: Additional keyword arguments, excluding the learning rate, to pass to the
        optimizer (default for Adam: the DFP paper's ``betas=(0.95, 0.999), eps=1e-4``, fused)
    :param net_arch: not used: DFP's layers are set by ``perception_arch``, ``measurement_arch``,
        ``goal_arch`` and ``stream_arch`` (giving it is a ValueError that says so)
    """

    observation_space: spaces.Dict
    action_space: spaces.Discrete
    # Whether this is an ensemble's policy: DFP and EnsembleDFP refuse each other's policies
    ensemble: ClassVar[bool] = False
    default_features_extractor_class: ClassVar[type[BaseFeaturesExtractor]] = FlattenExtractor
    # Buffers holding the constructor's temporal coefficients and measurement scales
    temporal: th.Tensor
    scales: th.Tensor
    input_scales: th.Tensor

    def __init__(
        self,
        observation_space: spaces.Dict,
        action_space: spaces.Discrete,
        lr_schedule: Schedule,
        n_future_steps: int = len(DEFAULT_TEMPORAL_COEFFICIENTS),
        temporal_coefficients: Sequence[float] = DEFAULT_TEMPORAL_COEFFICIENTS,
        measurement_scales: Sequence[float] | None = None,
        measurement_input_scales: Sequence[float] | None = None,
        perception_arch: list[int] | None = None,
        measurement_arch: list[int] | None = None,
        goal_arch: list[int] | None = None,
        goal_direction_input: bool = False,
        stream_arch: list[int] | None = None,
        activation_fn: type[nn.Module] = DFPLeakyReLU,
        features_extractor_class: type[BaseFeaturesExtractor] | None = None,
        features_extractor_kwargs: dict[str, Any] | None = None,
        normalize_images: bool = True,
        optimizer_class: type[th.optim.Optimizer] = th.optim.Adam,
        optimizer_kwargs: dict[str, Any] | None = None,
        net_arch: None = None,
    ):
        if net_arch is not None:
            raise ValueError(
                f"DFP has no net_arch (got {net_arch!r}): set the layers with perception_arch, measurement_arch, "
                "goal_arch and stream_arch, e.g. policy_kwargs=dict(stream_arch=[256])."
            )
        if features_extractor_class is None:
            features_extractor_class = self.default_features_extractor_class
        features_extractor_kwargs = dict(features_extractor_kwargs or {})
        if not normalize_images and issubclass(features_extractor_class, DFPCnn | CombinedExtractor):
            # As SB3's own policies do: float images are then accepted as they are
            features_extractor_kwargs.setdefault("normalized_image", True)
        if optimizer_kwargs is None and optimizer_class is th.optim.Adam:
            # The DFP paper's Adam; the fused kernel is about 3x faster on CPU
            optimizer_kwargs = dict(betas=(0.95, 0.999), eps=1e-4, fused=True)
        super().__init__(
            observation_space,
            action_space,
            features_extractor_class,
            features_extractor_kwargs,
            optimizer_class=optimizer_class,
            optimizer_kwargs=optimizer_kwargs,
            normalize_images=normalize_images,
        )
        self.n_measurements = check_measurement_space(observation_space)
        self.n_future_steps = n_future_steps
        self.temporal_coefficients = list(check_temporal_coefficients(temporal_coefficients, n_future_steps))
        self.measurement_scales = check_scales("measurement_scales", measurement_scales, self.n_measurements, 1.0)
        self.measurement_input_scales = check_scales(
            "measurement_input_scales", measurement_input_scales, self.n_measurements, DEFAULT_MEASUREMENT_INPUT_SCALE
        )
        self.perception_keys = [key for key in observation_space.spaces if key not in (MEASUREMENTS_KEY, GOAL_KEY)]
        if not self.perception_keys and (
            perception_arch is not None or features_extractor_class is not FlattenExtractor or features_extractor_kwargs
        ):
            raise ValueError(
                "The observation has no perception input (only the measurements and the goal, e.g. "
                "MeasurementWrapper(keep_observation=False)), so perception_arch and the features extractor "
                f"({features_extractor_class.__name__}) would be ignored: remove them, or keep the env's observation."
            )
        if perception_arch is None:
            perception_arch = [] if features_extractor_class is DFPCnn else [128, 128]
        self.perception_arch = perception_arch
        self.measurement_arch = [128, 128] if measurement_arch is None else measurement_arch
        self.goal_arch = [128, 128] if goal_arch is None else goal_arch
        self.goal_direction_input = goal_direction_input
        self.stream_arch = [512] if stream_arch is None else stream_arch
        self.activation_fn = activation_fn
        self._build(lr_schedule)

    def _perception_space(self) -> spaces.Space:
        if issubclass(self.features_extractor_class, CombinedExtractor):
            return spaces.Dict({key: self.observation_space[key] for key in self.perception_keys})
        if self.perception_keys != [OBSERVATION_KEY]:
            raise ValueError(
                f"MlpPolicy and CnnPolicy read one input besides the measurements and the goal, '{OBSERVATION_KEY}', "
                f"got {self.perception_keys}: use MultiInputPolicy."
            )
        return self.observation_space[OBSERVATION_KEY]

    def _mlp(self, input_dim: int, net_arch: list[int]) -> nn.Sequential:
        return nn.Sequential(*create_mlp(input_dim, -1, net_arch, self.activation_fn))

    def _build(self, lr_schedule: Schedule) -> None:
        joint_dim = 0
        if self.perception_keys:
            self.perception_space = self._perception_space()
            self.features_extractor = self.features_extractor_class(self.perception_space, **self.features_extractor_kwargs)
            self.perception_net = self._mlp(self.features_extractor.features_dim, self.perception_arch)
            joint_dim += self.perception_arch[-1] if self.perception_arch else self.features_extractor.features_dim
        self.measurement_net = self._mlp(self.n_measurements, self.measurement_arch)
        goal_dim = self.n_future_steps * self.n_measurements
        self.goal_net = self._mlp(goal_dim, self.goal_arch)
        # An empty module passes its input on
        joint_dim += self.measurement_arch[-1] if self.measurement_arch else self.n_measurements
        joint_dim += self.goal_arch[-1] if self.goal_arch else goal_dim
        self.streams = self._make_streams(joint_dim)
        # Constructor arguments, not weights: kept out of the state dict
        self.register_buffer("temporal", th.tensor(self.temporal_coefficients), persistent=False)
        self.register_buffer("scales", th.tensor(self.measurement_scales), persistent=False)
        self.register_buffer("input_scales", th.tensor(self.measurement_input_scales), persistent=False)
        self.optimizer = self.optimizer_class(self.parameters(), lr=lr_schedule(1), **self.optimizer_kwargs)  # type: ignore[call-arg]

    def _make_streams(self, joint_dim: int, n_copies: int = 1) -> PredictionStreams:
        """The expectation and action streams on the joint vector (one set of them for DFP)."""
        return PredictionStreams(
            joint_dim,
            self.stream_arch,
            n_actions=int(self.action_space.n),
            n_outputs=self.n_future_steps * self.n_measurements,
            n_members=n_copies,
            activation_fn=self.activation_fn,
        )

    def _joint(self, obs: PyTorchObs) -> th.Tensor:
        """The input modules' outputs, concatenated."""
        assert isinstance(obs, dict)
        obs = preprocess_obs(obs, self.observation_space, normalize_images=self.normalize_images)
        assert isinstance(obs, dict)
        inputs = []
        if self.perception_keys:
            if isinstance(self.perception_space, spaces.Dict):
                perception_obs: PyTorchObs = {key: obs[key] for key in self.perception_keys}
            else:
                perception_obs = obs[OBSERVATION_KEY]
            inputs.append(self.perception_net(self.features_extractor(perception_obs)))
        inputs.append(self.measurement_net(obs[MEASUREMENTS_KEY] / self.input_scales))
        goal = obs[GOAL_KEY]
        if self.goal_direction_input:
            goal = goal / goal.norm(dim=1, keepdim=True).clamp(min=1e-8)
        inputs.append(self.goal_net((self.temporal[:, None] * goal[:, None, :]).flatten(1)))
        return th.cat(inputs, dim=1)

    def obs_to_tensor(self, observation: np.ndarray | dict[str, np.ndarray]) -> tuple[PyTorchObs, bool]:
        check_observation(observation, self.observation_space)
        return super().obs_to_tensor(observation)

    def _split_outputs(self, outputs: th.Tensor) -> th.Tensor:
        """(batch, copies, n_actions, outputs) -> (batch, copies, n_actions, n_future_steps, n_measurements)"""
        return outputs.view(*outputs.shape[:3], self.n_future_steps, self.n_measurements)

    def _combine(self, predictions: th.Tensor) -> th.Tensor:
        """The prediction from the streams' copies, (batch, copies, ...) -> (batch, ...): DFP has one."""
        return predictions[:, 0]

    def forward(self, obs: PyTorchObs) -> th.Tensor:
        """
        Predicted changes of the (scaled) measurements for every action.

        :param obs: Observation
        :return: shape (batch, n_actions, n_future_steps, n_measurements)
        """
        return self._combine(self._split_outputs(self.streams(self._joint(obs))))

    def set_training_mode(self, mode: bool) -> None:
        # Called before every action and every update: skip walking the modules when nothing changes
        if mode != self.training:
            super().set_training_mode(mode)

    def _predict(self, observation: PyTorchObs, deterministic: bool = True) -> th.Tensor:
        assert isinstance(observation, dict)
        # The goal-weighted argmax of the predictions, from the action stream alone
        action_stream = self._combine(self._split_outputs(self.streams.action_stream(self._joint(observation))))
        return goal_objective(action_stream, observation[GOAL_KEY].float(), self.temporal).argmax(dim=1)

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(
            dict(
                n_future_steps=self.n_future_steps,
                temporal_coefficients=self.temporal_coefficients,
                measurement_scales=self.measurement_scales,
                measurement_input_scales=self.measurement_input_scales,
                perception_arch=self.perception_arch,
                measurement_arch=self.measurement_arch,
                goal_arch=self.goal_arch,
                goal_direction_input=self.goal_direction_input,
                stream_arch=self.stream_arch,
                activation_fn=self.activation_fn,
                features_extractor_class=self.features_extractor_class,
                features_extractor_kwargs=self.features_extractor_kwargs,
                lr_schedule=self._dummy_schedule,  # not needed to load the policy alone
                optimizer_class=self.optimizer_class,
                optimizer_kwargs=self.optimizer_kwargs,
            )
        )
        return data


MlpPolicy = DFPPolicy


class CnnPolicy(DFPPolicy):
    """DFP policy with the DFP paper's CNN as perception module, for an image ``observation``."""

    default_features_extractor_class = DFPCnn


class MultiInputPolicy(DFPPolicy):
    """
    DFP policy whose perception module reads any number of inputs besides the measurements
    and the goal (SB3's ``CombinedExtractor``: a CNN per image, vectors flattened).
    """

    default_features_extractor_class = CombinedExtractor
