"""
Models, their averaged weights and their replay buffers saved and loaded: what load() takes from its
arguments (overrides, an env or its id), what a loaded buffer takes from the model that loads it
(its targets), and what load() and load_replay_buffer() refuse.
"""

import numpy as np
import pytest
import torch as th
from conftest import MODEL_LIST, SMALL_NET, cart_pole_env, corridor_env, random_observations, small_model
from stable_baselines3.common.env_util import make_vec_env

from sb3_dfp import DFP, EnsembleDFP, EventReplayBuffer


@pytest.mark.parametrize("model_class", MODEL_LIST)
def test_save_load_round_trip(model_class, tmp_path):
    members = dict(ensemble_size=3, min_prediction_scale=0.1) if model_class is EnsembleDFP else {}
    model = small_model(
        model_class, measurement_scales=[1.0, 1.0, 5.0], future_steps=(1, 3, 9), temporal_coefficients=(0, 1, 1), **members
    )
    model.learn(300)
    model.save(tmp_path / "model")
    loaded = model_class.load(tmp_path / "model", env=corridor_env())
    assert type(loaded.policy) is type(model.policy)
    obs = random_observations(8)
    np.testing.assert_array_equal(loaded.predict_future(obs), model.predict_future(obs))
    np.testing.assert_array_equal(loaded.predict(obs, deterministic=True)[0], model.predict(obs, deterministic=True)[0])
    assert list(loaded.future_steps) == [1, 3, 9]
    assert loaded.policy.temporal_coefficients.tolist() == [0.0, 1.0, 1.0]
    if model_class is EnsembleDFP:
        # Every member is kept
        np.testing.assert_array_equal(loaded.predict_member_futures(obs), model.predict_member_futures(obs))
        assert loaded.predict_member_futures(obs).shape[1] == 3
        assert loaded.min_prediction_scale == 0.1
    # It learns on, with a replay buffer saved apart
    model.save_replay_buffer(tmp_path / "buffer")
    loaded.load_replay_buffer(tmp_path / "buffer")
    assert loaded.replay_buffer.size() == model.replay_buffer.size()
    loaded.set_env(corridor_env(goal=(0.0, 1.0, 0.0)))
    loaded.learn(200, reset_num_timesteps=False)
    assert loaded.num_timesteps >= 500


@pytest.mark.parametrize("model_class", MODEL_LIST)
def test_averaged_weights_round_trip_through_save_load(model_class, tmp_path):
    # (a large learning rate, so that the trained weights move far from their average)
    model = small_model(model_class, weight_averaging_tau=0.25, learning_rate=0.05)
    model.learn(200)
    # The average is part of the policy's state dict, beside the trained weights
    state = model.policy.state_dict()
    averaged = [key.removeprefix("averaged_network.") for key in state if key.startswith("averaged_network.")]
    assert averaged and averaged == [key.removeprefix("network.") for key in state if key.startswith("network.")]
    model.save(tmp_path / "averaged")
    loaded = model_class.load(tmp_path / "averaged", env=corridor_env())
    assert loaded.policy.averaged_network is not None
    loaded_average = {name: value.clone() for name, value in loaded.policy.averaged_network.state_dict().items()}
    for name, value in model.policy.averaged_network.state_dict().items():
        th.testing.assert_close(loaded_average[name], value, rtol=0, atol=0)
    obs = random_observations(16)
    np.testing.assert_array_equal(loaded.predict_future(obs), model.predict_future(obs))
    np.testing.assert_array_equal(loaded.predict(obs, deterministic=True)[0], model.predict(obs, deterministic=True)[0])
    # (the average is not the trained weights, so the checks above can fail)
    assert not np.allclose(loaded.predict_future(obs), loaded._in_measurement_units(obs, loaded.policy))
    # A loaded model averages on
    loaded.learn(100, reset_num_timesteps=False)
    assert any(
        not th.equal(loaded_average[name], value) for name, value in loaded.policy.averaged_network.state_dict().items()
    )


