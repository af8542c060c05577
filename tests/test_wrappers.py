"""
The measurements and goals DFP reads: MeasurementWrapper, its measures (one state per env, by
import path), its given goals and goal spaces, set_goal, make_dfp_env.
"""

from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import yaml
from conftest import SMALL_NET, cart_pole_env, corridor_env, small_model
from gymnasium import spaces
from rl_zoo3.utils import get_wrapper_class
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.vec_env import DummyVecEnv

from sb3_dfp import DFP, CumulativeReward, Measure, MeasurementWrapper, VecCumulativeReward, set_goal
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


@pytest.mark.parametrize(
    "make",
    [
        lambda: MeasurementWrapper(gym.make("CartPole-v1"), goal=[0.5], goal_space="pos-neg"),
        lambda: gym.make("MiniGridDFP-Large-v0", goal=(0.5, 0.0), goal_space="pos-neg"),
    ],
)
def test_a_given_goal_fixes_the_goal_beside_a_goal_space(make):
    env = make()
    for seed in range(3):
        goal = env.reset(seed=seed)[0]["goal"]
        assert goal[0] == 0.5 and np.all(goal[1:] == 0.0)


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


def test_a_plain_vec_env_of_discrete_observations_keeps_its_last_observation():
    # FrozenLake's observation is a plain int, the terminal one in the step's info too
    venv = VecCumulativeReward(make_vec_env("FrozenLake-v1", n_envs=2, seed=0))
    venv.reset()
    actions = np.random.default_rng(0).integers(4, size=(200, 2))
    returns, ends = np.zeros(2), 0
    for step_actions in actions:
        _, rewards, dones, infos = venv.step(step_actions)
        returns += rewards
        for env_index in np.flatnonzero(dones):
            last = infos[env_index]["terminal_observation"]
            # the last cell (the goal, 15, where it paid), and the episode's return as the measurement
            assert 0 <= int(last["observation"]) < 16 and (rewards[env_index] == 0 or int(last["observation"]) == 15)
            np.testing.assert_array_equal(last["measurements"], [returns[env_index]])
            returns[env_index], ends = 0.0, ends + 1
    assert ends > 4
    # and DFP trains on such a VecEnv through its episode ends
    with pytest.warns(UserWarning, match="cumulative reward"):
        model = DFP("MlpPolicy", make_vec_env("FrozenLake-v1", n_envs=2, seed=0), learning_starts=0, policy_kwargs=SMALL_NET)
    model.learn(300)
    assert (model.replay_buffer.dones[: model.replay_buffer.pos] > 0).any()


def test_one_measure_instance_keeps_one_state_per_env():
    env = cart_pole_env(n_envs=2, measure=CumulativeReward())
    assert isinstance(env, DummyVecEnv)
    env.reset()
    for _ in range(3):
        observations, _, _, _ = env.step(np.zeros(2, dtype=np.int64))
    np.testing.assert_array_equal(observations["measurements"], [[3.0], [3.0]])


def test_a_measure_by_import_path():
    env = MeasurementWrapper(gym.make("CartPole-v1"), measure="sb3_dfp.common.wrappers:CumulativeReward")
    assert isinstance(env.measure, CumulativeReward)
    env = MeasurementWrapper(
        gym.make("MountainCar-v0"), measure="sb3_dfp.envs.mountain_car.MountainCarMeasure", n_measurements=3
    )
    assert env.reset(seed=0)[0]["measurements"].shape == (3,)
    with pytest.raises(ValueError, match="no importable measure"):
        MeasurementWrapper(gym.make("CartPole-v1"), measure="no_such_package.measure")
    with pytest.raises(TypeError, match="measure must be a function"):
        MeasurementWrapper(gym.make("CartPole-v1"), measure=3)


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
    pendulum = make_dfp_env("Pendulum-v1", max_episode_steps=20)
    assert type(pendulum) is MeasurementWrapper and pendulum.observation_space["measurements"].shape == (1,)
    obs, _ = pendulum.reset(seed=0)
    obs, reward, *_ = pendulum.step(np.zeros(1, dtype=np.float32))
    np.testing.assert_allclose(obs["measurements"], [reward], rtol=1e-6)
    # An env that already speaks DFP is kept as it is, with its own arguments
    minigrid = make_dfp_env("MiniGridDFP-Medium-v0", goal=(1.0, -1.0))
    assert type(minigrid) is type(gym.make("MiniGridDFP-Medium-v0"))
    np.testing.assert_array_equal(minigrid.reset(seed=0)[0]["goal"], [1.0, -1.0])


