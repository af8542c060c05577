import re

import gymnasium as gym
import numpy as np
import pytest
from minigrid.core.world_object import Goal, Lava, Wall
from stable_baselines3.common.env_checker import check_env

import sb3_dfp  # noqa: F401 (registers the maps)
from sb3_dfp.envs.two_goal_maps import MAPS

LEFT, RIGHT, FORWARD = 0, 1, 2
MAP_IDS = {"small": "MiniGridDFP-Small-v0", "medium": "MiniGridDFP-Medium-v0", "large": "MiniGridDFP-Large-v0"}


def drawing(map_class) -> list[str]:
    """The ASCII map of the class docstring."""
    return [line.strip() for line in map_class.__doc__.splitlines() if re.fullmatch(r"\s*#[^a-z]*#\s*", line)]


def cell_symbol(cell) -> str:
    if isinstance(cell, Wall):
        return "#"
    if isinstance(cell, Lava):
        return "V"
    if isinstance(cell, Goal):
        return cell.color[0].upper()
    return " "


@pytest.mark.parametrize("map_name", sorted(MAPS))
def test_layout_is_the_docstring_drawing(map_name):
    env = gym.make(MAP_IDS[map_name])
    env.reset(seed=0)
    grid = env.unwrapped.grid
    rows = ["".join(cell_symbol(grid.get(x, y)) for x in range(grid.width)) for y in range(grid.height)]
    expected = [re.sub("[S>]", " ", row) for row in drawing(MAPS[map_name])]
    assert rows == expected
    # The start area is where the drawing marks it
    left, top, width, height = env.unwrapped.start_area
    marked = {(x, y) for y, row in enumerate(drawing(MAPS[map_name])) for x, char in enumerate(row) if char in "S>"}
    assert marked == {(x, y) for x in range(left, left + width) for y in range(top, top + height)}


@pytest.mark.parametrize("map_name", sorted(MAPS))
def test_dict_observation_and_env_checker(map_name):
    env = gym.make(MAP_IDS[map_name])
    check_env(env)
    obs, _info = env.reset(seed=0)
    assert set(obs) == {"observation", "measurements", "goal"}
    view = obs["observation"].reshape(7, 7, -1)
    # One-hot: exactly one object, one colour and one state per cell
    assert np.all(view.sum(axis=2) == 3)
    assert env.action_space.n == 3
    np.testing.assert_array_equal(obs["measurements"], [0, 0])


def test_small_map_optimal_path_counts_twenty_goals():
    env = gym.make(MAP_IDS["small"])
    obs, _ = env.reset(seed=0)
    path = [FORWARD, FORWARD, RIGHT, FORWARD, FORWARD]
    for step in range(100):
        obs, _reward, terminated, truncated, _info = env.step(path[step % 5])
        assert not terminated
        if step % 5 == 4:
            # Back at the fixed start, facing right, with the counter one higher for good
            assert tuple(env.unwrapped.agent_pos) == (1, 1) and env.unwrapped.agent_dir == 0
            assert obs["measurements"][0] == step // 5 + 1
    assert truncated
    np.testing.assert_array_equal(obs["measurements"], [20, 0])


def test_reward_is_the_goal_weighted_number_of_goals():
    env = gym.make(MAP_IDS["medium"], goal=(0.5, -1.0))
    env.reset(seed=0)
    base = env.unwrapped
    base.agent_pos, base.agent_dir = (1, 6), 1  # next to the blue goal, facing it
    assert env.step(FORWARD)[1] == -1.0
    base.agent_pos, base.agent_dir = (6, 1), 0  # next to the green goal, facing it
    assert env.step(FORWARD)[1] == 0.5
    assert env.step(LEFT)[1] == 0.0


def test_goal_respawns_in_the_start_area_and_counts_blue():
    env = gym.make(MAP_IDS["medium"])
    env.reset(seed=0)
    base = env.unwrapped
    # Put the agent next to the blue goal, facing it
    base.agent_pos, base.agent_dir = (1, 6), 1
    obs, _, terminated, _, info = env.step(FORWARD)
    assert not terminated
    np.testing.assert_array_equal(info["goals_reached"], [0, 1])
    np.testing.assert_array_equal(obs["measurements"], [0, 1])
    assert 3 <= base.agent_pos[0] <= 5 and 3 <= base.agent_pos[1] <= 5


def test_lava_ends_the_episode():
    env = gym.make(MAP_IDS["large"])
    env.reset(seed=0)
    base = env.unwrapped
    base.agent_pos, base.agent_dir = (6, 3), 3  # in the corridor, facing the lava above
    _, _, terminated, _, _ = env.step(FORWARD)
    assert terminated


def test_seeds_give_the_same_starts():
    def starts(seed):
        env = gym.make(MAP_IDS["medium"])
        positions = []
        for i in range(10):
            env.reset(seed=seed + i)
            positions.append(tuple(env.unwrapped.agent_pos))
        return positions, env.unwrapped.agent_dir

    assert starts(0) == starts(0)
    assert len(set(starts(0)[0])) > 1


def test_goal_options():
    env = gym.make(MAP_IDS["medium"], goal=(1.0, -1.0))
    np.testing.assert_array_equal(env.reset(seed=0)[0]["goal"], [1.0, -1.0])
    sampled = gym.make(MAP_IDS["medium"], goal_space="pos-neg")
    goals = {tuple(sampled.reset(seed=i)[0]["goal"]) for i in range(3)}
    assert len(goals) == 3
    sampled.get_wrapper_attr("set_goal")([0.0, 1.0])
    np.testing.assert_array_equal(sampled.step(LEFT)[0]["goal"], [0.0, 1.0])


def random_walk_discoveries(map_name: str, n_episodes: int = 100) -> np.ndarray:
    """Fraction of random-walk episodes that reach each goal at least once."""
    env = gym.make(MAP_IDS[map_name])
    rng = np.random.default_rng(0)
    found = np.zeros(2)
    for episode in range(n_episodes):
        env.reset(seed=episode)
        terminated = truncated = False
        while not (terminated or truncated):
            _, _, terminated, truncated, info = env.step(int(rng.integers(3)))
        found += info["goals_reached"] > 0
    return found / n_episodes


def test_a_random_walk_finds_both_medium_goals_but_not_the_large_blue_one():
    # Measured over 200 episodes: medium 43% / 55%, large 66% / 0%
    assert (random_walk_discoveries("medium") > 0.2).all()
    green, blue = random_walk_discoveries("large")
    assert green > 0.3 and blue < 0.02
