"""evaluate_goals: each goal's episodes, counted as SB3's evaluate_policy counts them, and the actual future changes."""

from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from conftest import SMALL_NET
from gymnasium import spaces
from hypothesis import given
from hypothesis import strategies as st
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv

from sb3_dfp import DFP, MeasurementWrapper, evaluate_goals
from sb3_dfp.common.evaluation import actual_future_changes

FUTURE_STEPS = [1, 2, 4]


class TwoCounters(gym.Env):
    """
    Action 0 adds one to the first counter (reward 1), action 1 to the second (reward 0.5). The
    counters start at random values; the episode is cut after ``length`` steps, and terminates
    when the second counter has grown twice. The observation is the step of the episode.
    """

    observation_space = spaces.Box(0.0, np.inf, shape=(1,), dtype=np.float32)
    action_space = spaces.Discrete(2)

    def __init__(self, length: int):
        self.length = length

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        self.step_count, self.second_grown = 0, 0
        self.counters = self.np_random.integers(0, 100, size=2).astype(np.float32)
        return np.array([0.0], dtype=np.float32), {"counters": self.counters.copy()}

    def step(self, action: int) -> tuple[np.ndarray, float, bool, bool, dict]:
        self.counters[action] += 1
        self.step_count += 1
        self.second_grown += int(action == 1)
        observation = np.array([self.step_count], dtype=np.float32)
        terminated = self.second_grown == 2
        truncated = self.step_count == self.length and not terminated
        return observation, 1.0 if action == 0 else 0.5, terminated, truncated, {"counters": self.counters.copy()}


def counters_env(length: int, monitor: bool = False) -> gym.Env:
    """The counters as DFP's measurements, with a goal drawn per episode (which a goal set replaces)."""
    env: gym.Env = TwoCounters(length)
    if monitor:
        env = Monitor(env)
    return MeasurementWrapper(env, lambda observation, reward, info: info["counters"], n_measurements=2, goal_space="pos")


def goal_following_model() -> DFP:
    """A DFP whose greedy action grows the measurement its goal weighs most."""
    model = DFP("MlpPolicy", counters_env(3), future_steps=FUTURE_STEPS, policy_kwargs=SMALL_NET)

    def predict(observation, state=None, episode_start=None, deterministic=False):
        return np.argmax(observation["goal"], axis=-1), state

    model.predict = predict  # type: ignore[method-assign]
    return model


def test_each_goal_grows_what_it_asks_for_from_the_episodes_start():
    env = DummyVecEnv([lambda: counters_env(6)])
    first, second = evaluate_goals(goal_following_model(), env, [[1.0, 0.0], [0.2, 0.9]], n_eval_episodes=3)
    np.testing.assert_array_equal(first.goal, [1.0, 0.0])
    np.testing.assert_array_equal(first.measurement_changes, [[6, 0]] * 3)  # every step of every episode
    np.testing.assert_array_equal(first.episode_returns, [6.0] * 3)
    np.testing.assert_array_equal(first.episode_lengths, [6] * 3)
    assert not first.terminated.any()  # cut by the time limit
    np.testing.assert_array_equal(second.measurement_changes, [[0, 2]] * 3)
    np.testing.assert_array_equal(second.episode_returns, [1.0] * 3)
    assert second.terminated.all() and second.episode_lengths.tolist() == [2] * 3


def test_the_change_is_the_last_measurement_minus_the_first():
    env = DummyVecEnv([lambda: counters_env(4)])
    (evaluation,) = evaluate_goals(goal_following_model(), env, [[1.0, 0.0]], n_eval_episodes=3)
    starts = [measurements[0] for measurements in evaluation.episode_measurements]
    assert len({tuple(start) for start in starts}) == 3  # the counters start elsewhere every episode
    for measurements, change, final in zip(
        evaluation.episode_measurements, evaluation.measurement_changes, evaluation.final_measurements, strict=True
    ):
        assert measurements.shape == (5, 2)  # the first observation, then one per step
        np.testing.assert_array_equal(change, measurements[-1] - measurements[0])
        np.testing.assert_array_equal(final, measurements[-1])
        np.testing.assert_array_equal(final, measurements[0] + [4, 0])


