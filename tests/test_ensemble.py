"""Ensemble-DFP: the members, the thesis' uncertainty exploration, and the episodes that act for their goal."""

import numpy as np
import pytest
import torch as th
from conftest import corridor_env, random_observations, small_model
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.env_util import make_vec_env

from sb3_dfp import EnsembleDFP, most_uncertain_action
from sb3_dfp.common.torch_layers import EnsembleLinear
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


def test_the_thesis_score_counts_the_shape_of_agreed_predictions():
    # Every member predicts the same future: action 0 rises over the offsets, action 1 stays flat
    agreed = th.zeros(1, 5, 2, 6, 2)
    agreed[0, :, 0, :, 0] = th.linspace(0.0, 1.0, 6)
    agreed[0, :, 1] = 0.5
    assert exploration_scores(agreed)[0].argmax() == 0  # the shape of the mean counts
    # A small disagreement on action 1 does not outweigh it
    agreed[0, :, 1, -1, 1] += th.tensor([0.0, 0.01, -0.01, 0.02, -0.02])
    assert most_uncertain_action(agreed)[0] == 0


def test_exploration_picks_the_action_the_members_disagree_on():
    model = small_model(EnsembleDFP)
    model.exploration_rate = 0.0
    obs, _ = corridor_env().reset(seed=0)
    predictions = th.ones(1, 5, 3, 6, 3)
    predictions[0, :, 2, 0, 0] = th.tensor([1.0, 2.0, 3.0, 4.0, 5.0])  # disagreement on action 2 only
    predictions[0, :, 0] += 5.0  # the goal (green goals) prefers action 0
    model.policy.member_predictions = lambda obs: predictions  # type: ignore[method-assign]
    model._last_obs = {key: np.asarray(value)[None] for key, value in obs.items()}
    assert model._sample_action(learning_starts=0)[0] == [2]
    # predict() acts for the goal, SB3's default call too (deterministic=False): the exploration is the training's
    model.policy.network.action_stream = lambda *inputs: predictions.flatten(3)  # type: ignore[method-assign]
    assert model.predict(obs, deterministic=True)[0] == 0
    assert model.predict(obs)[0] == 0


def test_goal_directed_episodes_act_for_their_goal_while_the_others_explore():
    env = make_vec_env(corridor_env, n_envs=2)
    model = small_model(
        EnsembleDFP, env=env, goal_directed_probability=0.5, exploration_initial_eps=0.0, exploration_final_eps=0.0, seed=0
    )
    model.learn(100)
    greedy, _ = model.predict(model._last_obs, deterministic=True)
    obs_tensor, _ = model.policy.obs_to_tensor(model._last_obs)
    with th.no_grad():
        uncertain = most_uncertain_action(model.policy.member_predictions(obs_tensor), model.min_prediction_scale).numpy()
    assert (greedy != uncertain).any()  # the two policies differ here, so the check is not trivial
    for rows in ([True, False], [False, True]):
        model._goal_directed_envs = np.array(rows)
        actions, _ = model._sample_action(learning_starts=0, n_envs=2)
        np.testing.assert_array_equal(actions, np.where(rows, greedy, uncertain))


@pytest.mark.parametrize("probability", [0.0, 1.0])
def test_goal_directed_episodes_are_drawn_when_an_episode_starts(probability):
    model = small_model(EnsembleDFP, goal_directed_probability=probability)
    model.learn(300)  # the corridor's episodes end within it
    np.testing.assert_array_equal(model._goal_directed_envs, [probability == 1.0])
    model._goal_directed_envs = np.array([probability != 1.0])
    model.learn(300, reset_num_timesteps=False)
    np.testing.assert_array_equal(model._goal_directed_envs, [probability == 1.0])


