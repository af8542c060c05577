"""Acrobot-v1's measurements (the guide's worked example and the zoo entry)."""

import gymnasium as gym
import numpy as np

from sb3_dfp.envs import AcrobotMeasure, AcrobotMeasurements, make_dfp_env


def test_acrobot_energy_moves_only_with_the_torque():
    env, measure = gym.make("Acrobot-v1"), AcrobotMeasure()
    # Hanging at rest: the lowest tip and the lowest energy, -9.8 * (1.5 + 0.5) J
    np.testing.assert_allclose(measure(np.array([1.0, 0.0, 1.0, 0.0, 0.0, 0.0]), -1.0, {}), [-2.0, -19.6, -1.0])
    observation, _ = env.reset(seed=0)
    energies = []
    for step in range(30):
        observation, reward, *_ = env.step(0 if step < 10 else 1)  # a torque, then none
        energies.append(measure(observation, reward, {})[1])
    assert energies[9] - energies[0] > 0.1  # the torque changes it
    np.testing.assert_allclose(energies[10:], energies[10], atol=0.01)  # without one it is kept
    assert measure(observation, -1.0, {})[2] == -32.0  # the return so far: -1, 30 steps, -1


def test_acrobot_measurements_fix_the_top_goal_unless_goals_are_drawn():
    fixed = AcrobotMeasurements(gym.make("Acrobot-v1"))
    observation, _ = fixed.reset(seed=0)
    assert observation["goal"].tolist() == [0.0, 1.0, 1.0] and observation["measurements"][2] == 0.0
    assert observation["observation"].shape == (6,)  # the env's own observation is the perception input
    drawn = AcrobotMeasurements(gym.make("Acrobot-v1"), goal_space="pos-neg")
    goals = [drawn.reset(seed=seed)[0]["goal"] for seed in range(3)]
    assert all(np.all(np.abs(goal) <= 1.0) for goal in goals) and not np.allclose(goals[0], goals[1])
    assert AcrobotMeasurements(gym.make("Acrobot-v1"), goal=[1.0, 0.0, 0.0], goal_space="pos").reset()[0]["goal"].tolist() == [
        1,
        0,
        0,
    ]


def test_make_dfp_env_gives_acrobot_the_entrys_measurements():
    env = make_dfp_env("Acrobot-v1")
    assert isinstance(env, AcrobotMeasurements) and env.observation_space["measurements"].shape == (3,)
