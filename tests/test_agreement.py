"""Whatever a model is given or loads (a buffer, a goal, a measure, a VecEnv wrapper...) agrees with it or is refused."""

import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.vec_env import DummyVecEnv, VecFrameStack, VecNormalize

from sb3_dfp import DFP, CumulativeReward, MeasurementWrapper, set_goal
from sb3_dfp import zoo as dfp_zoo

SMALL = dict(
    learning_starts=50,
    batch_size=16,
    policy_kwargs=dict(perception_arch=[16], measurement_arch=[16], goal_arch=[16], stream_arch=[32]),
)


def cart_pole_env(n_envs: int = 1, **wrapper_kwargs):
    return make_vec_env("CartPole-v1", n_envs=n_envs, seed=0, wrapper_class=MeasurementWrapper, wrapper_kwargs=wrapper_kwargs)


def test_a_loaded_replay_buffer_draws_the_models_targets(tmp_path):
    collector = DFP("MlpPolicy", cart_pole_env(), seed=0, **SMALL)
    collector.learn(300)
    collector.save_replay_buffer(tmp_path / "buffer")
    offsets = [2, 4, 8, 16, 32, 64]
    model = DFP(
        "MlpPolicy",
        cart_pole_env(),
        future_steps=offsets,
        min_horizon=3,
        replay_buffer_kwargs=dict(mask_after_termination=True),
        seed=0,
        **SMALL,
    )
    model.load_replay_buffer(tmp_path / "buffer")
    buffer = model.replay_buffer
    assert (buffer.future_steps, buffer.min_horizon, buffer.mask_after_termination) == (tuple(offsets), 3, True)
    # The first offset's targets are two steps' return (CartPole pays 1 per step), not one
    samples = buffer.sample(256)
    first = samples.targets[:, 0, 0][samples.target_mask[:, 0]]
    assert len(first) and th.all(first == 2.0)


def test_a_replay_buffer_of_another_env_is_refused(tmp_path):
    collector = DFP("MlpPolicy", "MiniGridDFP-Small-v0", seed=0, **SMALL)
    collector.learn(100)
    collector.save_replay_buffer(tmp_path / "buffer")
    model = DFP("MlpPolicy", cart_pole_env(), seed=0, **SMALL)
    with pytest.raises(ValueError, match="observation shapes"):
        model.load_replay_buffer(tmp_path / "buffer")


def test_one_measure_instance_keeps_one_state_per_env():
    env = cart_pole_env(n_envs=2, measure=CumulativeReward())
    assert isinstance(env, DummyVecEnv)
    env.reset()
    for _ in range(3):
        observations, _, _, _ = env.step(np.zeros(2, dtype=np.int64))
    np.testing.assert_array_equal(observations["measurements"], [[3.0], [3.0]])


def test_frame_stacking_the_dict_observation_is_refused():
    with pytest.raises(ValueError, match="VecFrameStack stacks every key"):
        DFP("MlpPolicy", VecFrameStack(cart_pole_env(), 4), **SMALL)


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


def test_given_optimizer_kwargs_add_to_the_papers_adam():
    model = DFP("MlpPolicy", cart_pole_env(), **{**SMALL, "policy_kwargs": dict(optimizer_kwargs=dict(weight_decay=1e-5))})
    defaults = model.policy.optimizer.defaults
    assert (defaults["betas"], defaults["eps"], defaults["weight_decay"]) == ((0.95, 0.999), 1e-4, 1e-5)


def learning_rate(model: DFP) -> float:
    return model.policy.optimizer.param_groups[0]["lr"]


class LearningRates(BaseCallback):
    """The optimizer's learning rate at every rollout's end (after the previous rollout's gradient steps)."""

    def __init__(self) -> None:
        super().__init__()
        self.rates: list[float] = []

    def _on_step(self) -> bool:
        return True

    def _on_rollout_end(self) -> None:
        self.rates.append(learning_rate(self.model))


def test_continued_training_keeps_the_decayed_learning_rate():
    model = DFP("MlpPolicy", cart_pole_env(), learning_rate=1e-4, seed=0, **SMALL)
    model.learn(600)
    assert learning_rate(model) == pytest.approx(2e-5)
    continued = LearningRates()
    model.learn(1000, reset_num_timesteps=False, callback=continued)
    assert continued.rates and all(rate == pytest.approx(2e-5) for rate in continued.rates)
    # A new training run starts from the undecayed rate again
    restarted = LearningRates()
    model.learn(600, callback=restarted)
    assert pytest.approx(1e-4) in restarted.rates and learning_rate(model) == pytest.approx(2e-5)


def test_the_decay_composes_with_a_schedule():
    model = DFP("MlpPolicy", cart_pole_env(), learning_rate=lambda progress_remaining: 1e-3, seed=0, **SMALL)
    model.learn(300)
    assert learning_rate(model) == pytest.approx(2e-4)


