"""
The policies' network: its shapes, streams, inputs, goal objective (and the temporal coefficients
it weighs the offsets by), its optimizer, and the averaged weights that act.
"""

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from conftest import MODEL_LIST, SMALL_NET, cart_pole_env, corridor_env, random_observations, small_model
from stable_baselines3.common.utils import polyak_update

from sb3_dfp import DFP, EnsembleDFP, most_uncertain_action
from sb3_dfp.common.policies import goal_objective
from sb3_dfp.common.torch_layers import PredictionStreams
from sb3_dfp.envs import MountainCarMeasurements


@pytest.mark.parametrize("model_class", MODEL_LIST)
def test_network_shapes_and_defaults(model_class):
    model = model_class("MlpPolicy", corridor_env())
    network = model.policy.network
    # One copy of the streams for DFP, EnsembleDFP's five members
    n_copies = 1 if model_class is DFP else 5
    obs, _ = corridor_env().reset(seed=0)
    predictions = model.predict_future(obs)
    assert predictions.shape == (3, 6, 3)
    # The thesis' MiniGrid sizes: perception -> 128 -> 128, streams 384 -> 512 -> outputs
    assert [layer.out_features for layer in network.perception[1] if isinstance(layer, th.nn.Linear)] == [128, 128]
    assert network.streams.hidden[0].weight.shape == (2 * n_copies, 384, 512)
    assert network.streams.action.weight.shape == (n_copies, 512, 3 * 6 * 3)
    assert isinstance(model.policy.optimizer, th.optim.Adam)
    assert model.policy.optimizer.defaults["betas"] == (0.95, 0.999)


def test_no_perception_module_without_observation():
    env = MountainCarMeasurements(gym.make("MountainCar-v0"))
    model = DFP("MlpPolicy", env)
    assert not model.policy.perception_keys and model.policy.network.perception is None
    streams = model.policy.network.streams
    # The thesis' MountainCar sizes: E 256 -> 512 -> 18, A 256 -> 512 -> 54
    assert streams.hidden[0].weight.shape == (2, 256, 512)
    assert streams.expectation.weight.shape[2] == 18
    assert streams.action.weight.shape[2] == 54


def test_empty_modules_and_net_arch():
    model = small_model(policy_kwargs=dict(perception_arch=[16], measurement_arch=[], goal_arch=[], stream_arch=[32]))
    # An empty module passes its input on: 16 + 3 measurements + 6 x 3 goal inputs
    assert model.policy.network.streams.hidden[0].weight.shape[1] == 16 + 3 + 18
    model.learn(100)
    # SB3's net_arch names the layers after the input modules, as DQN's are the Q-network's hidden layers
    model = small_model(policy_kwargs=dict(net_arch=[24, 8]))
    assert model.policy.stream_arch == [24, 8]
    assert [tuple(layer.weight.shape[2:]) for layer in model.policy.network.streams.hidden[::2]] == [(24,), (8,)]
    with pytest.raises(ValueError, match="name the same layers"):
        small_model(policy_kwargs=dict(net_arch=[64], stream_arch=[32]))


@pytest.mark.parametrize("model_class", MODEL_LIST)
def test_action_stream_is_mean_subtracted(model_class):
    model = small_model(model_class)
    streams = model.policy.network.streams
    captured = {}
    streams.expectation.register_forward_hook(lambda module, inputs, output: captured.update(expectation=output))
    joint = th.randn(5, streams.hidden[0].weight.shape[1])
    predictions = streams(joint)
    # Averaged over actions, the prediction is the expectation stream alone
    th.testing.assert_close(predictions.mean(dim=2), captured["expectation"].transpose(0, 1))
    assert not th.allclose(predictions[:, :, 0], predictions[:, :, 1])


@pytest.mark.parametrize("ensemble_size", [1, 3])
@pytest.mark.parametrize("stream_arch", [[32], [32, 24]])
def test_action_stream_alone_is_the_full_forwards_action_stream(ensemble_size, stream_arch):
    # Acting runs only the action streams' hidden layers: the same numbers as in the full forward pass
    th.manual_seed(0)
    streams = PredictionStreams(20, stream_arch, n_actions=3, n_outputs=12, ensemble_size=ensemble_size)
    captured = {}
    streams.action.register_forward_hook(lambda module, inputs, output: captured.update(action=output))
    joint = th.randn(7, 20)
    streams(joint)
    full_pass = captured["action"].view(ensemble_size, 7, 3, 12).transpose(0, 1)
    alone = streams.action_stream(joint)
    assert alone.shape == (7, ensemble_size, 3, 12)
    th.testing.assert_close(alone, full_pass)