@pytest.mark.parametrize("model_class", MODEL_LIST)
def test_load_refuses_to_switch_weight_averaging_on_or_off(model_class, tmp_path):
    averaging = small_model(model_class, weight_averaging_tau=0.25)
    # (an average away from the weights, so that a loaded model that restarted it would show)
    with th.no_grad():
        for parameter in averaging.policy.averaged_network.parameters():
            parameter.add_(1.0)
    averaging.save(tmp_path / "averaged")
    small_model(model_class).save(tmp_path / "plain")
    refused = r"load\(\) was given values the saved weights were not trained with \(\(saved, given\) by name\): "
    with pytest.raises(ValueError, match=refused + r"\{'weight_averaging': \(True, False\)\}"):
        model_class.load(tmp_path / "averaged", weight_averaging_tau=1.0)
    with pytest.raises(ValueError, match=refused + r"\{'weight_averaging': \(False, True\)\}"):
        model_class.load(tmp_path / "plain", weight_averaging_tau=0.5)
    # Another tau below 1 keeps the saved average
    loaded = model_class.load(tmp_path / "averaged", weight_averaging_tau=0.5)
    assert loaded.weight_averaging_tau == 0.5 and loaded.policy.averaged_network is not None
    saved_average = averaging.policy.averaged_network.state_dict()
    for name, value in loaded.policy.averaged_network.state_dict().items():
        th.testing.assert_close(value, saved_average[name], rtol=0, atol=0)
        assert not th.equal(value, loaded.policy.network.state_dict()[name])


def test_loading_a_file_into_the_other_class_is_refused(tmp_path):
    small_model(DFP).save(tmp_path / "dfp")
    small_model(EnsembleDFP, ensemble_size=2).save(tmp_path / "ensemble")
    hint = r"a model saved by another algorithm loads with that algorithm's load\(\) \(DFP.load, EnsembleDFP.load\)"
    with pytest.raises(ValueError, match=rf"^EnsembleDFP cannot use DFPPolicy, which is no EnsembleDFPPolicy: {hint}"):
        EnsembleDFP.load(tmp_path / "dfp.zip")
    # also when given an ensemble's parameter, which the DFP file has no saved value of
    with pytest.raises(ValueError, match=rf"^EnsembleDFP cannot use DFPPolicy, which is no EnsembleDFPPolicy: {hint}"):
        EnsembleDFP.load(tmp_path / "dfp.zip", ensemble_size=5)
    with pytest.raises(ValueError, match=rf"^DFP cannot use EnsembleDFPPolicy, which is no DFPPolicy: {hint}"):
        DFP.load(tmp_path / "ensemble.zip")


def test_load_overrides_reach_the_model_and_the_buffer(tmp_path):
    # (the RL Zoo's -i passes the yml's values this way)
    model = small_model()
    model.learn(100)
    model.save(tmp_path / "model")
    loaded = DFP.load(
        tmp_path / "model.zip", env=corridor_env(), min_horizon=2, learning_rate=5e-4, exploration_final_eps=0.05, batch_size=8
    )
    assert (loaded.learning_rate, loaded.exploration_final_eps, loaded.batch_size) == (5e-4, 0.05, 8)
    assert loaded.replay_buffer.min_horizon == 2
    # The saved weights are kept
    for saved, kept in zip(model.policy.state_dict().values(), loaded.policy.state_dict().values(), strict=True):
        th.testing.assert_close(saved, kept)
    loaded.learn(100, reset_num_timesteps=False)


def test_load_refuses_the_values_the_saved_weights_compute_with(tmp_path):
    small_model().save(tmp_path / "model")
    refused = r"load\(\) was given values the saved weights were not trained with \(\(saved, given\) by name\): "
    for overrides, changed in [
        (dict(future_steps=[1, 2, 3, 4, 5, 6]), r"\{'future_steps': \(\(1, 2, 4, 8, 16, 32\), \(1, 2, 3, 4, 5, 6\)\)\}"),
        (
            dict(temporal_coefficients="uniform"),
            r"\{'temporal_coefficients': \(\(0.0, 0.0, 0.0, 0.5, 0.5, 1.0\), \(1.0, 1.0, 1.0, 1.0, 1.0, 1.0\)\)\}",
        ),
        (dict(measurement_scales=[2.0, 2.0, 2.0]), r"\{'measurement_scales': \(\(1.0, 1.0, 1.0\), \(2.0, 2.0, 2.0\)\)\}"),
        (
            dict(measurement_input_scales=[1.0, 1.0, 1.0]),
            r"\{'measurement_input_scales': \(\(100.0, 100.0, 100.0\), \(1.0, 1.0, 1.0\)\)\}",
        ),
    ]:
        with pytest.raises(ValueError, match=refused + changed):
            DFP.load(tmp_path / "model.zip", **overrides)
    # The same values again are no change
    assert DFP.load(tmp_path / "model.zip", temporal_coefficients="thesis").temporal_coefficients == (
        0.0,
        0.0,
        0.0,
        0.5,
        0.5,
        1.0,
    )
    small_model(EnsembleDFP, ensemble_size=2).save(tmp_path / "ensemble")
    with pytest.raises(ValueError, match=refused + r"\{'ensemble_size': \(2, 3\)\}"):
        EnsembleDFP.load(tmp_path / "ensemble.zip", ensemble_size=3)