def test_other_future_steps_alone_take_the_thesis_coefficients():
    model = DFP("MlpPolicy", cart_pole_env(), future_steps=[1, 2, 4, 8], **SMALL)
    assert model.temporal_coefficients == (0.0, 0.5, 0.5, 1.0)


def test_set_goal_reaches_the_measurements_of_an_auto_wrapped_vec_env():
    with pytest.warns(UserWarning, match="cumulative reward"):
        model = DFP("MlpPolicy", DummyVecEnv([lambda: gym.make("CartPole-v1")] * 2), **SMALL)
    set_goal(model.get_env(), [-1.0], indices=[1])
    np.testing.assert_array_equal(model.get_env().reset()["goal"], [[1.0], [-1.0]])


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


def test_load_makes_the_env_from_its_id(tmp_path):
    DFP("MlpPolicy", "CartPole-v1", **SMALL).save(tmp_path / "model")
    model = DFP.load(tmp_path / "model.zip", env="CartPole-v1")
    assert model.get_env().observation_space["measurements"].shape == (1,)
    model.learn(100)


def test_registering_leaves_the_zoos_command_line_as_given(monkeypatch):
    arguments = ["enjoy", "--algo", "dfp", "--env", "MountainCar-v0"]
    monkeypatch.setattr(sys, "argv", list(arguments))
    monkeypatch.setattr(sys, "orig_argv", [sys.executable, "-m", "rl_zoo3.enjoy", *arguments[1:]])
    dfp_zoo.register()
    assert sys.argv == arguments


@pytest.mark.integration
def test_a_goal_chosen_at_test_time_through_the_zoo(tmp_path, monkeypatch):
    import subprocess

    from rl_zoo3.enjoy import enjoy

    # A model trained with sampled goals (the medium map's entry draws them per episode)
    command = [sys.executable, "-m", "rl_zoo3.train", "--algo", "dfp", "--env", "MiniGridDFP-Medium-v0", "-n", "1100"]
    subprocess.run([*command, "--seed", "0", "--num-threads", "1", "--eval-freq", "-1"], cwd=tmp_path, check=True)
    played, greedy = [], []
    predict = DFP.predict

    def spy(self, observation, state=None, episode_start=None, deterministic=False):
        played.append(np.array(observation["goal"]))
        greedy.append(deterministic)
        return predict(self, observation, state, episode_start, deterministic)

    monkeypatch.setattr(DFP, "predict", spy)
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(
        sys,
        "argv",
        ["enjoy", "--algo", "dfp", "--env", "MiniGridDFP-Medium-v0", "-f", "logs", "-n", "50", "--no-render",
         "--env-kwargs", "goal:[1.0,0.0]"],
    )  # fmt: skip
    enjoy()
    assert len(played) == 50 and all(greedy)
    np.testing.assert_array_equal(np.concatenate(played), np.tile([[1.0, 0.0]], (50, 1)))
    assert Path(tmp_path / "logs" / "dfp" / "MiniGridDFP-Medium-v0_1").is_dir()


# The red-team pass on the finished work: each case agrees with the model or is refused


@pytest.fixture
def saved_model(tmp_path):
    model = DFP("MlpPolicy", cart_pole_env(), seed=0, **SMALL)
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


@pytest.mark.parametrize(
    "override",
    [
        dict(measurement_input_scales=[1.0]),
        dict(measurement_scales=[10.0]),
        dict(future_steps=[2, 4, 8, 16, 32, 64]),
        dict(temporal_coefficients="uniform"),
    ],
)
def test_load_refuses_values_the_weights_were_not_trained_with(saved_model, override):
    with pytest.raises(ValueError, match=f"not trained with.*{next(iter(override))}"):
        DFP.load(saved_model, **override)


def test_load_accepts_the_saved_values_in_another_spelling(saved_model):
    model = DFP.load(saved_model, temporal_coefficients="thesis", measurement_scales=[1], future_steps=[1.0, 2, 4, 8, 16, 32])
    assert model.future_steps == (1, 2, 4, 8, 16, 32)


def test_load_refuses_an_env_of_other_measurements(saved_model):
    with pytest.raises(ValueError, match="build the env as it was trained"):
        DFP.load(saved_model, env=cart_pole_env(measure=lambda o, r, i: [r, r], n_measurements=2))


def test_an_ensemble_loading_a_dfp_file_names_the_class_to_load_it_with(saved_model):
    from sb3_dfp import EnsembleDFP

    with pytest.raises(ValueError, match="loads with that algorithm's load"):
        EnsembleDFP.load(saved_model, ensemble_size=5)


def test_a_loaded_exploration_schedule_sets_the_exploration_rate(saved_model):
    model = DFP.load(saved_model, exploration_initial_eps=0.0, exploration_final_eps=0.0)
    assert model.exploration_rate == 0.0


