"""The measurements and goals DFP reads: MeasurementWrapper, its goal spaces, set_goal, make_dfp_env."""

import gymnasium as gym
import numpy as np
import pytest
from conftest import SMALL_NET, corridor_env
from gymnasium import spaces
from stable_baselines3.common.env_util import make_vec_env

from sb3_dfp import DFP, MeasurementWrapper
from sb3_dfp.envs import MountainCarEnergyMeasurements, make_dfp_env
from sb3_dfp.envs.corridor import TwoGoalCorridor, corridor_measurements


def test_set_goal_through_vec_env():
    env = make_vec_env(corridor_env, n_envs=2)
    env.reset()
    env.env_method("set_goal", [0.0, 1.0, 0.0])
    obs, *_ = env.step(np.array([1, 1]))
    np.testing.assert_array_equal(obs["goal"], [[0.0, 1.0, 0.0]] * 2)
    with pytest.raises(ValueError, match="one weight per measurement"):
        env.env_method("set_goal", [1.0, 0.0], indices=0)


def test_goal_drawn_per_episode():
    env = corridor_env(goal_space="pos-neg", max_steps=3)
    env.reset(seed=0)
    goals = []
    for _ in range(4):
        obs, _ = env.reset()
        goals.append(obs["goal"])
        for _ in range(3):
            step_obs, *_ = env.step(1)
            np.testing.assert_array_equal(step_obs["goal"], obs["goal"])  # fixed within an episode
    goals = np.array(goals)
    assert len(np.unique(goals[:, 0])) == 4
    assert goals.min() >= -1 and goals.max() <= 1 and goals.min() < 0
    positive = corridor_env(goal_space="pos")
    assert positive.reset(seed=1)[0]["goal"].min() >= 0


def goal_directions(goal_space: str, n_goals: int = 4000) -> np.ndarray:
    """The angles (degrees) of the first two weights of goals drawn from ``goal_space``."""
    env = corridor_env(goal_space=goal_space, max_steps=3)
    env.reset(seed=0)
    goals = np.array([env.reset()[0]["goal"] for _ in range(n_goals)])
    if goal_space.endswith("-sphere"):
        np.testing.assert_allclose(np.linalg.norm(goals, axis=1), 1.0, rtol=1e-5)
    return np.degrees(np.arctan2(goals[:, 1], goals[:, 0]))


def test_sphere_goal_spaces_draw_directions_uniformly():
    # Per weight uniform, goals near the diagonal ([1, 1]) outnumber those near an axis ([1, 0]);
    # the sphere's directions do not favour either
    def near(angles, centre):
        return np.mean(np.abs(angles - centre) < 10)

    box, sphere = goal_directions("pos-neg"), goal_directions("pos-neg-sphere")
    assert near(box, 45) > 1.4 * near(box, 0)
    assert 0.8 < near(sphere, 45) / near(sphere, 0) < 1.25
    positive = goal_directions("pos-sphere")
    assert positive.min() >= 0 and positive.max() <= 90


def test_a_plain_vec_env_measures_each_envs_return():
    with pytest.warns(UserWarning, match="cumulative reward"):
        model = DFP("MlpPolicy", make_vec_env("CartPole-v1", n_envs=2), learning_starts=50, policy_kwargs=SMALL_NET)
    model.learn(300)
    buffer = model.replay_buffer
    rows = buffer.pos
    measurements = buffer.observations["measurements"][:rows, :, 0]
    next_measurements = buffer.next_observations["measurements"][:rows, :, 0]
    # CartPole pays 1 a step: the measurement counts the episode's steps, the next one is one more,
    # also at an episode's end (the terminal observation), and it restarts at 0
    np.testing.assert_array_equal(next_measurements, measurements + 1)
    ends = buffer.dones[:rows] > 0
    assert ends.any()
    starts = np.roll(ends, 1, axis=0)[1:]
    assert (measurements[1:][starts] == 0).all()
    np.testing.assert_array_equal(model.env.reset()["goal"], [[1.0], [1.0]])


class DictObservationCorridor(gym.Wrapper):
    def __init__(self, env: gym.Env, key: str = "position"):
        super().__init__(env)
        self.key = key
        self.observation_space = spaces.Dict({key: env.observation_space, "time": spaces.Box(0, 100, (1,))})

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        return {self.key: obs, "time": np.zeros(1, dtype=np.float32)}, info

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        return {self.key: obs, "time": np.ones(1, dtype=np.float32)}, reward, terminated, truncated, info


def test_a_dict_env_keeps_its_keys_beside_the_measurements():
    env = MeasurementWrapper(DictObservationCorridor(TwoGoalCorridor()), lambda o, r, i: [0.0, 0.0], n_measurements=2)
    assert set(env.observation_space.spaces) == {"measurements", "goal", "position", "time"}
    obs, _ = env.reset(seed=0)
    assert set(obs) == {"measurements", "goal", "position", "time"}
    DFP("MultiInputPolicy", env, learning_starts=20, policy_kwargs=SMALL_NET).learn(60)
    with pytest.raises(ValueError, match="DFP owns these keys"):
        MeasurementWrapper(DictObservationCorridor(TwoGoalCorridor(), key="goal"), corridor_measurements, n_measurements=3)


def test_make_dfp_env_gives_an_env_its_measurements():
    # The project's measurements for MountainCar (position, velocity, energy, return)
    mountain_car = make_dfp_env("MountainCar-v0")
    assert isinstance(mountain_car, MountainCarEnergyMeasurements)
    assert mountain_car.observation_space["measurements"].shape == (4,)
    # Another env: its cumulative reward
    cart_pole = make_dfp_env("CartPole-v1", max_episode_steps=20)
    assert type(cart_pole) is MeasurementWrapper and cart_pole.observation_space["measurements"].shape == (1,)
    obs, _ = cart_pole.reset(seed=0)
    obs, *_ = cart_pole.step(0)
    np.testing.assert_array_equal(obs["measurements"], [1.0])
    # An env that already speaks DFP is kept as it is, with its own arguments
    minigrid = make_dfp_env("MiniGridDFP-Medium-v0", goal=(1.0, -1.0))
    assert type(minigrid) is type(gym.make("MiniGridDFP-Medium-v0"))
    np.testing.assert_array_equal(minigrid.reset(seed=0)[0]["goal"], [1.0, -1.0])