@pytest.fixture
def saved_model(tmp_path):
    """A DFP trained 200 steps on CartPole, saved: the file."""
    model = small_model(env=cart_pole_env(), seed=0)
    model.learn(200)
    model.save(tmp_path / "model")
    return tmp_path / "model.zip"


def test_load_refuses_keywords_that_are_no_parameters(saved_model):
    with pytest.raises(TypeError, match=r"\['event_replay_fractoin'\], which are no parameters of DFP"):
        DFP.load(saved_model, event_replay_fractoin=0.5)
    with pytest.raises(TypeError, match="no parameters of DFP"):
        DFP.load(saved_model, ensemble_size=5)
    with pytest.raises(ValueError, match="Pass future_steps to the algorithm itself"):
        DFP.load(saved_model, replay_buffer_kwargs=dict(future_steps=[1, 2]))


def test_load_accepts_the_saved_values_in_another_spelling(saved_model):
    model = DFP.load(saved_model, temporal_coefficients="thesis", measurement_scales=[1], future_steps=[1.0, 2, 4, 8, 16, 32])
    assert model.future_steps == (1, 2, 4, 8, 16, 32)


def test_load_refuses_an_env_of_other_measurements(saved_model):
    with pytest.raises(ValueError, match="build the env as it was trained"):
        DFP.load(saved_model, env=cart_pole_env(measure=lambda o, r, i: [r, r], n_measurements=2))


def test_a_loaded_exploration_schedule_sets_the_exploration_rate(saved_model):
    model = DFP.load(saved_model, exploration_initial_eps=0.0, exploration_final_eps=0.0)
    assert model.exploration_rate == 0.0


def test_load_makes_the_env_from_its_id(tmp_path):
    small_model(env="CartPole-v1").save(tmp_path / "model")
    model = DFP.load(tmp_path / "model.zip", env="CartPole-v1")
    assert model.get_env().observation_space["measurements"].shape == (1,)
    model.learn(100)


def test_load_with_fewer_future_steps_is_refused_for_the_future_steps(tmp_path):
    # The saved coefficients (one per saved offset) no longer fit either, but the offsets are what load() was given
    small_model().save(tmp_path / "model")
    refused = r"load\(\) was given values the saved weights were not trained with .*"
    refused += r"'future_steps': \(\(1, 2, 4, 8, 16, 32\), \(1, 2, 4\)\)"
    with pytest.raises(ValueError, match=refused):
        DFP.load(tmp_path / "model.zip", future_steps=[1, 2, 4])


def test_load_accepts_the_policy_kwargs_used_to_train(tmp_path):
    small_model().save(tmp_path / "model")
    loaded = DFP.load(tmp_path / "model.zip", policy_kwargs=dict(SMALL_NET))
    assert loaded.policy_kwargs == SMALL_NET
    assert loaded.policy.n_future_steps == 6


def test_a_loaded_model_holds_no_random_action(tmp_path):
    model = small_model(env=make_vec_env(corridor_env, n_envs=2), exploration_max_duration=8)
    model.learn(100)
    assert len(model._held_random_actions.steps) == 2
    # The held random actions belong to the episodes being collected: a loaded model starts without, for its own envs
    model.save(tmp_path / "model")
    loaded = DFP.load(tmp_path / "model", env=make_vec_env(corridor_env, n_envs=3))
    assert loaded.exploration_max_duration == 8
    assert loaded._held_random_actions.steps.tolist() == [0, 0, 0]