def test_a_replay_buffer_of_another_size_is_refused(tmp_path):
    collector = DFP("MlpPolicy", cart_pole_env(), seed=0, **{**SMALL, "buffer_size": 5000})
    collector.learn(100)
    collector.save_replay_buffer(tmp_path / "buffer")
    with pytest.raises(ValueError, match="rows per env"):
        DFP("MlpPolicy", cart_pole_env(), **{**SMALL, "buffer_size": 300}).load_replay_buffer(tmp_path / "buffer")


def test_predict_refuses_unknown_keys_and_non_finite_measurements():
    model = DFP("MlpPolicy", cart_pole_env(), **SMALL)
    observation = model.get_env().reset()
    with pytest.raises(ValueError, match=r"does not read, \['extra'\]"):
        model.predict({**observation, "extra": np.zeros((1, 1))})
    observation["measurements"][:] = np.nan
    with pytest.raises(ValueError, match="measurements must be finite"):
        model.predict(observation)
    with pytest.raises(ValueError, match="goal must be finite"):
        model.predict({**observation, "goal": np.array([["a"]])})


@pytest.mark.parametrize(
    "make_env, message",
    [
        (lambda: VecNormalize(make_vec_env("CartPole-v1")), "below the cumulative"),
        (lambda: DummyVecEnv([lambda: MeasurementWrapper(gym.make("CartPole-v1")),
                              lambda: MeasurementWrapper(gym.make("CartPole-v1"), lambda o, r, i: [r, r], 2)]),
         "different observation spaces"),
        (lambda: MeasurementWrapper(gym.make("CartPole-v1"), lambda o, r, i: [], n_measurements=0), "n_measurements must be"),
    ],
)  # fmt: skip
def test_envs_that_would_break_the_measurements_are_refused(make_env, message):
    with pytest.raises(ValueError, match=message):
        DFP("MlpPolicy", make_env(), **SMALL)


def test_actions_must_start_at_zero():
    class ShiftedActions(gym.ActionWrapper):
        def __init__(self, env):
            super().__init__(env)
            self.action_space = gym.spaces.Discrete(2, start=-1)

        def action(self, action):
            return action + 1

    with pytest.raises(ValueError, match=r"actions are 0..n-1"):
        DFP("MlpPolicy", MeasurementWrapper(ShiftedActions(gym.make("CartPole-v1"))), **SMALL)


def test_frame_stacking_below_the_cumulative_reward_is_allowed():
    with pytest.warns(UserWarning, match="cumulative reward"):
        model = DFP("MlpPolicy", VecFrameStack(make_vec_env("CartPole-v1"), 4), **SMALL)
    assert model.observation_space["observation"].shape == (16,)


@pytest.mark.parametrize("returned, shown", [(None, "returned None"), ({"x": 1.0}, "returned {'x': 1.0}")])
def test_a_measure_returning_no_numbers_is_named(returned, shown):
    env = MeasurementWrapper(gym.make("CartPole-v1"), lambda observation, reward, info: returned, n_measurements=1)
    with pytest.raises(ValueError, match=shown):
        env.reset(seed=0)


def test_set_goal_takes_an_index_and_checks_the_range():
    env = cart_pole_env(n_envs=2)
    set_goal(env, [0.5], indices=1)
    np.testing.assert_array_equal(env.reset()["goal"], [[1.0], [0.5]])
    with pytest.raises(ValueError, match=r"indices \[5\], outside the VecEnv's 0..1"):
        set_goal(env, [0.5], indices=[5])


def test_the_learning_rate_is_not_an_optimizer_kwarg():
    with pytest.raises(ValueError, match="give the algorithm's learning_rate"):
        DFP("MlpPolicy", cart_pole_env(), **{**SMALL, "policy_kwargs": dict(optimizer_kwargs=dict(lr=0.1))})


def test_the_picture_env_of_mountain_car_is_its_entrys():
    from sb3_dfp.envs import make_dfp_env

    env = make_dfp_env("MountainCar-v0")
    assert env.reset(seed=0)[0]["goal"].tolist() == [0.0, 0.0, 1.0, 4.0]
    assert isinstance(env.env, gym.wrappers.RepeatAction) and env.env.num_repeats == 4


def test_the_zoos_evaluation_env_takes_the_entrys_env_kwargs(tmp_path):
    import argparse

    from rl_zoo3.exp_manager import ExperimentManager

    dfp_zoo.register()
    manager = ExperimentManager(argparse.Namespace(), "dfp", "MiniGridDFP-Medium-v0", str(tmp_path), n_timesteps=300)
    manager._preprocess_hyperparams(manager.read_hyperparameters()[0])
    assert manager.eval_env_kwargs == manager.env_kwargs == {"goal_space": "pos-neg-sphere"}