REPOSITORY = Path(__file__).parent.parent


def wrapper_chain(env):
    """Each wrapper of the env, outermost first, with what makes it differ from another of its class."""
    chain = []
    while isinstance(env, gym.Wrapper):
        goal = getattr(env, "goal", None)
        chain.append((type(env), getattr(env, "num_repeats", None), None if goal is None else list(goal)))
        env = env.env
    return chain


@pytest.mark.parametrize("env_id", ["CartPole-v1", "Acrobot-v1", "MountainCar-v0", "LunarLander-v3"])
def test_make_dfp_env_wraps_a_standard_env_as_its_shipped_entry_does(env_id):
    # A model the zoo trained, loaded beside make_dfp_env's env, must see the env it trained on
    # (an action repeat changes no space, so a missing one would go unnoticed)
    entry = yaml.safe_load((REPOSITORY / "hyperparams" / "dfp.yml").read_text())[env_id]
    zoo_env = get_wrapper_class(entry)(gym.make(env_id))
    assert wrapper_chain(make_dfp_env(env_id)) == wrapper_chain(zoo_env)


def test_the_picture_env_of_mountain_car_is_its_entrys():
    env = make_dfp_env("MountainCar-v0")
    assert env.reset(seed=0)[0]["goal"].tolist() == [0.0, 0.0, 1.0, 4.0]
    assert isinstance(env.env, gym.wrappers.RepeatAction) and env.env.num_repeats == 4


def test_set_goal_reaches_the_measurements_of_an_auto_wrapped_vec_env():
    with pytest.warns(UserWarning, match="cumulative reward"):
        model = small_model(env=DummyVecEnv([lambda: gym.make("CartPole-v1")] * 2))
    set_goal(model.get_env(), [-1.0], indices=[1])
    np.testing.assert_array_equal(model.get_env().reset()["goal"], [[1.0], [-1.0]])


@pytest.mark.parametrize(
    "indices", [None, 1, np.int64(1), [0, 2], (2,), range(1, 3), np.array([0, 1]), np.flatnonzero([0, 0, 0]), np.array(2)]
)
def test_set_goal_takes_every_index_form_of_sb3s_vec_env_methods(indices):
    env = make_vec_env(corridor_env, n_envs=3)
    set_goal(env, [0.0, 1.0, 0.0], indices=indices)
    changed = range(3) if indices is None else np.asarray(indices).reshape(-1).tolist()
    expected = [[0.0, 1.0, 0.0] if env_index in changed else [1.0, 0.0, 0.0] for env_index in range(3)]
    assert [goal.tolist() for goal in env.get_attr("goal")] == expected
    # and the observations show it
    np.testing.assert_array_equal(env.reset()["goal"], expected)
    with pytest.raises(ValueError, match="indices must be env indices"):
        set_goal(env, [0.0, 1.0, 0.0], indices=np.array([True, False, True]))
    with pytest.raises(ValueError, match=r"indices \[5\], outside the VecEnv's 0..2"):
        set_goal(env, [0.0, 1.0, 0.0], indices=[5])