def test_a_loaded_replay_buffer_keeps_its_records_and_takes_the_models_event_replay_fraction(tmp_path):
    model = small_model(event_replay_fraction=0.5)
    model.learn(200)
    assert model.replay_buffer.event_replay_fraction == 0.5
    # The corridor's counters change: their changes were recorded, row by row
    assert model.replay_buffer.measurement_changes[:, : model.replay_buffer.size()].any()
    model.save_replay_buffer(tmp_path / "with_changes")
    plain = small_model()
    plain.learn(200)
    plain.save_replay_buffer(tmp_path / "without_changes")
    with pytest.raises(
        ValueError, match=r"event_replay_fraction=0.5 needs an EventReplayBuffer.*the file holds a MultiHorizonReplayBuffer"
    ):
        small_model(event_replay_fraction=0.5).load_replay_buffer(tmp_path / "without_changes")
    uniform = small_model()
    uniform.load_replay_buffer(tmp_path / "with_changes")
    assert isinstance(uniform.replay_buffer, EventReplayBuffer)
    assert uniform.replay_buffer.event_replay_fraction == 0.0
    # Sampled uniformly, it still records the changes of its new rows, for a later model that replays them
    uniform.learn(200, reset_num_timesteps=False)
    assert uniform.replay_buffer.measurement_changes[:, 200:400].any()
    again = small_model(event_replay_fraction=0.25)
    again.load_replay_buffer(tmp_path / "with_changes")
    again.learn(100, reset_num_timesteps=False)
    assert again.replay_buffer.event_replay_fraction == 0.25


def test_a_loaded_replay_buffer_draws_the_models_targets(tmp_path):
    collector = small_model(env=cart_pole_env(), seed=0)
    collector.learn(300)
    collector.save_replay_buffer(tmp_path / "buffer")
    offsets = [2, 4, 8, 16, 32, 64]
    model = small_model(
        env=cart_pole_env(),
        future_steps=offsets,
        min_horizon=3,
        replay_buffer_kwargs=dict(mask_after_termination=True),
        seed=0,
    )
    model.load_replay_buffer(tmp_path / "buffer")
    buffer = model.replay_buffer
    assert (buffer.future_steps, buffer.min_horizon, buffer.mask_after_termination) == (tuple(offsets), 3, True)
    # The first offset's targets are two steps' return (CartPole pays 1 per step), not one
    samples = buffer.sample(256)
    first = samples.targets[:, 0, 0][samples.target_mask[:, 0]]
    assert len(first) and th.all(first == 2.0)


def test_a_replay_buffer_of_another_env_is_refused(tmp_path):
    collector = small_model(env="MiniGridDFP-Small-v0", seed=0)
    collector.learn(100)
    collector.save_replay_buffer(tmp_path / "buffer")
    model = small_model(env=cart_pole_env(), seed=0)
    own = model.replay_buffer
    with pytest.raises(ValueError, match="observation shapes"):
        model.load_replay_buffer(tmp_path / "buffer")
    # The refused buffer is not kept: the model goes on with its own
    assert model.replay_buffer is own
    model.learn(60)
    assert model.replay_buffer.size() == 60


def test_a_replay_buffer_of_another_size_is_refused(tmp_path):
    collector = small_model(env=cart_pole_env(), seed=0, buffer_size=5000)
    collector.learn(100)
    collector.save_replay_buffer(tmp_path / "buffer")
    with pytest.raises(ValueError, match="rows per env"):
        small_model(env=cart_pole_env(), buffer_size=300).load_replay_buffer(tmp_path / "buffer")


def test_loading_a_replay_buffer_of_another_n_envs_is_refused(tmp_path):
    two = small_model(env=make_vec_env(corridor_env, n_envs=2))
    two.learn(100)
    two.save_replay_buffer(tmp_path / "buffer")
    one = small_model()
    with pytest.raises(
        ValueError,
        match=r"The replay buffer holds \(n_envs, .*\) \(2, .*\), the model collects \(1, ",
    ):
        one.load_replay_buffer(tmp_path / "buffer.pkl")


