"""Misuse, save/load and zoo cases: each either works as documented or is a clear error (issue 14's list)."""

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.vec_env import SubprocVecEnv, VecNormalize
from test_dfp import SMALL_NET, corridor_env, small_model
from test_ensemble_dfp import small_ensemble

from sb3_dfp import DFP, EnsembleDFP, MeasurementWrapper, set_goal
from sb3_dfp.ensemble_dfp.buffers import BootstrapReplayBuffer

NO_PERCEPTION_NET = dict(measurement_arch=[16], goal_arch=[16], stream_arch=[32])


# 1. VecNormalize must not touch the goal (nor the measurements)
def test_vec_normalize_of_the_goal_is_refused_and_the_observation_alone_is_fine():
    def cart_pole() -> gym.Env:
        return MeasurementWrapper(gym.make("CartPole-v1"), goal=[0.25])

    with pytest.raises(ValueError, match=r"norm_obs_keys=\['observation'\]"):
        small_model(env=VecNormalize(make_vec_env(cart_pole, n_envs=1)))
    model = small_model(env=VecNormalize(make_vec_env(cart_pole, n_envs=1), norm_obs_keys=["observation"]))
    model.learn(100)
    normalized = model._vec_normalize_env.normalize_obs(model.env.reset())
    np.testing.assert_array_equal(normalized["goal"], [[0.25]])


# 2. A file of the other class
def test_loading_a_file_into_the_other_class_is_refused(tmp_path):
    small_model().save(tmp_path / "dfp")
    small_ensemble(ensemble_size=2).save(tmp_path / "ensemble")
    with pytest.raises(ValueError, match=r"loads with DFP.load\(\)"):
        EnsembleDFP.load(tmp_path / "dfp.zip")
    with pytest.raises(ValueError, match=r"loads with EnsembleDFP.load\(\)"):
        DFP.load(tmp_path / "ensemble.zip")


# 3. Overrides given to load (the zoo's -i passes the yml's values this way)
def test_load_overrides_reach_the_policy_and_the_buffer(tmp_path):
    model = small_model()
    model.learn(100)
    model.save(tmp_path / "model")
    loaded = DFP.load(
        tmp_path / "model.zip",
        env=corridor_env(),
        temporal_coefficients="uniform",
        measurement_scales=[2.0, 2.0, 2.0],
        future_steps=[1, 2, 3, 4, 5, 6],
    )
    assert loaded.temporal_coefficients == (1.0,) * 6
    assert loaded.policy.temporal.tolist() == [1.0] * 6
    assert loaded.policy.scales.tolist() == [2.0] * 3
    assert loaded.replay_buffer.future_steps == (1, 2, 3, 4, 5, 6)
    # The saved weights are kept
    for saved, kept in zip(model.policy.state_dict().values(), loaded.policy.state_dict().values(), strict=True):
        th.testing.assert_close(saved, kept)
    with pytest.raises(ValueError, match="keep their number"):
        DFP.load(tmp_path / "model.zip", future_steps=[1, 2, 4])
    small_ensemble(ensemble_size=2).save(tmp_path / "ensemble")
    with pytest.raises(ValueError, match="2 members"):
        EnsembleDFP.load(tmp_path / "ensemble.zip", ensemble_size=3)


# 4. Non-finite numbers, all-zero coefficients, strings of digits
@pytest.mark.parametrize(
    "make, message",
    [
        (lambda: corridor_env(goal=(np.nan, 1.0, 0.0)), "goal must hold 3 finite numbers"),
        (lambda: corridor_env().set_goal([np.inf, 0.0, 0.0]), "goal must hold 3 finite numbers"),
        (lambda: small_model(temporal_coefficients=[0, 0, 0, 0, 0, np.nan]), "temporal_coefficients must hold 6 finite"),
        (lambda: small_model(temporal_coefficients=[0.0] * 6), "not all zero"),
        (lambda: small_model(temporal_coefficients=[0, 0, 0, 0, -1, 1]), "non-negative"),
        (lambda: small_model(measurement_scales=[1.0, np.inf, 1.0]), "measurement_scales must hold 3 finite"),
        (lambda: small_model(measurement_scales="12"), "measurement_scales must hold 3 finite"),
        (lambda: small_ensemble(min_prediction_scale=np.nan), "min_prediction_scale"),
        (lambda: small_ensemble(min_prediction_scale=np.inf), "min_prediction_scale"),
    ],
)
def test_non_finite_and_degenerate_numbers_are_refused(make, message):
    with pytest.raises(ValueError, match=message):
        make()


