"""predict(), predict_future() and the exploration while collecting: epsilon-greedy and held random actions."""

import numpy as np
import pytest
from conftest import MODEL_LIST, corridor_env, random_observations, small_model
from stable_baselines3.common.env_util import make_vec_env

import sb3_dfp.common.policies
from sb3_dfp import DFP


@pytest.mark.parametrize("model_class", MODEL_LIST)
def test_epsilon_greedy_per_env(model_class):
    model = small_model(model_class, env=make_vec_env(corridor_env, n_envs=4))
    model.exploration_rate = 1.0
    obs = model.env.reset()
    actions = np.array([model.predict(obs)[0] for _ in range(50)])
    assert actions.shape == (50, 4)
    assert len(np.unique(actions)) == 3
    model.exploration_rate = 0.0
    greedy = np.array([model.predict(obs)[0] for _ in range(5)])
    assert (greedy == greedy[0]).all()
    policy_actions = model.predict(obs, deterministic=True)[0]
    np.testing.assert_array_equal(greedy[0], policy_actions)
    # Each env draws its own coin. At rate 0.5 an env leaves the policy's action with probability
    # 0.5 x 2 / 3 (a random action is the policy's one time in 3), as with one coin for the batch;
    # but the 4 envs leave it independently: all 4 keep it in (2 / 3)^4 = 20% of the calls, and the
    # calls where some keep it and others leave it are 79% (one coin: 50.6% and 39.5%)
    model.exploration_rate = 0.5
    np.random.seed(0)
    left = np.array([model.predict(obs)[0] != policy_actions for _ in range(600)])
    assert 0.28 < left.mean() < 0.39
    all_kept, mixed = np.mean(~left.any(axis=1)), np.mean(left.any(axis=1) & ~left.all(axis=1))
    assert 0.13 < all_kept < 0.27 and mixed > 0.7


@pytest.mark.parametrize("model_class", MODEL_LIST)
def test_predict_future_undoes_target_scaling(model_class):
    model = small_model(model_class, measurement_scales=[2.0, 4.0, 10.0])
    obs, _ = corridor_env().reset(seed=0)
    scaled = model.policy(model.policy.obs_to_tensor(obs)[0]).detach().numpy()[0]
    np.testing.assert_allclose(model.predict_future(obs), scaled * np.array([2.0, 4.0, 10.0]), rtol=1e-5)


@pytest.mark.parametrize("model_class", MODEL_LIST)
def test_predict_checks_the_observation_once(model_class, monkeypatch):
    checked = []
    check_observation = sb3_dfp.common.policies.check_observation

    def counted_check(*args, **kwargs):
        checked.append(args)
        return check_observation(*args, **kwargs)

    monkeypatch.setattr(sb3_dfp.common.policies, "check_observation", counted_check)
    model = small_model(model_class, env=make_vec_env(corridor_env, n_envs=4))
    obs = model.env.reset()
    model.exploration_rate = 0.5
    for _ in range(3):
        checked.clear()
        model.predict(obs)  # exploring
        assert len(checked) == 1
    for predict in (lambda: model.predict(obs, deterministic=True), lambda: model.predict_future(obs)):
        checked.clear()
        predict()
        assert len(checked) == 1


def test_collection_acts_as_predict_does():
    # learn()'s acting path skips predict()'s checks and copies: the same actions for the same observations
    # (EnsembleDFP's collection explores by uncertainty instead: tests/test_ensemble.py)
    model = small_model(DFP, env=make_vec_env(corridor_env, n_envs=4))
    model._last_obs = {key: np.asarray(value) for key, value in random_observations(4).items()}
    model.num_timesteps = model.learning_starts
    for exploration_rate in (0.0, 0.5):
        model.exploration_rate = exploration_rate
        np.random.seed(0)
        expected = model.predict(model._last_obs)[0]
        np.random.seed(0)
        actions, buffer_actions = model._sample_action(model.learning_starts, n_envs=4)
        np.testing.assert_array_equal(actions, expected)
        np.testing.assert_array_equal(buffer_actions, expected)


def test_temporally_extended_exploration_holds_random_actions():
    model = small_model(env=make_vec_env(corridor_env, n_envs=2), exploration_max_duration=8, seed=0)
    model._setup_learn(1000)
    model.num_timesteps = model.learning_starts
    held = model._held_random_actions
    # The policy's action is constant here: the steps that take another one are random
    model.exploration_rate = 0.0
    greedy = model._sample_action(model.learning_starts, n_envs=2)[0]
    model.exploration_rate = 0.3
    durations, random_steps = [], 0
    for _ in range(4000):
        held_before = held.steps.copy()
        actions = model._sample_action(model.learning_starts, n_envs=2)[0]
        started = (held_before == 0) & (held.steps > 0)
        # A hold of n steps leaves n - 1 to go; the envs holding one take its action
        durations.extend(held.steps[started] + 1)
        holding = (held_before > 0) | started
        np.testing.assert_array_equal(actions[holding], held.actions[holding])
        random_steps += int(np.sum(actions != greedy))
    counts = np.bincount(durations, minlength=9)
    assert max(durations) == 8
    # P(n) ~ 1 / n^2: twice as many holds of 2 steps as of 3 (9 / 4), of 2 as of 4 (16 / 4)
    assert 1.7 < counts[2] / counts[3] < 2.9
    assert 3.0 < counts[2] / counts[4] < 5.5
    # More steps are random than with one-step epsilon-greedy at the same rate (0.3 x 2 / 3 = 0.2):
    # holds of 1.78 steps on average start at 30% of the free steps, 43% of the steps held, 2 / 3 of them not greedy
    assert 0.25 < random_steps / 8000 < 0.33

    # An episode's end drops the held action
    held.steps[:] = 5
    model._store_transition(model.replay_buffer, greedy, model._last_obs, np.zeros(2), np.array([True, False]), [{}, {}])
    np.testing.assert_array_equal(held.steps, [0, 5])