@pytest.mark.parametrize("monitor", [False, True])
def test_n_eval_episodes_divided_among_the_envs_whatever_their_lengths(monitor):
    # Env 0's episodes are short: counting the first to end would take more of them
    env = DummyVecEnv([lambda: counters_env(3, monitor), lambda: counters_env(5, monitor)])
    (evaluation,) = evaluate_goals(goal_following_model(), env, [[1.0, 0.0]], n_eval_episodes=5)
    # 2 episodes of env 0, then 3 of env 1, as evaluate_policy's episode_count_targets divides them
    assert evaluation.episode_lengths.tolist() == [3, 3, 5, 5, 5]
    assert evaluation.episode_returns.tolist() == [3.0, 3.0, 5.0, 5.0, 5.0]
    assert evaluation.measurement_changes.shape == (5, 2) and len(evaluation.episode_measurements) == 5


def test_a_seed_starts_every_goal_from_the_same_states():
    env = DummyVecEnv([lambda: counters_env(2), lambda: counters_env(2)])
    goals = [[1.0, 0.0], [0.0, 1.0]]
    seeded = evaluate_goals(goal_following_model(), env, goals, n_eval_episodes=4, seed=7)
    starts = [[measurements[0] for measurements in evaluation.episode_measurements] for evaluation in seeded]
    np.testing.assert_array_equal(starts[0], starts[1])
    unseeded = evaluate_goals(goal_following_model(), env, goals, n_eval_episodes=4)
    assert not np.array_equal(unseeded[0].episode_measurements[0][0], unseeded[1].episode_measurements[0][0])


def test_a_single_gymnasium_env_is_played_as_a_vec_env():
    (evaluation,) = evaluate_goals(goal_following_model(), counters_env(3, monitor=True), [[1.0, 0.0]], n_eval_episodes=2)
    np.testing.assert_array_equal(evaluation.measurement_changes, [[3, 0], [3, 0]])


def test_the_predictions_and_what_the_measurements_then_did():
    model = goal_following_model()
    env = DummyVecEnv([lambda: counters_env(5)])
    cut, terminated = evaluate_goals(model, env, [[1.0, 0.0], [0.0, 1.0]], n_eval_episodes=1, return_predictions=True)
    for evaluation in (cut, terminated):
        (episode,) = evaluation.predictions
        (measurements,) = evaluation.episode_measurements
        n_steps = len(episode.actions)
        assert episode.predicted_changes.shape == (n_steps, 2, len(FUTURE_STEPS), 2)
        # What the model predicted for the observation at each step (the observation is the step)
        for step in range(n_steps):
            observation = {"measurements": measurements[step], "goal": evaluation.goal, "observation": np.array([step])}
            np.testing.assert_allclose(episode.predicted_changes[step], model.predict_future(observation), rtol=1e-5)
        expected = actual_future_changes(measurements, FUTURE_STEPS, bool(evaluation.terminated[0]))
        np.testing.assert_array_equal(episode.actual_changes, expected)
    # The last step of the cut episode: its own change at offset 1, the later ones unknown
    assert cut.predictions[0].actions.tolist() == [0] * 5
    np.testing.assert_array_equal(cut.predictions[0].actual_changes[-1], [[1, 0], [np.nan, np.nan], [np.nan, np.nan]])
    # Past a termination the measurements stay: the last step's changes are its own, at every offset
    assert terminated.predictions[0].actions.tolist() == [1, 1]
    np.testing.assert_array_equal(terminated.predictions[0].actual_changes[-1], [[0, 1]] * len(FUTURE_STEPS))