def test_a_non_finite_goal_in_an_observation_is_refused():
    model = small_model()
    obs, _ = corridor_env().reset(seed=0)
    with pytest.raises(ValueError, match="goal is not finite"):
        model.predict({**obs, "goal": np.array([np.nan, 0.0, 0.0], dtype=np.float32)}, deterministic=True)


# 6. A real bootstrap: a fixed mask per transition and member, and shared batches
def test_bootstrap_masks_are_fixed_per_transition_and_differ_between_members():
    model = small_ensemble(ensemble_size=3, bootstrap=True)
    model.learn(400)
    buffer = model.replay_buffer
    assert isinstance(buffer, BootstrapReplayBuffer)
    masks = buffer.member_masks[: buffer.pos, 0]
    assert 0.35 < masks.mean() < 0.65
    assert (masks[:, 0] != masks[:, 1]).any()
    # A sampled transition carries the mask it was given when it was stored, every time
    np.random.seed(1)
    samples = buffer.sample(64)
    np.random.seed(1)
    rows, env_indices = buffer._draw(64)
    np.testing.assert_array_equal(samples.member_mask.numpy(), buffer.member_masks[rows, env_indices])


def test_a_member_learns_only_from_its_share_and_the_variance_is_over_the_same_states():
    model = small_ensemble(ensemble_size=3, bootstrap=True)
    model.learn(200)
    samples = model.replay_buffer.sample(32)
    excluded = samples._replace(member_mask=th.tensor([[True, False, True]]).expand(32, 3))
    model.policy.optimizer.zero_grad()
    loss, _ = model._prediction_loss(excluded)
    loss.backward()
    streams = model.policy.streams
    gradient = streams.hidden[0].weight.grad
    assert gradient[1].abs().sum() == 0 and gradient[0].abs().sum() > 0
    # Identical members on one shared batch disagree by exactly nothing
    with th.no_grad():
        for parameter in streams.parameters():
            parameter[:] = parameter[:1].clone()
    _, statistics = model._prediction_loss(samples)
    assert statistics["ensemble_variance"] == pytest.approx(0.0, abs=1e-12)


# 7. perception_arch where there is no perception input
def test_perception_layers_without_a_perception_input_are_refused():
    env = MeasurementWrapper(gym.make("CartPole-v1"), keep_observation=False)
    with pytest.raises(ValueError, match="no perception input"):
        DFP("MlpPolicy", env, policy_kwargs=dict(perception_arch=[256, 256]))
    with pytest.raises(ValueError, match="no perception input"):
        DFP("CnnPolicy", env)
    DFP("MlpPolicy", env, policy_kwargs=NO_PERCEPTION_NET)


# 8. The raw observation of an env trained through the plain-env path
def test_a_raw_observation_is_a_clear_error():
    with pytest.warns(UserWarning, match="cumulative reward"):
        model = DFP("MlpPolicy", "CartPole-v1", learning_starts=50, policy_kwargs=SMALL_NET)
    raw, _ = gym.make("CartPole-v1").reset(seed=0)
    for deterministic in (True, False):
        with pytest.raises(ValueError, match=r"MeasurementWrapper.*model.get_env\(\)"):
            model.predict(raw, deterministic=deterministic)
    with pytest.raises(ValueError, match="MeasurementWrapper"):
        evaluate_policy(model, gym.make("CartPole-v1"), n_eval_episodes=1)
    # The model's own env works
    mean_reward, _ = evaluate_policy(model, model.get_env(), n_eval_episodes=2)
    assert mean_reward > 0