@pytest.mark.parametrize("model_class", MODEL_LIST)
def test_goal_objective_and_action_choice(model_class):
    predictions = th.randn(4, 3, 6, 2)
    goal = th.randn(4, 2)
    temporal = th.tensor([0.0, 0.0, 0.0, 0.5, 0.5, 1.0])
    expected = th.zeros(4, 3)
    for b in range(4):
        for a in range(3):
            for k in range(6):
                for j in range(2):
                    expected[b, a] += temporal[k] * goal[b, j] * predictions[b, a, k, j]
    th.testing.assert_close(goal_objective(predictions, goal, temporal), expected)

    # The policy acts by the argmax of the objective for the goal of each observation
    # (computed from the action stream alone, which must rank the actions as the full predictions do)
    model = small_model(model_class)
    obs = random_observations(64)
    obs_tensor, _ = model.policy.obs_to_tensor(obs)
    with th.no_grad():
        objective = goal_objective(model.policy(obs_tensor), obs_tensor["goal"], model.policy.temporal_coefficients)
    actions, _ = model.predict(obs, deterministic=True)
    np.testing.assert_array_equal(actions, objective.argmax(dim=1).numpy())
    assert len(np.unique(actions)) > 1


def test_other_future_steps_alone_take_the_thesis_coefficients():
    model = small_model(env=cart_pole_env(), future_steps=[1, 2, 4, 8])
    assert model.temporal_coefficients == (0.0, 0.5, 0.5, 1.0)


@pytest.mark.parametrize("model_class", MODEL_LIST)
def test_measurement_inputs_have_their_own_scales(model_class):
    """The measurement module reads m / measurement_input_scales (default 100, the DFP paper's), not the targets' scales."""
    obs = {key: th.as_tensor(value) for key, value in random_observations(4).items()}
    goal_size = SMALL_NET["goal_arch"][0]
    for input_scales, expected in ((None, [100.0] * 3), ([1.0, 2.0, 50.0], [1.0, 2.0, 50.0])):
        model = small_model(model_class, measurement_scales=[2.0, 4.0, 10.0], measurement_input_scales=input_scales)
        policy = model.policy
        joint = policy.network.joint(*policy._network_inputs(obs))
        measurement_part = joint[:, -2 * goal_size : -goal_size]
        reference = policy.network.measurement_net(obs["measurements"] / th.tensor(expected))
        th.testing.assert_close(measurement_part, reference)
        assert policy.measurement_input_scales.tolist() == expected
    # Saved and loaded with the model
    assert model.policy._get_constructor_parameters()["network_values"].measurement_input_scales == (1.0, 2.0, 50.0)


@pytest.mark.parametrize("model_class", MODEL_LIST)
def test_goal_direction_input_ignores_the_goals_length(model_class, tmp_path):
    """With goal_direction_input the goal module reads goal / |goal|: predictions are the same for 3 x goal."""
    obs = {key: th.as_tensor(value) for key, value in random_observations(4).items()}
    longer = {**obs, "goal": 3.0 * obs["goal"]}
    for direction_input in (False, True):
        model = small_model(model_class, policy_kwargs={**SMALL_NET, "goal_direction_input": direction_input})
        with th.no_grad():
            same = th.allclose(model.policy(obs), model.policy(longer), atol=1e-6)
        assert same == direction_input
    # The zero goal stays a zero input (no division by zero)
    zero = {**obs, "goal": th.zeros_like(obs["goal"])}
    assert th.isfinite(model.policy(zero)).all()
    model.save(tmp_path / "model")
    assert model_class.load(tmp_path / "model").policy.goal_direction_input


@pytest.mark.parametrize("model_class", MODEL_LIST)
def test_the_averaged_network_is_a_frozen_copy_kept_only_with_weight_averaging(model_class):
    plain = small_model(model_class).policy
    assert plain.averaged_network is None and plain.acting_network is plain.network
    policy = small_model(model_class, weight_averaging_tau=0.25).policy
    assert policy.averaged_network is not None and policy.averaged_network is not policy.network
    assert policy.acting_network is policy.averaged_network
    # It starts as the initial weights, which no gradient reaches: the optimizer moves the trained ones alone
    for trained, averaged in zip(policy.network.parameters(), policy.averaged_network.parameters(), strict=True):
        assert averaged is not trained and not averaged.requires_grad
        th.testing.assert_close(averaged, trained.detach(), rtol=0, atol=0)
    optimized = [parameter for group in policy.optimizer.param_groups for parameter in group["params"]]
    assert {id(parameter) for parameter in optimized} == {id(parameter) for parameter in policy.network.parameters()}