@pytest.mark.parametrize("uncertainty_exploration_end, goal_directed_at_the_end", [(0.5, True), (1.0, False)])
def test_episodes_after_the_uncertainty_exploration_end_act_for_their_goal(
    uncertainty_exploration_end, goal_directed_at_the_end
):
    model = small_model(EnsembleDFP, goal_directed_probability=0.0, uncertainty_exploration_end=uncertainty_exploration_end)
    model.learn(600)  # the corridor's episodes end within 300 steps: one starts in the second half
    np.testing.assert_array_equal(model._goal_directed_envs, [goal_directed_at_the_end])


class GoalDirectedAtStart(BaseCallback):
    """Which envs' first episodes act for their goal when a learn call starts."""

    def _on_training_start(self) -> None:
        self.goal_directed = self.model._goal_directed_envs.copy()

    def _on_step(self) -> bool:
        return True


def test_the_episodes_a_learn_call_starts_explore_by_that_calls_progress(tmp_path):
    # At the end of a call the progress is past the cut-off (0.5): its last episodes act for their goal;
    # a new call's, and a loaded model's, start at the beginning of their own training, so they explore
    model = small_model(EnsembleDFP, goal_directed_probability=0.0, uncertainty_exploration_end=0.5)
    model.learn(600)
    np.testing.assert_array_equal(model._goal_directed_envs, [True])
    model.save(tmp_path / "model")
    for learner in (model, EnsembleDFP.load(tmp_path / "model", env=corridor_env())):
        at_start = GoalDirectedAtStart()
        learner.learn(100, callback=at_start)
        np.testing.assert_array_equal(at_start.goal_directed, [False])


def test_inference_is_the_goal_argmax_of_the_members_mean():
    model = small_model(EnsembleDFP)
    obs = random_observations(64)
    members = model.predict_member_futures(obs)
    assert members.shape == (64, 5, 3, 6, 3)
    np.testing.assert_allclose(model.predict_future(obs), members.mean(axis=1), rtol=1e-5, atol=1e-6)
    temporal = model.policy.temporal_coefficients.numpy()
    objective = np.einsum("bmatj,t,bj->ba", members.mean(axis=1)[:, None], temporal, obs["goal"])
    np.testing.assert_array_equal(model.predict(obs, deterministic=True)[0], objective.argmax(axis=1))


def test_members_differ_at_initialisation_and_share_the_input_modules():
    model = small_model(EnsembleDFP)
    network = model.policy.network
    assert network.streams.action.weight.shape[0] == 5
    weights = network.streams.action.weight.detach()
    assert all(not th.allclose(weights[0], weights[i]) for i in range(1, 5))
    obs, _ = corridor_env().reset(seed=0)
    members = model.predict_member_futures(obs)
    assert members.std(axis=0).mean() > 1e-3
    # One perception, measurement and goal module for all members: only the streams are replicated
    assert [name for name, _ in network.named_children()] == ["perception", "measurement_net", "goal_net", "streams"]
    for name in ("perception", "measurement_net", "goal_net"):
        assert not any(isinstance(module, EnsembleLinear) for module in getattr(network, name).modules())


def test_identical_members_report_no_ensemble_variance():
    model = small_model(EnsembleDFP, ensemble_size=3)
    model.learn(200)
    samples = model.replay_buffer.sample(32)
    _, statistics = model._prediction_loss(samples)
    assert statistics["ensemble_variance"] > 0
    # Identical members on one shared batch disagree by exactly nothing
    with th.no_grad():
        for parameter in model.policy.network.streams.parameters():
            parameter[:] = parameter[:1].clone()
    _, statistics = model._prediction_loss(samples)
    assert statistics["ensemble_variance"] == pytest.approx(0.0, abs=1e-12)


def test_members_converge_on_a_deterministic_target():
    # Only the step counter is predictable and deterministic here: -k at offset k for every action
    model = small_model(
        EnsembleDFP,
        env=corridor_env(goal=(0.0, 0.0, 1.0)),
        learning_rate=1e-3,
        train_freq=1,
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