# 9. A VecEnv of plain observations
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


# 10. An env whose observation is already a Dict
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
    from sb3_dfp.envs.corridor import TwoGoalCorridor, corridor_measurements

    env = MeasurementWrapper(DictObservationCorridor(TwoGoalCorridor()), lambda o, r, i: [0.0, 0.0], n_measurements=2)
    assert set(env.observation_space.spaces) == {"measurements", "goal", "position", "time"}
    obs, _ = env.reset(seed=0)
    assert set(obs) == {"measurements", "goal", "position", "time"}
    DFP("MultiInputPolicy", env, learning_starts=20, policy_kwargs=SMALL_NET).learn(60)
    with pytest.raises(ValueError, match="DFP owns these keys"):
        MeasurementWrapper(DictObservationCorridor(TwoGoalCorridor(), key="goal"), corridor_measurements, n_measurements=3)


# 11. load with the policy_kwargs used to train
def test_load_accepts_the_policy_kwargs_used_to_train(tmp_path):
    small_model().save(tmp_path / "model")
    loaded = DFP.load(tmp_path / "model.zip", policy_kwargs=dict(SMALL_NET))
    assert loaded.policy_kwargs == SMALL_NET
    assert loaded.policy.n_future_steps == 6


# 12. A replay buffer of another number of envs
def test_loading_a_replay_buffer_of_another_n_envs_is_refused(tmp_path):
    two = small_model(env=make_vec_env(corridor_env, n_envs=2))
    two.learn(100)
    two.save_replay_buffer(tmp_path / "buffer")
    one = small_model()
    with pytest.raises(ValueError, match="collected with 2 envs, the model has 1"):
        one.load_replay_buffer(tmp_path / "buffer.pkl")


# 13. Integers as floats or strings (YAML), floats as strings
def test_numbers_as_yaml_gives_them_are_read():
    yaml_numbers = dict(batch_size=16.0, buffer_size=1e4, gradient_steps="2", learning_starts="50", learning_rate="1e-3")
    model = DFP("MlpPolicy", corridor_env(), policy_kwargs=SMALL_NET, **yaml_numbers)
    assert (model.batch_size, model.buffer_size, model.gradient_steps, model.learning_starts) == (16, 10_000, 2, 50)
    assert model.learning_rate == 1e-3 and model.replay_buffer.buffer_size == 10_000
    model.learn(100)
    for bad, message in [
        (dict(buffer_size=1e4 + 0.5), "buffer_size must be an integer"),
        (dict(gradient_steps="two"), "gradient_steps must be an integer"),
        (dict(train_freq=0), "train_freq must be an integer >= 1"),
        (dict(learning_rate="fast"), "learning_rate must be a number"),
    ]:
        with pytest.raises(ValueError, match=message):
            small_model(**bad)


def test_the_zoo_reads_a_yaml_string_learning_rate_and_keeps_dfp_s_decay(tmp_path):
    import argparse

    import rl_zoo3.exp_manager

    from sb3_dfp.zoo import register

    register()

    def preprocessed_learning_rate(algo: str, learning_rate: str) -> object:
        manager = rl_zoo3.exp_manager.ExperimentManager(argparse.Namespace(), algo, "CartPole-v1", str(tmp_path), verbose=0)
        entry = {"policy": "MlpPolicy", "n_timesteps": 100, "learning_rate": learning_rate}
        return manager._preprocess_hyperparams(entry)[0]["learning_rate"]

    # DFP gets the float, which it decays itself; the zoo's own algorithms a constant schedule
    assert preprocessed_learning_rate("dfp", "1e-4") == 1e-4
    assert preprocessed_learning_rate("ensemble_dfp", "1e-4") == 1e-4
    assert preprocessed_learning_rate("dqn", "1e-4")(1.0) == pytest.approx(1e-4)
    # The zoo's own schedule strings still work, for DFP too
    assert preprocessed_learning_rate("dfp", "lin_1e-3")(0.5) == pytest.approx(5e-4)