def _copies(parameters) -> list[th.Tensor]:
    return [parameter.detach().clone() for parameter in parameters]


@pytest.mark.parametrize("model_class", MODEL_LIST)
def test_averaged_weights_move_by_polyak_update(model_class):
    tau = 0.25
    # (a large learning rate, so that one step moves the weights far beyond the float tolerance)
    model = small_model(model_class, weight_averaging_tau=tau, learning_starts=0, train_freq=1, learning_rate=0.05)
    policy = model.policy
    initial = _copies(policy.network.parameters())
    expected = _copies(policy.averaged_network.parameters())
    model.learn(1)
    assert model._n_updates == 1
    trained = _copies(policy.network.parameters())
    assert not all(th.allclose(start, new) for start, new in zip(initial, trained, strict=True))
    # The first gradient step starts the average at the trained weights (polyak_update with tau 1:
    # the random initial weights are no average of trained ones), each later one moves it by tau
    polyak_update(trained, expected, 1.0)
    for averaged, wanted in zip(policy.averaged_network.parameters(), expected, strict=True):
        th.testing.assert_close(averaged, wanted, rtol=0, atol=0)
    model.learn(1, reset_num_timesteps=False)
    assert model._n_updates == 2
    trained = _copies(policy.network.parameters())
    polyak_update(trained, expected, tau)
    for averaged, wanted in zip(policy.averaged_network.parameters(), expected, strict=True):
        th.testing.assert_close(averaged, wanted, rtol=0, atol=0)
    assert not all(th.allclose(averaged, new) for averaged, new in zip(expected, trained, strict=True))

    # predict() and predict_future() use the average, collecting the trained weights
    obs = random_observations(16)
    obs_tensor, _ = policy.obs_to_tensor(obs)
    with th.no_grad():
        averaged_predictions = policy(obs_tensor, policy.averaged_network) * policy.measurement_scales
        averaged_actions = policy.greedy_actions(obs_tensor, policy.averaged_network)
        if model_class is DFP:
            collected = policy.greedy_actions(obs_tensor, policy.network)
        else:
            collected = most_uncertain_action(policy.member_predictions(obs_tensor), model.min_prediction_scale)
    np.testing.assert_allclose(model.predict_future(obs), averaged_predictions.numpy(), rtol=1e-6)
    assert not np.allclose(model.predict_future(obs), model._in_measurement_units(obs, policy))
    np.testing.assert_array_equal(model.predict(obs, deterministic=True)[0], averaged_actions.numpy())
    model.exploration_rate = 0.0
    model._last_obs = {key: np.asarray(value) for key, value in obs.items()}
    np.testing.assert_array_equal(model._sample_action(model.learning_starts, n_envs=16)[0], collected.numpy())
    if model_class is EnsembleDFP:
        # The members' own predictions are the trained weights' (those that explore)
        with th.no_grad():
            trained_members = policy.member_predictions(obs_tensor, policy.network) * policy.measurement_scales
            averaged_members = policy.member_predictions(obs_tensor, policy.averaged_network) * policy.measurement_scales
        np.testing.assert_allclose(model.predict_member_futures(obs), trained_members.numpy(), rtol=1e-6)
        assert not np.allclose(model.predict_member_futures(obs), averaged_members.numpy())


def test_given_optimizer_kwargs_add_to_the_papers_adam():
    model = small_model(env=cart_pole_env(), policy_kwargs=dict(optimizer_kwargs=dict(weight_decay=1e-5)))
    defaults = model.policy.optimizer.defaults
    assert (defaults["betas"], defaults["eps"], defaults["weight_decay"]) == ((0.95, 0.999), 1e-4, 1e-5)


def test_another_adam_implementation_replaces_the_fused_one():
    model = small_model(policy_kwargs=dict(SMALL_NET, optimizer_kwargs=dict(foreach=True)))
    assert model.policy.optimizer.defaults["foreach"] is True and not model.policy.optimizer.defaults["fused"]
    model.learn(60)
    assert small_model().policy.optimizer.defaults["fused"] is True
