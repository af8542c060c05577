"""Both algorithms learn on the envs: the training loop, its logs, its seeds, its learning-rate decay, its loss."""

import gymnasium as gym
import numpy as np
import pandas as pd
import pytest
import torch as th
from conftest import MODEL_LIST, SMALL_NET, cart_pole_env, corridor_env, small_model
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.logger import configure
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

from sb3_dfp import DFP, MeasurementWrapper
from sb3_dfp.common.utils import masked_mse_loss, objective_statistics
from sb3_dfp.envs.corridor import TwoGoalCorridor, corridor_measurements


@pytest.mark.parametrize("model_class", MODEL_LIST)
def test_step_learning_rate_is_logged_and_decays(model_class, tmp_path):
    model = small_model(model_class, learning_rate=1e-3, train_freq=1)
    model.set_logger(configure(str(tmp_path), ["csv"]))
    model.learn(400, log_interval=1)
    log = pd.read_csv(tmp_path / "progress.csv")
    assert {"train/loss", "rollout/exploration_rate", "train/learning_rate"} <= set(log.columns)
    learning_rates = log["train/learning_rate"].dropna()
    # The thesis' step: x0.2 once half of the training is done
    assert learning_rates.iloc[0] == pytest.approx(1e-3)
    assert learning_rates.iloc[-1] == pytest.approx(2e-4)
    assert learning_rates.is_monotonic_decreasing
    assert log["rollout/exploration_rate"].dropna().is_monotonic_decreasing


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
    model = small_model(env=cart_pole_env(), learning_rate=1e-4, seed=0)
    model.learn(600)
    assert learning_rate(model) == pytest.approx(2e-5)
    continued = LearningRates()
    model.learn(1000, reset_num_timesteps=False, callback=continued)
    assert continued.rates and all(rate == pytest.approx(2e-5) for rate in continued.rates)
    # A new training run starts from the undecayed rate again
    restarted = LearningRates()
    model.learn(600, callback=restarted)
    assert pytest.approx(1e-4) in restarted.rates and learning_rate(model) == pytest.approx(2e-5)


@pytest.mark.parametrize("model_class", MODEL_LIST)
def test_a_budget_of_zero_takes_no_step_as_in_sb3(model_class, tmp_path):
    # A tuning loop's remaining budget can be 0: a fresh model, a trained one, and an untrained one loaded
    model = small_model(model_class, seed=0)
    model.learn(0)
    assert model.num_timesteps == 0 and model.replay_buffer.size() == 0
    model.save(tmp_path / "untrained")
    model_class.load(tmp_path / "untrained", env=corridor_env()).learn(0, reset_num_timesteps=False)
    model.learn(60)
    model.learn(0, reset_num_timesteps=False)
    assert model.num_timesteps == 60


def test_the_decay_composes_with_a_schedule():
    model = small_model(env=cart_pole_env(), learning_rate=lambda progress_remaining: 1e-3, seed=0)
    model.learn(300)
    assert learning_rate(model) == pytest.approx(2e-4)


def test_objective_statistics_tell_a_signal_from_none():
    goal = th.tensor([[1.0, 0.0]])
    coefficients = th.tensor([0.0, 1.0])  # only the later offset counts
    # (batch 1, 3 actions, 2 offsets, 2 measurements): the actions' objectives are -2, 1 and 4 at the later offset
    predictions = th.zeros(1, 3, 2, 2)
    predictions[0, :, 1, 0] = th.tensor([-2.0, 1.0, 4.0])
    predictions[0, :, 0, 0] = 100.0  # weighed 0
    predictions[0, :, 1, 1] = 100.0  # goal weight 0
    statistics = objective_statistics(predictions, goal, coefficients)
    assert statistics == {"objective_spread": pytest.approx(6.0), "objective_size": pytest.approx(7.0 / 3)}
    # Every action predicted alike: a large objective, no spread
    statistics = objective_statistics(th.full((4, 3, 2, 2), 5.0), goal.expand(4, 2), coefficients)
    assert statistics == {"objective_spread": 0.0, "objective_size": pytest.approx(5.0)}