@pytest.mark.parametrize("model_class", MODEL_LIST)
def test_training_resumes_after_save_and_load_as_without_them(model_class, tmp_path):
    # The optimizer is saved with the policy, as DQN's: Adam's step count and moments, then the same update
    model = small_model(model_class, seed=0)
    model.learn(200)
    model.save(tmp_path / "model")
    loaded = model_class.load(tmp_path / "model", env=corridor_env())
    saved_state, loaded_state = model.policy.optimizer.state_dict(), loaded.policy.optimizer.state_dict()
    assert saved_state["state"] and saved_state["state"].keys() == loaded_state["state"].keys()
    for index, state in saved_state["state"].items():
        for name in ("step", "exp_avg", "exp_avg_sq"):
            th.testing.assert_close(loaded_state["state"][index][name], state[name], rtol=0, atol=0)
    batch = model.replay_buffer.sample(16)
    for trained in (model, loaded):
        loss, _ = trained._prediction_loss(batch)
        trained.policy.optimizer.zero_grad()
        loss.backward()
        trained.policy.optimizer.step()
    for after_save, unsaved in zip(loaded.policy.parameters(), model.policy.parameters(), strict=True):
        th.testing.assert_close(after_save, unsaved, rtol=0, atol=0)


@pytest.mark.parametrize("model_class", MODEL_LIST)
def test_network_values_cannot_come_in_by_custom_objects_or_set_parameters(model_class, tmp_path):
    model = small_model(model_class)
    model.save(tmp_path / "model")
    refused = (
        r"values the saved weights were not trained with .*'measurement_scales': \(\(1.0, 1.0, 1.0\), \(10.0, 10.0, 10.0\)\)"
    )
    with pytest.raises(ValueError, match=refused):
        model_class.load(tmp_path / "model", custom_objects=dict(measurement_scales=[10.0] * 3))
    with pytest.raises(ValueError, match="future_steps"):
        model_class.load(tmp_path / "model", custom_objects=dict(future_steps=[1, 2, 4, 8, 16, 64]))
    other = small_model(model_class, measurement_scales=[10.0] * 3)
    with pytest.raises(ValueError, match="This model has values the saved weights were not trained with"):
        other.set_parameters(tmp_path / "model")
    # The same values go through, and the weights are the file's
    same = small_model(model_class, seed=1)
    same.set_parameters(tmp_path / "model")
    obs = random_observations(4)
    np.testing.assert_array_equal(same.predict_future(obs), model.predict_future(obs))


def test_a_policy_file_names_the_policy_class_that_loads_it(tmp_path):
    from sb3_dfp.dfp.policies import DFPPolicy
    from sb3_dfp.ensemble_dfp.policies import EnsembleDFPPolicy

    small_model(DFP).policy.save(tmp_path / "dfp_policy")
    small_model(EnsembleDFP).policy.save(tmp_path / "ensemble_policy")
    with pytest.raises(
        ValueError, match=r"that is a EnsembleDFPPolicy's network \(load a saved policy with EnsembleDFPPolicy.load\)"
    ):
        DFPPolicy.load(tmp_path / "ensemble_policy")
    with pytest.raises(ValueError, match=r"that is a DFPPolicy's network \(load a saved policy with DFPPolicy.load\)"):
        EnsembleDFPPolicy.load(tmp_path / "dfp_policy")
    assert EnsembleDFPPolicy.load(tmp_path / "ensemble_policy").ensemble_size == 5


@pytest.mark.parametrize("model_class", MODEL_LIST)
def test_parameters_of_other_network_values_are_refused_from_a_dict_too(model_class):
    # The network values travel in the policy's state dict (its extra state), so get_parameters() carries them
    model, other = small_model(model_class), small_model(model_class, measurement_scales=[10.0] * 3)
    with pytest.raises(ValueError, match=r"This model has values .*'measurement_scales': \(\(1.0, 1.0, 1.0\), \(10.0,"):
        other.set_parameters(model.get_parameters())
    same = small_model(model_class, seed=3)
    same.set_parameters(model.get_parameters())
    obs = random_observations(4)
    np.testing.assert_array_equal(same.predict_future(obs), model.predict_future(obs))