class _Level(gym.Env):
    """A measurement of a high level, or one that falls below 0 in an unsigned Box."""

    action_space = spaces.Discrete(2)

    def __init__(self, level: float, dtype: type) -> None:
        self.level, self.dtype = level, dtype
        low = 0 if dtype is np.uint8 else -np.inf
        measurements = spaces.Box(low, 255 if dtype is np.uint8 else np.inf, shape=(1,), dtype=dtype)
        self.observation_space = spaces.Dict({"measurements": measurements, "goal": spaces.Box(-1, 1, shape=(1,))})
        self.steps = 0

    def _observation(self) -> dict:
        value = self.level + (0.1 * self.steps if self.dtype is not np.uint8 else -self.steps)
        return {"measurements": np.array([value], dtype=self.dtype), "goal": np.ones(1, dtype=np.float32)}

    def reset(self, *, seed=None, options=None):
        self.steps = 0
        return self._observation(), {}

    def step(self, action):
        self.steps += 1
        return self._observation(), 0.0, False, self.steps >= 40, {}


class _HighLevel(Measure):
    """1e7, then +0.1 a step."""

    n_measurements = 1

    def reset(self) -> None:
        self.level = 1e7 - 0.1

    def __call__(self, observation, reward, info) -> np.ndarray:
        self.level += 0.1
        return np.array([self.level])


@pytest.mark.parametrize(
    "make_env, expected_last",
    [
        # A float64 level keeps its digits in the buffer: 32 steps of +0.1 at 1e7
        (lambda: _Level(1e7, np.float64), 3.2),
        # An unsigned measurement falls without wrapping around: 32 steps of -1 from 200
        (lambda: _Level(200, np.uint8), -32.0),
        # MeasurementWrapper's measurements are float64: 32 steps of +0.1 from 1e7
        (lambda: MeasurementWrapper(gym.make("MountainCar-v0"), _HighLevel()), 3.2),
    ],
)
def test_targets_keep_the_measurements_precision(make_env, expected_last):
    model = DFP("MlpPolicy", make_env(), learning_starts=100, exploration_initial_eps=0.0)
    model.learn(100)
    buffer = model.replay_buffer
    rows = np.arange(5)
    samples = buffer._get_samples(rows, np.zeros(5, dtype=int), *buffer._find_episode_end(rows, np.zeros(5, dtype=int)))
    np.testing.assert_allclose(samples.targets[:, -1, 0].numpy(), expected_last, rtol=1e-6)
    np.testing.assert_allclose(samples.targets[:, 0, 0].numpy(), expected_last / 32, rtol=1e-6)


def test_set_goal_on_an_env_whose_goal_is_its_own_names_the_fix():
    class OwnGoal(gym.Env):
        observation_space = spaces.Dict({"measurements": spaces.Box(-1, 1, (1,)), "goal": spaces.Box(-1, 1, (1,))})
        action_space = spaces.Discrete(2)

    from sb3_dfp import set_goal

    for env in (OwnGoal(), make_vec_env(OwnGoal, n_envs=2)):
        with pytest.raises(ValueError, match="This env has no set_goal: its goal is its own"):
            set_goal(env, [0.5])


def test_the_env_under_a_call_counter_counts_every_call_and_still_pickles_and_copies():
    import copy
    import pickle

    from sb3_dfp import EnvCallCounter

    env = gym.make("CartPole-v1")
    counter = EnvCallCounter(env)
    counter.reset(seed=0)
    env.unwrapped.step(0)  # past the counter: the env itself counts it
    *_, info = counter.step(0)
    assert info["env_calls"] == (2, 1, 0) and type(env.unwrapped).__name__ == "CartPoleEnv"
    for copied in (pickle.loads(pickle.dumps(env.unwrapped)), copy.deepcopy(env.unwrapped)):
        assert isinstance(copied, type(gym.make("CartPole-v1").unwrapped)) and copied.sb3_dfp_base_calls == 3
        copied.step(1)
        assert copied.sb3_dfp_base_calls == 4 and env.unwrapped.sb3_dfp_base_calls == 3