@pytest.mark.parametrize("model_class", MODEL_LIST)
def test_objective_statistics_are_logged(model_class, tmp_path):
    model = small_model(model_class, train_freq=1)
    model.set_logger(configure(str(tmp_path), ["csv"]))
    model.learn(400, log_interval=1)
    log = pd.read_csv(tmp_path / "progress.csv")
    spread, size = log["train/objective_spread"].dropna(), log["train/objective_size"].dropna()
    assert len(spread) > 0 and len(spread) == len(size)
    assert (spread >= 0).all() and (size > 0).all()


@pytest.mark.parametrize("model_class", MODEL_LIST)
def test_same_seed_same_run(model_class):
    def run(seed):
        model = small_model(model_class, seed=seed, train_freq=1)
        model.learn(300)
        return th.cat([p.flatten() for p in model.policy.parameters()])

    first = run(3)
    th.testing.assert_close(first, run(3), rtol=0, atol=0)
    assert not th.allclose(first, run(4))


@pytest.mark.parametrize("vec_env_cls", [DummyVecEnv, SubprocVecEnv])
@pytest.mark.parametrize("model_class", MODEL_LIST)
def test_multi_env(model_class, vec_env_cls):
    env = make_vec_env(corridor_env, n_envs=2, vec_env_cls=vec_env_cls)
    model = small_model(model_class, env=env, train_freq=2)
    model.learn(300)
    assert model.replay_buffer.n_envs == 2
    assert model.replay_buffer.size() == 150
    env.close()


@pytest.mark.parametrize("model_class", MODEL_LIST)
def test_tensorboard_and_progress_bar(model_class, tmp_path):
    model = small_model(model_class, tensorboard_log=str(tmp_path))
    model.learn(200, progress_bar=True)
    # The run is named after the class
    assert list(tmp_path.glob(f"{model_class.__name__}_1/events.out.tfevents.*"))


@pytest.mark.parametrize("model_class", MODEL_LIST)
def test_plain_env_uses_cumulative_reward(model_class):
    with pytest.warns(UserWarning, match="cumulative reward"):
        model = model_class("MlpPolicy", "CartPole-v1", learning_starts=50, policy_kwargs=SMALL_NET)
    assert model.observation_space["measurements"].shape == (1,)
    obs = model.env.reset()
    np.testing.assert_array_equal(obs["goal"], [[1.0]])
    model.learn(200)
    # The measurement is the episode's return so far: 0 at the start, one more for each step's reward of 1
    buffer = model.replay_buffer
    measurements = buffer.observations["measurements"][: buffer.pos, 0, 0]
    next_measurements = buffer.next_observations["measurements"][: buffer.pos, 0, 0]
    assert buffer.pos == 200 and measurements[0] == 0.0
    np.testing.assert_array_equal(next_measurements, measurements + 1.0)


@pytest.mark.parametrize("model_class", MODEL_LIST)
def test_trains_on_a_minigrid_map_by_its_id(model_class):
    model = model_class("MlpPolicy", "MiniGridDFP-Small-v0", learning_starts=100, policy_kwargs=dict(stream_arch=[64]), seed=0)
    # The steps before learning starts, then the training fits a batch of them better
    model.learn(100)
    batch = model.replay_buffer.sample(64)

    def loss() -> float:
        with th.no_grad():
            return model._prediction_loss(batch, with_statistics=False)[0].item()

    before = loss()
    model.learn(200, reset_num_timesteps=False)
    assert loss() < 0.9 * before
    # The thesis' MiniGrid perception: the one-hot view through 128 -> 128
    assert model.policy.network.perception[0].features_dim == 7 * 7 * 20


