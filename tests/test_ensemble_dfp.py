import numpy as np
import pytest
import torch as th
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.vec_env import SubprocVecEnv
from test_dfp import SMALL_NET, corridor_env, random_observations

from sb3_dfp import EnsembleDFP, most_uncertain_action
from sb3_dfp.ensemble_dfp.policies import exploration_scores


def thesis_training_policy(member_predictions: np.ndarray, min_prediction_scale: float) -> int:
    """A direct transcription of the thesis' per-action loop, for one observation (members, outputs, actions)."""
    n_actions = member_predictions.shape[2]
    variances = np.zeros(n_actions)
    for action in range(n_actions):
        scale = np.max(np.abs(member_predictions[:, :, action]))
        if scale < min_prediction_scale:
            scale = 1
        variances[action] = np.var(member_predictions[:, :, action] / scale)
    return int(np.argmax(variances))


def small_ensemble(env=None, **kwargs) -> EnsembleDFP:
    kwargs.setdefault("policy_kwargs", SMALL_NET)
    return EnsembleDFP("MlpPolicy", env if env is not None else corridor_env(), learning_starts=50, batch_size=16, **kwargs)


@pytest.mark.parametrize("as_tensor", [False, True])
def test_most_uncertain_action_matches_the_thesis_loop(as_tensor):
    rng = np.random.default_rng(0)
    batch, members, n_actions, n_steps, n_measurements = 200, 5, 4, 6, 3
    # Predictions of many scales: some actions near zero (below v_l), some large
    scales = 10.0 ** rng.uniform(-4, 3, size=(batch, 1, n_actions, 1, 1))
    predictions = (rng.normal(size=(batch, members, n_actions, n_steps, n_measurements)) * scales).astype(np.float32)
    # The thesis' layout: (members, outputs, actions)
    expected = [
        thesis_training_policy(predictions[b].transpose(0, 2, 3, 1).reshape(members, -1, n_actions), 0.05)
        for b in range(batch)
    ]
    inputs = th.as_tensor(predictions) if as_tensor else predictions
    actions = most_uncertain_action(inputs, 0.05)
    assert isinstance(actions, th.Tensor if as_tensor else np.ndarray)
    np.testing.assert_array_equal(np.asarray(actions), expected)
    assert len(set(expected)) == n_actions  # every action wins somewhere: the check is not trivial


def test_the_disagreement_score_is_the_members_variance_per_output():
    rng = np.random.default_rng(1)
    predictions = rng.normal(size=(50, 5, 3, 6, 2)).astype(np.float32)
    expected = predictions.var(axis=1).mean(axis=(2, 3))  # (batch, actions)
    scores = exploration_scores(th.as_tensor(predictions), score="disagreement")
    np.testing.assert_allclose(scores.numpy(), expected, rtol=1e-5)
    np.testing.assert_array_equal(most_uncertain_action(predictions, score="disagreement"), expected.argmax(axis=1))


def test_only_the_disagreement_score_ignores_the_shape_of_agreed_predictions():
    # Every member predicts the same future: action 0 rises over the offsets, action 1 stays flat
    agreed = th.zeros(1, 5, 2, 6, 2)
    agreed[0, :, 0, :, 0] = th.linspace(0.0, 1.0, 6)
    agreed[0, :, 1] = 0.5
    assert exploration_scores(agreed, score="thesis")[0].argmax() == 0  # the shape of the mean counts
    np.testing.assert_array_equal(exploration_scores(agreed, score="disagreement").numpy(), 0.0)
    # A small disagreement on action 1 decides the disagreement score
    agreed[0, :, 1, -1, 1] += th.tensor([0.0, 0.01, -0.01, 0.02, -0.02])
    assert most_uncertain_action(agreed, score="disagreement")[0] == 1
    assert most_uncertain_action(agreed, score="thesis")[0] == 0


def test_exploration_picks_the_action_the_members_disagree_on():
    model = small_ensemble()
    model.exploration_rate = 0.0
    obs, _ = corridor_env().reset(seed=0)
    predictions = th.ones(1, 5, 3, 6, 3)
    predictions[0, :, 2, 0, 0] = th.tensor([1.0, 2.0, 3.0, 4.0, 5.0])  # disagreement on action 2 only
    predictions[0, :, 0] += 5.0  # the goal (green goals) prefers action 0
    model.policy.member_predictions = lambda obs: predictions  # type: ignore[method-assign]
    assert model.predict(obs, deterministic=False)[0] == 2


def test_goal_directed_exploration_option():
    model = small_ensemble(uncertainty_exploration=False)
    model.exploration_rate = 0.0
    obs = random_observations(64)
    np.testing.assert_array_equal(model.predict(obs)[0], model.predict(obs, deterministic=True)[0])
    model.policy.uncertainty_exploration = True
    assert (model.predict(obs)[0] != model.predict(obs, deterministic=True)[0]).any()


def test_goal_directed_episodes_act_for_their_goal_while_the_others_explore():
    env = make_vec_env(corridor_env, n_envs=2)
    model = small_ensemble(env=env, goal_directed_episodes=0.5, exploration_initial_eps=0.0, exploration_final_eps=0.0, seed=0)
    model.learn(100)
    greedy, _ = model.predict(model._last_obs, deterministic=True)
    uncertain, _ = model.predict(model._last_obs)
    assert (greedy != uncertain).any()  # the two policies differ here, so the check is not trivial
    for rows in ([True, False], [False, True]):
        model._goal_directed_envs = np.array(rows)
        actions, _ = model._sample_action(learning_starts=0, n_envs=2)
        np.testing.assert_array_equal(actions, np.where(rows, greedy, uncertain))
    assert model.policy.goal_directed_rows is None  # only set while an action is drawn