# 14. CnnPolicy inputs and layer sizes
def image_env(shape=(1, 40, 40), dtype=np.uint8, keep_observation=True) -> gym.Env:
    high = 255 if dtype == np.uint8 else 1.0

    class Images(gym.Env):
        observation_space = spaces.Box(0, high, shape=shape, dtype=dtype)
        action_space = spaces.Discrete(2)

        def reset(self, *, seed=None, options=None):
            return self.observation_space.sample(), {}

        def step(self, action):
            return self.observation_space.sample(), 1.0, False, False, {}

    return MeasurementWrapper(gym.wrappers.TimeLimit(Images(), 20), keep_observation=keep_observation)


def test_cnn_policy_inputs():
    model = DFP("CnnPolicy", image_env(dtype=np.float32), policy_kwargs=dict(normalize_images=False), learning_starts=10)
    model.learn(30)
    with pytest.raises(ValueError, match="normalize_images=False for float images"):
        DFP("CnnPolicy", image_env(dtype=np.float32))
    with pytest.raises(ValueError, match="at least 36x36"):
        DFP("CnnPolicy", image_env(shape=(1, 20, 20)))
    with pytest.raises(ValueError, match="no perception input"):
        DFP("CnnPolicy", image_env(keep_observation=False))


def test_empty_modules_and_net_arch():
    model = small_model(policy_kwargs=dict(perception_arch=[16], measurement_arch=[], goal_arch=[], stream_arch=[32]))
    # An empty module passes its input on: 16 + 3 measurements + 6 x 3 goal inputs
    assert model.policy.streams.hidden[0].weight.shape[1] == 16 + 3 + 18
    model.learn(100)
    with pytest.raises(ValueError, match="perception_arch, measurement_arch, goal_arch and stream_arch"):
        small_model(policy_kwargs=dict(net_arch=[64, 64]))


# 15. Misshaped observations, a missing goal, a bad goal through SubprocVecEnv
def test_misshaped_observations_are_clear_errors():
    model = small_model()
    obs, _ = corridor_env().reset(seed=0)
    with pytest.raises(ValueError, match="'measurements' has shape"):
        model.predict({**obs, "measurements": np.zeros(6, dtype=np.float32)}, deterministic=True)
    with pytest.raises(ValueError, match="not one batch"):
        model.predict({**obs, "goal": np.zeros((2, 3), dtype=np.float32)}, deterministic=True)
    with pytest.raises(ValueError, match=r"has no \['goal'\]"):
        model.predict({key: value for key, value in obs.items() if key != "goal"}, deterministic=True)


def test_set_goal_checks_the_goal_before_it_reaches_a_worker():
    env = make_vec_env(corridor_env, n_envs=2, vec_env_cls=SubprocVecEnv)
    try:
        env.reset()
        with pytest.raises(ValueError, match="goal must hold 3 finite numbers"):
            set_goal(env, [1.0, 0.0])
        # The workers are alive, and a good goal reaches them
        set_goal(env, [0.0, 1.0, 0.0], indices=[1])
        obs, *_ = env.step(np.array([1, 1]))
        np.testing.assert_array_equal(obs["goal"], [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    finally:
        env.close()
    single = corridor_env()
    set_goal(single, [0.0, 0.0, 1.0])
    assert single.reset()[0]["goal"].tolist() == [0.0, 0.0, 1.0]


def test_an_action_space_dfp_cannot_use_is_refused_by_sb3s_own_check():
    with pytest.raises(AssertionError, match="only supports"):
        DFP("MlpPolicy", MeasurementWrapper(gym.make("Pendulum-v1")))