@pytest.mark.parametrize("n_copies", [1, 3])
def test_loss_is_the_mse_of_the_taken_action_over_unmasked_targets(n_copies):
    rng = np.random.default_rng(0)
    batch, n_actions, n_steps, n_measurements = 8, 3, 6, 3
    predictions = th.as_tensor(rng.normal(size=(batch, n_copies, n_actions, n_steps, n_measurements)), dtype=th.float32)
    actions = th.as_tensor(rng.integers(0, n_actions, size=(batch, 1)))
    targets = th.as_tensor(rng.normal(size=(batch, 1, n_steps, n_measurements)), dtype=th.float32)
    mask = th.as_tensor(rng.random((batch, 1, n_steps)) < 0.7)
    scales = np.array([2.0, 1.0, 4.0])
    total = 0.0
    for copy in range(n_copies):
        errors = []
        for b in range(batch):
            for k in range(n_steps):
                if mask[b, 0, k]:
                    scaled_target = targets[b, 0, k].numpy() / scales
                    errors += list((predictions[b, copy, actions[b, 0], k].numpy() - scaled_target) ** 2)
        total += np.mean(errors)
    # The predictions of the actions taken, with the copies' dimension only where there are several
    taken = predictions[th.arange(batch), :, actions[:, 0]]
    if n_copies == 1:
        taken, targets, mask = taken[:, 0], targets[:, 0], mask[:, 0]
    loss = masked_mse_loss(taken, targets / th.as_tensor(scales, dtype=th.float32), mask)
    assert loss.item() == pytest.approx(total, rel=1e-5)


@pytest.mark.slow
def test_learns_two_goals_and_follows_a_goal_switched_at_test_time():
    # The goal-following corridor (docs/dfp.md): 4 steps from the middle to either end, 60 steps,
    # so 15 goals of one colour at best; the counters grow all episode, past what early training sees
    def make_env(**kwargs) -> gym.Env:
        corridor = TwoGoalCorridor(length=9, max_steps=60)
        return MeasurementWrapper(corridor, corridor_measurements, n_measurements=3, **kwargs)

    model = DFP(
        "MlpPolicy",
        make_vec_env(make_env, n_envs=2, seed=0, env_kwargs=dict(goal_space="pos-neg")),
        learning_rate=1e-3,
        learning_starts=500,
        train_freq=1,
        exploration_fraction=0.3,
        measurement_scales=(1.0, 1.0, 10.0),
        # The thesis' coefficients weigh the offsets 8, 16 and 32 alone, which in this corridor
        # (a goal every 4 steps) never tell "stay once, then go" from "go": the greedy policy can
        # stay for ever; with every offset weighed it cannot (docs/dfp.md, "A one-step delay")
        temporal_coefficients="uniform",
        # The setting recommended for goals drawn per episode: without it, with the libraries of
        # 2026-12-14, seed 0 stalled at 10 of 15 blue and seed 1 took blue for [1, 0] (docs/dfp.md)
        policy_kwargs=dict(goal_direction_input=True),
        seed=0,
    )
    model.learn(12_000)

    test_env = make_vec_env(make_env, n_envs=1, seed=1)
    for goal, asked in (([1.0, 0.0, 0.0], 0), ([0.0, 1.0, 0.0], 1), ([1.0, -1.0, 0.0], 0), ([-1.0, 1.0, 0.0], 1)):
        test_env.env_method("set_goal", goal)
        obs, done = test_env.reset(), False
        while not done:
            action, _ = model.predict(obs, deterministic=True)
            obs, _, dones, infos = test_env.step(action)
            done = dones[0]
        goals_reached = infos[0]["terminal_observation"]["measurements"][:2]
        # The asked colour, at least 80% of the optimum 15 (some seeds still stall late: docs/dfp.md), never the other
        assert goals_reached[asked] >= 12, (goal, goals_reached)
        assert goals_reached[1 - asked] == 0, (goal, goals_reached)
    # The step counter only decreases: linear outputs predict its negative change
    obs = test_env.reset()
    np.testing.assert_allclose(model.predict_future(obs)[0, :, :4, 2], -np.array([[1, 2, 4, 8]] * 3), atol=0.5)