@pytest.mark.parametrize("fraction", [0.0, 1.0])
def test_goal_directed_episodes_are_drawn_when_an_episode_starts(fraction):
    model = small_ensemble(goal_directed_episodes=fraction)
    model.learn(300)  # the corridor's episodes end within it
    np.testing.assert_array_equal(model._goal_directed_envs, [fraction == 1.0])
    model._goal_directed_envs = np.array([fraction != 1.0])
    model.learn(300, reset_num_timesteps=False)
    np.testing.assert_array_equal(model._goal_directed_envs, [fraction == 1.0])


@pytest.mark.parametrize("exploration_fraction, goal_directed_at_the_end", [(0.5, True), (1.0, False)])
def test_episodes_after_the_uncertainty_exploration_fraction_act_for_their_goal(
    exploration_fraction, goal_directed_at_the_end
):
    model = small_ensemble(goal_directed_episodes=0.0, uncertainty_exploration_fraction=exploration_fraction)
    model.learn(600)  # the corridor's episodes end within 300 steps: one starts in the second half
    np.testing.assert_array_equal(model._goal_directed_envs, [goal_directed_at_the_end])


def test_inference_is_the_goal_argmax_of_the_members_mean():
    model = small_ensemble()
    obs = random_observations(64)
    members = model.predict_member_futures(obs)
    assert members.shape == (64, 5, 3, 6, 3)
    np.testing.assert_allclose(model.predict_future(obs), members.mean(axis=1), rtol=1e-5, atol=1e-6)
    objective = np.einsum("bmatj,t,bj->ba", members.mean(axis=1)[:, None], model.policy.temporal.numpy(), obs["goal"])
    np.testing.assert_array_equal(model.predict(obs, deterministic=True)[0], objective.argmax(axis=1))


def test_members_differ_at_initialisation_and_share_the_input_modules():
    model = small_ensemble()
    streams = model.policy.streams
    assert streams.action.weight.shape[0] == 5
    weights = streams.action.weight.detach()
    assert all(not th.allclose(weights[0], weights[i]) for i in range(1, 5))
    obs, _ = corridor_env().reset(seed=0)
    members = model.predict_member_futures(obs)
    assert members.std(axis=0).mean() > 1e-3
    # One perception, measurement and goal module for all members
    assert sum(1 for name, _ in model.policy.named_children() if name.endswith("_net")) == 3


# (bootstrapped targets: the members' mean prediction later on, the member mask on top)
@pytest.mark.parametrize("bootstrap, bootstrapped_target_weight", [(False, 0.0), (True, 0.0), (True, 0.5)])
def test_members_converge_on_a_deterministic_target(bootstrap, bootstrapped_target_weight):
    # Only the step counter is predictable and deterministic here: -k at offset k for every action
    model = small_ensemble(
        env=corridor_env(goal=(0.0, 0.0, 1.0)),
        learning_rate=1e-3,
        train_freq=1,
        bootstrap=bootstrap,
        bootstrapped_target_weight=bootstrapped_target_weight,
        measurement_scales=(1.0, 1.0, 10.0),
        future_steps=(1, 2, 4),
        temporal_coefficients=(0.0, 0.0, 1.0),
        seed=0,
    )
    obs, _ = corridor_env().reset(seed=0)
    before = model.predict_member_futures(obs)[..., 2].std(axis=0).mean()
    model.learn(2500)
    after = model.predict_member_futures(obs)[..., 2]
    # The members' spread shrinks to the SGD noise floor (measured: about 0.2x), around the true change
    assert after.std(axis=0).mean() < 0.3 * before
    np.testing.assert_allclose(after.mean(axis=0), -np.array([[1, 2, 4]] * 3), atol=0.5)
    assert "train/ensemble_variance" in model.logger.name_to_value


def test_save_load_keeps_every_member(tmp_path):
    model = small_ensemble(ensemble_size=3, min_prediction_scale=0.1, bootstrap=True, exploration_score="disagreement")
    model.learn(200)
    model.save(tmp_path / "ensemble")
    loaded = EnsembleDFP.load(tmp_path / "ensemble", env=corridor_env())
    obs = random_observations(8)
    np.testing.assert_array_equal(loaded.predict_member_futures(obs), model.predict_member_futures(obs))
    assert loaded.predict_member_futures(obs).shape[1] == 3
    assert (loaded.policy.min_prediction_scale, loaded.bootstrap) == (0.1, True)
    assert loaded.policy.exploration_score == "disagreement"
    loaded.learn(100, reset_num_timesteps=False)


def test_multi_env():
    env = make_vec_env(corridor_env, n_envs=2, vec_env_cls=SubprocVecEnv)
    model = small_ensemble(env=env, train_freq=2, bootstrap=True)
    model.learn(300)
    assert model.replay_buffer.size() == 150
    env.close()


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (dict(ensemble_size=1), "ensemble_size"),
        (dict(ensemble_size=2.5), "ensemble_size"),
        (dict(min_prediction_scale=-0.1), "v_l"),
        (dict(exploration_score="variance"), "exploration_score must be one of"),
        (dict(goal_directed_episodes=1.5), "goal_directed_episodes"),
        (dict(uncertainty_exploration_fraction=-0.2), "uncertainty_exploration_fraction"),
    ],
)
def test_bad_ensemble_parameters(kwargs, message):
    with pytest.raises(ValueError, match=message):
        small_ensemble(**kwargs)
