"""CartPole-v1's measurements (the zoo entry)."""

import itertools

import gymnasium as gym
import numpy as np

from sb3_dfp.envs import CartPoleMeasure, CartPoleMeasurements, make_dfp_env


def test_cartpole_edge_distance_falls_as_the_cart_nears_an_end_of_the_track():
    measure = CartPoleMeasure()
    np.testing.assert_allclose(measure(np.array([0.0, 0.0, 0.0, 0.0]), 0.0, {}), [2.4, 0.0])
    np.testing.assert_allclose(measure(np.array([-1.9, 0.3, 0.1, 0.0]), 1.0, {}), [0.5, 1.0], rtol=1e-6)
    env = gym.make("CartPole-v1")
    observation, _ = env.reset(seed=0)
    measure.reset()
    distances = []
    for _ in range(8):  # pushed right every step (before the pole falls): the cart heads for the right end
        observation, reward, *_ = env.step(1)
        distances.append(measure(observation, reward, {})[0])
    assert all(later < earlier for earlier, later in itertools.pairwise(distances[1:]))
    assert measure(observation, 1.0, {})[1] == 9.0  # the return so far: 8 steps, then one more


def test_cartpole_measurements_fix_the_goal_and_keep_the_observation():
    env = CartPoleMeasurements(gym.make("CartPole-v1"))
    observation, _ = env.reset(seed=0)
    assert observation["goal"].tolist() == [1.0, 1.0] and observation["observation"].shape == (4,)
    assert make_dfp_env("CartPole-v1").observation_space["measurements"].shape == (2,)