@given(
    n_steps=st.integers(1, 25),
    future_steps=st.lists(st.integers(1, 40), min_size=1, max_size=6, unique=True).map(sorted),
    terminated=st.booleans(),
    seed=st.integers(0, 2**16),
)
def test_actual_changes_are_m_t_plus_k_minus_m_t_and_nan_past_a_cut(n_steps, future_steps, terminated, seed):
    measurements = np.random.default_rng(seed).normal(size=(n_steps + 1, 3))
    changes = actual_future_changes(measurements, future_steps, terminated)
    assert changes.shape == (n_steps, len(future_steps), 3)
    for t in range(n_steps):
        for index, k in enumerate(future_steps):
            if t + k <= n_steps:
                np.testing.assert_allclose(changes[t, index], measurements[t + k] - measurements[t])
            elif terminated:
                np.testing.assert_allclose(changes[t, index], measurements[-1] - measurements[t])
            else:
                assert np.isnan(changes[t, index]).all()


def test_the_models_training_env_is_refused():
    model = goal_following_model()
    with pytest.raises(ValueError, match=r"own training env.*separate env"):
        evaluate_goals(model, model.get_env(), [[1.0, 0.0]])
    training_env = counters_env(3)
    trained_on_a_gym_env = DFP("MlpPolicy", training_env, policy_kwargs=SMALL_NET)
    with pytest.raises(ValueError, match="own training env"):
        evaluate_goals(trained_on_a_gym_env, training_env, [[1.0, 0.0]])
    # The same envs under another wrapper, or in another DummyVecEnv
    for same_envs in (Monitor(training_env), DummyVecEnv([lambda: training_env])):
        with pytest.raises(ValueError, match="own training env"):
            evaluate_goals(trained_on_a_gym_env, same_envs, [[1.0, 0.0]])
    trained_on_a_vec_env = DFP("MlpPolicy", DummyVecEnv([lambda: counters_env(3)]), policy_kwargs=SMALL_NET)
    sub_envs = trained_on_a_vec_env.get_env().unwrapped.envs
    with pytest.raises(ValueError, match="own training env"):
        evaluate_goals(trained_on_a_vec_env, DummyVecEnv([lambda: sub_envs[0]]), [[1.0, 0.0]])


@pytest.mark.parametrize(
    ("goals", "arguments", "message"),
    [
        ([], {}, "no goals"),
        ([[1.0, 0.0], [1.0]], {}, "The goal must hold 2 finite numbers"),
        ([[1.0, np.nan]], {}, "The goal must hold 2 finite numbers"),
        ([[1.0, 0.0]], {"n_eval_episodes": 0}, "n_eval_episodes must be an integer >= 1"),
    ],
)
def test_bad_goals_and_episode_counts_are_refused(goals, arguments, message):
    with pytest.raises(ValueError, match=message):
        evaluate_goals(goal_following_model(), DummyVecEnv([lambda: counters_env(3)]), goals, **arguments)


def test_an_env_without_dfps_keys_and_predictions_without_dfp_are_refused():
    with pytest.raises(ValueError, match="Dict observation with a 'measurements' entry"):
        evaluate_goals(goal_following_model(), TwoCounters(3), [[1.0, 0.0]])

    class GoalArgmax:
        def predict(self, observation, state=None, episode_start=None, deterministic=False):
            return np.argmax(observation["goal"], axis=-1), state

    env = DummyVecEnv([lambda: counters_env(3)])
    (evaluation,) = evaluate_goals(GoalArgmax(), env, [[0.0, 1.0]], n_eval_episodes=1)  # any predictor plays
    assert evaluation.predictions is None and evaluation.measurement_changes.tolist() == [[0, 2]]
    with pytest.raises(ValueError, match=r"return_predictions needs .* a DFP or an EnsembleDFP, got GoalArgmax"):
        evaluate_goals(GoalArgmax(), env, [[0.0, 1.0]], return_predictions=True)
