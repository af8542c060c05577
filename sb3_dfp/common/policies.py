"""The policy base shared by DFP and Ensemble-DFP: the network, its moving average, the goal argmax."""

import copy
import dataclasses
import numbers
from typing import Any, ClassVar

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.preprocessing import preprocess_obs
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor, CombinedExtractor, FlattenExtractor, create_mlp
from stable_baselines3.common.type_aliases import PyTorchObs, Schedule
from torch import nn

from sb3_dfp.common.contract import GOAL_KEY, MEASUREMENTS_KEY, OBSERVATION_KEY, check_observation
from sb3_dfp.common.parameters import NetworkValues
from sb3_dfp.common.torch_layers import DFPCnn, DFPLeakyReLU, DFPNetwork, PredictionStreams

# The DFP paper's Adam settings, the default of the policies' Adam
PAPER_ADAM_KWARGS: dict[str, Any] = dict(betas=(0.95, 0.999), eps=1e-4)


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


class BaseDFPPolicy(BasePolicy):
    """
    The policy base of DFP and Ensemble-DFP: predicts the future changes of the measurements for
    every action, with ``ensemble_size`` copies of the streams, and acts by the goal-weighted
    argmax of the copies' mean prediction.

    The network (Dosovitskiy & Koltun, 2017) has three input modules, perception S (on every
    observation entry but ``measurements`` and ``goal``; absent when there is none), measurement M
    and goal G, whose outputs form the joint vector; an expectation stream and a mean-subtracted
    action stream predict from it. Defaults are the thesis' layer sizes. The algorithm checks the
    values it hands over (the coefficients, the scales).

    :param observation_space: Observation space, a Dict with ``measurements``, ``goal`` and optional inputs
    :param action_space: Action space (Discrete)
    :param lr_schedule: Learning rate schedule (could be constant)
    :param network_values: what the weights compute with (offsets, coefficients, scales, averaging, copies)
    :param perception_arch: layer sizes of the perception MLP, after the features extractor
    :param measurement_arch: layer sizes of the measurement module
    :param goal_arch: layer sizes of the goal module (its input is ``temporal_coefficients (x) goal``)
    :param goal_direction_input: feed the goal module the goal divided by its length
    :param stream_arch: hidden layer sizes of the expectation and action streams
    :param activation_fn: Activation function (leaky ReLU of slope 0.2 by default)
    :param features_extractor_class: Features extractor for the perception inputs
    :param features_extractor_kwargs: Keyword arguments to pass to the features extractor
    :param normalize_images: Whether to divide images by 255
    :param optimizer_class: The optimizer to use, ``th.optim.Adam`` by default
    :param optimizer_kwargs: Keyword arguments of the optimizer (for Adam: on top of the DFP paper's settings)
    :param net_arch: SB3's name for the layers after the input modules: another name for ``stream_arch``
    """

    observation_space: spaces.Dict
    action_space: spaces.Discrete
    default_features_extractor_class: ClassVar[type[BaseFeaturesExtractor]] = FlattenExtractor
    # Whether the policy predicts with several copies of the streams (Ensemble-DFP's) or one (DFP's)
    is_ensemble: ClassVar[bool] = False
    # The network values' coefficients and scales, as tensors on the policy's device
    temporal_coefficients: th.Tensor
    measurement_scales: th.Tensor
    measurement_input_scales: th.Tensor
    averaged_network: DFPNetwork | None

    def __init__(
        self,
        observation_space: spaces.Dict,
        action_space: spaces.Discrete,
        lr_schedule: Schedule,
        network_values: NetworkValues,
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
        net_arch: list[int] | None = None,
    ):
        if (network_values.ensemble_size > 1) != self.is_ensemble:
            right_class = "EnsembleDFPPolicy" if network_values.ensemble_size > 1 else "DFPPolicy"
            raise ValueError(
                f"{type(self).__name__} cannot predict with {network_values.ensemble_size} copies of the streams: "
                f"that is a {right_class}'s network (load a saved policy with {right_class}.load)."
            )
        for name, sizes in dict(
            perception_arch=perception_arch, measurement_arch=measurement_arch, goal_arch=goal_arch,
            stream_arch=stream_arch, net_arch=net_arch,
        ).items():  # fmt: skip
            if sizes is not None and not all(isinstance(size, numbers.Integral) and size >= 1 for size in sizes):
                raise ValueError(f"{name} must be layer sizes, integers >= 1 (a layer of 0 passes nothing on), got {sizes!r}.")
        if net_arch is not None and stream_arch is not None and list(net_arch) != list(stream_arch):
            raise ValueError(
                f"net_arch={net_arch!r} and stream_arch={stream_arch!r} name the same layers (those after the input "
                "modules): give one of them."
            )
        if features_extractor_class is None:
            features_extractor_class = self.default_features_extractor_class
        features_extractor_kwargs = dict(features_extractor_kwargs or {})
        if not normalize_images and issubclass(features_extractor_class, DFPCnn | CombinedExtractor):
            # As SB3's own policies do: float images are then accepted as they are
            features_extractor_kwargs.setdefault("normalized_image", True)
        if "lr" in (optimizer_kwargs or {}):
            raise ValueError("optimizer_kwargs sets lr: give the algorithm's learning_rate instead (it is scheduled).")
        if optimizer_class is th.optim.Adam:
            # The DFP paper's Adam, with the given kwargs on top, and the fused kernel (about 3x faster on
            # CPU) unless another implementation is asked for (torch refuses foreach and fused together)
            given = optimizer_kwargs or {}
            implementation = {} if {"foreach", "fused"} & set(given) else dict(fused=True)
            optimizer_kwargs = {**PAPER_ADAM_KWARGS, **implementation, **given}
        super().__init__(
            observation_space,
            action_space,
            features_extractor_class,
            features_extractor_kwargs,
            optimizer_class=optimizer_class,
            optimizer_kwargs=optimizer_kwargs,
            normalize_images=normalize_images,
        )
        self.network_values = network_values
        self.n_measurements = network_values.n_measurements
        self.n_future_steps = len(network_values.future_steps)
        self.perception_keys = [key for key in observation_space.spaces if key not in (MEASUREMENTS_KEY, GOAL_KEY)]
        if not self.perception_keys and (
            perception_arch is not None or features_extractor_class is not FlattenExtractor or features_extractor_kwargs
        ):
            raise ValueError(
                "The observation has no perception input (only the measurements and the goal, e.g. "
                "MeasurementWrapper(keep_observation=False)), so perception_arch and the features extractor "
                f"({features_extractor_class.__name__}, CnnPolicy's and MultiInputPolicy's own) would be ignored: use "
                "MlpPolicy without them, or keep the env's observation."
            )
        if perception_arch is None:
            perception_arch = [] if features_extractor_class is DFPCnn else [128, 128]
        self.perception_arch = perception_arch
        self.measurement_arch = [128, 128] if measurement_arch is None else measurement_arch
        self.goal_arch = [128, 128] if goal_arch is None else goal_arch
        self.goal_direction_input = goal_direction_input
        if stream_arch is None:
            stream_arch = [512] if net_arch is None else net_arch
        self.stream_arch = stream_arch
        self.activation_fn = activation_fn
        # Constructor arguments, not weights: kept out of the state dict
        for name in ("temporal_coefficients", "measurement_scales", "measurement_input_scales"):
            self.register_buffer(name, th.tensor(getattr(network_values, name)), persistent=False)
        self.network = self.make_network()
        # SB3's name for the module that reads the observation (its batch-norm and dropout tests
        # read it); not registered a second time, so the state dict keeps one copy of its weights
        perception = self.network.perception
        self.__dict__["features_extractor"] = None if perception is None else next(iter(perception.children()))
        # The acting weights (DFP.train moves them towards the trained ones with polyak_update); a
        # copy, so that the trained weights are drawn from the random stream alone
        self.averaged_network = copy.deepcopy(self.network).requires_grad_(False) if network_values.weight_averaging else None
        self.optimizer = self.optimizer_class(self.network.parameters(), lr=lr_schedule(1), **self.optimizer_kwargs)  # type: ignore[call-arg]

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

    @property
    def ensemble_size(self) -> int:
        """How many copies of the streams predict (DFP: one)."""
        return self.network_values.ensemble_size

    def make_network(self) -> DFPNetwork:
        """The input modules and ``ensemble_size`` copies of the streams, freshly initialised."""
        joint_dim = 0
        perception = None
        if self.perception_keys:
            features_extractor = self.features_extractor_class(self._perception_space(), **self.features_extractor_kwargs)
            perception = nn.Sequential(features_extractor, self._mlp(features_extractor.features_dim, self.perception_arch))
            joint_dim += self.perception_arch[-1] if self.perception_arch else features_extractor.features_dim
        measurement_net = self._mlp(self.n_measurements, self.measurement_arch)
        goal_dim = self.n_future_steps * self.n_measurements
        goal_net = self._mlp(goal_dim, self.goal_arch)
        # An empty module passes its input on
        joint_dim += self.measurement_arch[-1] if self.measurement_arch else self.n_measurements
        joint_dim += self.goal_arch[-1] if self.goal_arch else goal_dim
        streams = PredictionStreams(
            joint_dim,
            self.stream_arch,
            n_actions=int(self.action_space.n),
            n_outputs=goal_dim,
            ensemble_size=self.ensemble_size,
            activation_fn=self.activation_fn,
        )
        return DFPNetwork(perception, measurement_net, goal_net, streams)

    @property
    def acting_network(self) -> DFPNetwork:
        """The weights that act greedily (``predict``): the averaged ones with weight averaging, else the trained ones."""
        return self.network if self.averaged_network is None else self.averaged_network

    def _network_inputs(self, obs: PyTorchObs) -> tuple[Any, th.Tensor, th.Tensor]:
        """The perception input, the scaled measurements and the goal module's input."""
        assert isinstance(obs, dict)
        obs = preprocess_obs(obs, self.observation_space, normalize_images=self.normalize_images)
        assert isinstance(obs, dict)
        perception_obs: Any = None
        if self.perception_keys:
            if issubclass(self.features_extractor_class, CombinedExtractor):
                perception_obs = {key: obs[key] for key in self.perception_keys}
            else:
                perception_obs = obs[OBSERVATION_KEY]
        goal = obs[GOAL_KEY]
        if self.goal_direction_input:
            goal = goal / goal.norm(dim=1, keepdim=True).clamp(min=1e-8)
        goal_input = (self.temporal_coefficients[:, None] * goal[:, None, :]).flatten(1)
        return perception_obs, obs[MEASUREMENTS_KEY] / self.measurement_input_scales, goal_input

    def _split_outputs(self, outputs: th.Tensor) -> th.Tensor:
        """(batch, copies, n_actions, outputs) -> (batch, copies, n_actions, n_future_steps, n_measurements)"""
        return outputs.view(*outputs.shape[:3], self.n_future_steps, self.n_measurements)

    def member_predictions(self, obs: PyTorchObs, network: DFPNetwork | None = None) -> th.Tensor:
        """
        Predicted changes of the (scaled) measurements by every copy of the streams.

        :param obs: Observation
        :param network: the weights to predict with (default: the trained ones)
        :return: shape (batch, ensemble_size, n_actions, n_future_steps, n_measurements)
        """
        return self._split_outputs((network or self.network)(*self._network_inputs(obs)))

    def forward(self, obs: PyTorchObs, network: DFPNetwork | None = None) -> th.Tensor:
        """
        Predicted changes of the (scaled) measurements for every action: the copies' mean.

        :param obs: Observation
        :param network: the weights to predict with (default: the trained ones)
        :return: shape (batch, n_actions, n_future_steps, n_measurements)
        """
        return self.member_predictions(obs, network).mean(dim=1)

    def greedy_actions(self, obs: PyTorchObs, network: DFPNetwork) -> th.Tensor:
        """The goal-weighted argmax of ``network``'s predictions, from the action stream alone (it ranks the actions)."""
        assert isinstance(obs, dict)
        action_stream = self._split_outputs(network.action_stream(*self._network_inputs(obs))).mean(dim=1)
        return goal_objective(action_stream, obs[GOAL_KEY].float(), self.temporal_coefficients).argmax(dim=1)

    def _predict(self, observation: PyTorchObs, deterministic: bool = True) -> th.Tensor:
        return self.greedy_actions(observation, self.acting_network)

    def obs_to_tensor(self, observation: np.ndarray | dict[str, np.ndarray]) -> tuple[PyTorchObs, bool]:
        check_observation(observation, self.observation_space)
        return super().obs_to_tensor(observation)

    def get_extra_state(self) -> dict[str, Any]:
        # The network values travel with the weights (in the state dict, as plain values): weights loaded
        # into a policy of other values (set_parameters, from a file or a dict) are refused
        return {"network_values": dataclasses.asdict(self.network_values)}

    def set_extra_state(self, state: dict[str, Any]) -> None:
        saved = NetworkValues(**state["network_values"])
        saved.refuse_changes("This model has", **dataclasses.asdict(self.network_values))

    def set_training_mode(self, mode: bool) -> None:
        # Called before every action and every update: skip walking the modules when nothing changes
        if mode != self.training:
            super().set_training_mode(mode)

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(
            dict(
                network_values=self.network_values,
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
