"""
Misuse is a clear error: a ValueError that names the parameter or the input, and how to fix it;
the uses next to a refused one (the observation alone normalized or frame-stacked) work.
"""

import gymnasium as gym
import numpy as np
import pytest
from conftest import MODEL_LIST, NO_PERCEPTION_NET, SMALL_NET, cart_pole_env, corridor_env, small_model
from gymnasium import spaces
from stable_baselines3.common.buffers import DictReplayBuffer
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecFrameStack, VecNormalize

from sb3_dfp import DFP, EnsembleDFP, EventReplayBuffer, MeasurementWrapper, MultiHorizonReplayBuffer, set_goal
from sb3_dfp.common.parameters import as_float, as_int
from sb3_dfp.dfp.policies import DFPPolicy
from sb3_dfp.ensemble_dfp.policies import CnnPolicy as EnsembleCnnPolicy
from sb3_dfp.ensemble_dfp.policies import EnsembleDFPPolicy
from sb3_dfp.envs.corridor import TwoGoalCorridor, corridor_measurements


class NaNMeasurement(gym.Wrapper):
    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        obs["measurements"] = np.full_like(obs["measurements"], np.nan)
        return obs, reward, terminated, truncated, info


def dict_env_without_measurements() -> gym.Env:
    env = gym.make("CartPole-v1")
    return gym.wrappers.TransformObservation(env, lambda obs: {"state": obs}, spaces.Dict({"state": env.observation_space}))


def goal_mismatch_env() -> gym.Env:
    env = corridor_env()
    env.observation_space = spaces.Dict(
        {**env.observation_space.spaces, "goal": spaces.Box(-np.inf, np.inf, shape=(2,), dtype=np.float32)}
    )
    return env


# Values of the hyperparameters both algorithms share, and the message each gives
BAD_HYPERPARAMETERS = [
    (dict(temporal_coefficients=(1.0, 1.0)), "one per future step"),
    (dict(temporal_coefficients=[0, 0, 0, 0, 0, np.nan]), "temporal_coefficients must hold 6 finite"),
    (dict(temporal_coefficients=[0.0] * 6), "not all zero"),
    (dict(temporal_coefficients=[0, 0, 0, 0, -1, 1]), "non-negative"),
    (dict(future_steps=(1, 4, 2)), "strictly increasing"),
    (dict(future_steps=(0, 1)), "future_steps must be an integer >= 1"),
    (dict(future_steps=()), "future_steps is empty"),
    (dict(future_steps=(2, 1)), "future_steps must be strictly increasing"),
    (dict(future_steps=(1, 1)), "future_steps must be strictly increasing"),
    (dict(future_steps=(1.5,)), "future_steps must be an integer"),
    (dict(measurement_scales=[1.0]), "measurement_scales"),
    (dict(measurement_scales=[1.0, np.nan, 1.0]), "3 finite numbers"),
    (dict(measurement_scales=[1.0, np.inf, 1.0]), "measurement_scales must hold 3 finite"),
    (dict(measurement_scales="123"), "3 finite numbers"),
    (dict(measurement_scales="12"), "measurement_scales must hold 3 finite"),
    (dict(measurement_input_scales=[1.0, 0.0, 1.0]), "measurement_input_scales must be positive"),
    (dict(measurement_input_scales=[1.0, np.inf, 1.0]), "3 finite numbers"),
    (dict(exploration_final_eps=1.5), "exploration_final_eps"),
    (dict(exploration_fraction=0.0), r"exploration_fraction must be in \(0, 1\]"),
    (dict(exploration_max_duration=0), "exploration_max_duration"),
    (dict(learning_rate=-1e-3), r"learning_rate must be in \[0.0"),
    (dict(event_replay_fraction=-0.1), "event_replay_fraction must be in"),
    (dict(weight_averaging_tau=0.0), r"weight_averaging_tau \(1 for no averaging\) must be in"),
    (
        dict(policy_kwargs=dict(temporal_coefficients=[1.0] * 6)),
        "Pass temporal_coefficients to the algorithm itself, not in policy_kwargs",
    ),
    (dict(policy_kwargs=dict(weight_averaging=True)), "Pass weight_averaging to the algorithm itself, not in policy_kwargs"),
    (
        dict(replay_buffer_kwargs=dict(event_replay_fraction=0.5)),
        "Pass event_replay_fraction to the algorithm itself, not in replay_buffer_kwargs",
    ),
    (dict(replay_buffer_kwargs=dict(future_steps=(1, 2))), "Pass future_steps to the algorithm itself"),
    (dict(policy_kwargs=dict(optimizer_kwargs=dict(lr=0.1))), "optimizer_kwargs sets lr: give the algorithm's learning_rate"),
]


@pytest.mark.parametrize("kwargs, message", BAD_HYPERPARAMETERS)
@pytest.mark.parametrize("model_class", MODEL_LIST)
def test_bad_hyperparameters_are_clear_value_errors(model_class, kwargs, message):
    with pytest.raises(ValueError, match=message):
        small_model(model_class, **kwargs)


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (dict(ensemble_size=1), "ensemble_size"),
        (dict(ensemble_size=2.5), "ensemble_size"),
        (dict(min_prediction_scale=-0.1), "v_l"),
        (dict(min_prediction_scale=np.nan), "min_prediction_scale"),
        (dict(min_prediction_scale=np.inf), "min_prediction_scale"),
        (dict(goal_directed_probability=1.5), "goal_directed_probability"),
        (dict(uncertainty_exploration_end=-0.2), "uncertainty_exploration_end"),
        (dict(policy_kwargs=dict(ensemble_size=3)), "Pass ensemble_size to the algorithm itself"),
        (dict(policy_kwargs=dict(network_values=None)), "Pass network_values to the algorithm itself"),
    ],
)
def test_bad_ensemble_parameters(kwargs, message):
    with pytest.raises(ValueError, match=message):
        small_model(EnsembleDFP, **kwargs)


@pytest.mark.parametrize(
    "make_model, message",
    [
        (lambda model_class: model_class("MultiInputPolicy", dict_env_without_measurements()), "'measurements' entry"),
        (lambda model_class: model_class("MlpPolicy", goal_mismatch_env()), "one goal weight per measurement"),
        (lambda model_class: small_model(model_class, env=NaNMeasurement(corridor_env())).learn(10), "non-finite measurement"),
    ],
)
@pytest.mark.parametrize("model_class", MODEL_LIST)
def test_bad_envs_are_clear_value_errors(model_class, make_model, message):
    with pytest.raises(ValueError, match=message):
        make_model(model_class)


@pytest.mark.parametrize(
    "make, message",
    [
        (lambda: MeasurementWrapper(TwoGoalCorridor(), corridor_measurements, n_measurements=3, goal=[1, 0]), "one weight"),
        (
            lambda: MeasurementWrapper(TwoGoalCorridor(), corridor_measurements, n_measurements=3, goal_space="neg"),
            "goal_space",
        ),
        (lambda: corridor_env(goal=(np.nan, 1.0, 0.0)), "goal must hold 3 finite numbers"),
        (lambda: corridor_env().set_goal([np.inf, 0.0, 0.0]), "goal must hold 3 finite numbers"),
        (lambda: corridor_env(goal=(0.0, 0.0, 0.0)), "weighs no measurement"),
        (lambda: corridor_env().set_goal([0, 0, 0]), "weighs no measurement"),
    ],
)
def test_bad_goals_are_clear_value_errors(make, message):
    with pytest.raises(ValueError, match=message):
        make()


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
        small_model(env=make_env())


def test_reward_from_goal_above_a_monitor_is_refused_and_below_it_the_monitor_counts_the_goal():
    wrapper_kwargs = dict(measure=corridor_measurements, n_measurements=3, goal=(1.0, 0.0, 0.5), reward_from_goal=True)
    with pytest.raises(ValueError, match="a Monitor already wraps"):
        MeasurementWrapper(Monitor(TwoGoalCorridor()), **wrapper_kwargs)
    # make_vec_env (and the RL Zoo's env_wrapper) put the wrapper above their Monitor
    with pytest.raises(ValueError, match="a Monitor already wraps"):
        make_vec_env(TwoGoalCorridor, wrapper_class=MeasurementWrapper, wrapper_kwargs=wrapper_kwargs)
    # Below it (in the env's maker, as the maps'): the Monitor's episode return is the goal's, green - steps / 2
    env = Monitor(MeasurementWrapper(TwoGoalCorridor(), **wrapper_kwargs))
    observation, _ = env.reset(seed=0)
    first, done = observation["measurements"], False
    while not done:
        observation, _, terminated, truncated, info = env.step(env.action_space.sample())
        done = terminated or truncated
    assert info["episode"]["r"] == pytest.approx(np.dot([1.0, 0.0, 0.5], observation["measurements"] - first))
    green = info["episode"]["r"] + 0.5 * info["episode"]["l"]
    assert green >= 0 and green == int(green)


def test_actions_must_start_at_zero():
    class ShiftedActions(gym.ActionWrapper):
        def __init__(self, env):
            super().__init__(env)
            self.action_space = gym.spaces.Discrete(2, start=-1)

        def action(self, action):
            return action + 1

    with pytest.raises(ValueError, match=r"actions are 0..n-1"):
        small_model(env=MeasurementWrapper(ShiftedActions(gym.make("CartPole-v1"))))


def test_frame_stacking_the_dict_observation_is_refused():
    with pytest.raises(ValueError, match="VecFrameStack stacks every key"):
        small_model(env=VecFrameStack(cart_pole_env(), 4))


def test_frame_stacking_below_the_cumulative_reward_is_allowed():
    with pytest.warns(UserWarning, match="cumulative reward"):
        model = small_model(env=VecFrameStack(make_vec_env("CartPole-v1"), 4))
    assert model.observation_space["observation"].shape == (16,)


@pytest.mark.parametrize("returned, shown", [(None, "returned None"), ({"x": 1.0}, "returned {'x': 1.0}")])
def test_a_measure_returning_no_numbers_is_named(returned, shown):
    env = MeasurementWrapper(gym.make("CartPole-v1"), lambda observation, reward, info: returned, n_measurements=1)
    with pytest.raises(ValueError, match=shown):
        env.reset(seed=0)


def test_a_non_finite_measurement_is_refused_by_the_replay_buffer():
    vector = spaces.Box(-np.inf, np.inf, shape=(2,), dtype=np.float32)
    space = spaces.Dict({"measurements": vector, "goal": vector, "observation": spaces.Box(0, np.inf, shape=(1,))})
    buffer = MultiHorizonReplayBuffer(8, space, spaces.Discrete(2), device="cpu")
    obs = {"measurements": np.array([[0.0, np.nan]]), "goal": np.ones((1, 2)), "observation": np.zeros((1, 1))}
    with pytest.raises(ValueError, match="non-finite measurement"):
        buffer.add(obs, obs, np.zeros((1, 1)), np.zeros(1), np.zeros(1), [{}])


def test_each_algorithm_refuses_the_others_policy():
    hint = r"a model saved by another algorithm loads with that algorithm's load\(\) \(DFP.load, EnsembleDFP.load\)\.$"
    with pytest.raises(ValueError, match=rf"^DFP cannot use EnsembleDFPPolicy, which is no DFPPolicy: {hint}"):
        DFP(EnsembleDFPPolicy, corridor_env())
    with pytest.raises(ValueError, match=r"^DFP cannot use CnnPolicy, which is no DFPPolicy"):
        DFP(EnsembleCnnPolicy, corridor_env())
    with pytest.raises(ValueError, match=rf"^EnsembleDFP cannot use DFPPolicy, which is no EnsembleDFPPolicy: {hint}"):
        EnsembleDFP(DFPPolicy, corridor_env())

    # By class, not by name: a subclass of an algorithm's policy is its policy
    class CustomDFPPolicy(DFPPolicy):
        pass

    class CustomEnsemblePolicy(EnsembleDFPPolicy):
        pass

    assert isinstance(DFP(CustomDFPPolicy, corridor_env(), policy_kwargs=SMALL_NET).policy, CustomDFPPolicy)
    assert isinstance(EnsembleDFP(CustomEnsemblePolicy, corridor_env(), policy_kwargs=SMALL_NET).policy, CustomEnsemblePolicy)
    with pytest.raises(ValueError, match=r"^EnsembleDFP cannot use CustomDFPPolicy, which is no EnsembleDFPPolicy"):
        EnsembleDFP(CustomDFPPolicy, corridor_env())
    with pytest.raises(ValueError, match=r"^DFP cannot use CustomEnsemblePolicy, which is no DFPPolicy"):
        DFP(CustomEnsemblePolicy, corridor_env())


@pytest.mark.parametrize("model_class", MODEL_LIST)
def test_event_replay_fraction_and_replay_buffer_class_must_agree(model_class):
    with pytest.raises(ValueError, match=r"event_replay_fraction=0.0 and replay_buffer_class=EventReplayBuffer disagree"):
        small_model(model_class, replay_buffer_class=EventReplayBuffer)
    with pytest.raises(
        ValueError, match=r"event_replay_fraction=0.5 and replay_buffer_class=MultiHorizonReplayBuffer disagree"
    ):
        small_model(model_class, event_replay_fraction=0.5, replay_buffer_class=MultiHorizonReplayBuffer)
    with pytest.raises(ValueError, match=r"DFP needs a MultiHorizonReplayBuffer \(or a subclass\), got DictReplayBuffer"):
        small_model(model_class, replay_buffer_class=DictReplayBuffer)


@pytest.mark.parametrize("model_class", MODEL_LIST)
def test_numbers_as_yaml_gives_them_are_read(model_class):
    # YAML 1.1 reads 1e4 as a float and 1e-3 (no dot) as a string
    yaml_numbers = dict(batch_size=16.0, buffer_size=1e4, gradient_steps=2.0, learning_starts=50.0, learning_rate="1e-3")
    model = model_class("MlpPolicy", corridor_env(), policy_kwargs=SMALL_NET, **yaml_numbers)
    integers = (model.batch_size, model.buffer_size, model.gradient_steps, model.learning_starts)
    assert integers == (16, 10_000, 2, 50) and all(type(value) is int for value in integers)
    assert model.learning_rate == 1e-3 and model.replay_buffer.buffer_size == 10_000
    model.learn(100)
    for bad, message in [
        (dict(buffer_size=1e4 + 0.5), "buffer_size must be an integer"),
        (dict(gradient_steps="two"), "gradient_steps must be an integer"),
        (dict(learning_rate="fast"), "learning_rate must be a number"),
    ]:
        with pytest.raises(ValueError, match=message):
            small_model(model_class, **bad)


@pytest.mark.parametrize("model_class", MODEL_LIST)
def test_integers_as_strings_are_refused_and_floats_as_strings_read(model_class):
    # As SB3 refuses a string train_freq, with the package's message, at construction
    with pytest.raises(ValueError, match=r"^train_freq must be an integer, got the string '4'"):
        small_model(model_class, train_freq="4")
    with pytest.raises(ValueError, match=r"^batch_size must be an integer, got the string '64'.*without quotes\.$"):
        small_model(model_class, batch_size="64")
    model = small_model(model_class, learning_rate="1e-4")
    assert model.learning_rate == 1e-4 and model.lr_schedule(1.0) == pytest.approx(1e-4)


def test_number_parsing():
    assert as_int("batch_size", 64) == 64
    assert as_int("batch_size", 64.0) == 64 and type(as_int("batch_size", 64.0)) is int
    for bad, message in [
        ("64", r"batch_size must be an integer, got the string '64'.*without quotes\."),
        (64.5, r"batch_size must be an integer, got 64.5\."),
        (0, r"batch_size must be an integer >= 1, got 0\."),
        (True, r"batch_size must be an integer \(finite\), got True\."),
        (float("inf"), r"batch_size must be an integer \(finite\), got inf\."),
        (None, r"batch_size must be an integer \(finite\), got None\."),
    ]:
        with pytest.raises(ValueError, match=f"^{message}$"):
            as_int("batch_size", bad, minimum=1)
    assert as_float("learning_rate", "1e-4") == 1e-4 and as_float("learning_rate", 3) == 3.0
    with pytest.raises(ValueError, match=r"^learning_rate must be a number, got the string 'fast'\.$"):
        as_float("learning_rate", "fast")
    with pytest.raises(ValueError, match=r"^tau must be in \(0.0, 1.0\], got 0\.$"):
        as_float("tau", 0, low=0.0, high=1.0, low_open=True)
    with pytest.raises(ValueError, match=r"^tau must be in \[0.0, 1.0\], got 1.5\.$"):
        as_float("tau", "1.5", low=0.0, high=1.0)


@pytest.mark.parametrize("model_class", MODEL_LIST)
def test_vec_normalize_of_the_goal_is_refused_and_the_observation_alone_is_fine(model_class):
    def cart_pole() -> gym.Env:
        return MeasurementWrapper(gym.make("CartPole-v1"), goal=[0.25])

    with pytest.raises(ValueError, match=r"norm_obs_keys=\['observation'\]"):
        small_model(model_class, env=VecNormalize(make_vec_env(cart_pole, n_envs=1)))
    model = small_model(model_class, env=VecNormalize(make_vec_env(cart_pole, n_envs=1), norm_obs_keys=["observation"]))
    model.learn(100)
    normalized = model._vec_normalize_env.normalize_obs(model.env.reset())
    np.testing.assert_array_equal(normalized["goal"], [[0.25]])


def test_a_non_finite_goal_in_an_observation_is_refused():
    model = small_model()
    obs, _ = corridor_env().reset(seed=0)
    with pytest.raises(ValueError, match="The observation's goal must be finite numbers"):
        model.predict({**obs, "goal": np.array([np.nan, 0.0, 0.0], dtype=np.float32)}, deterministic=True)


def test_predict_refuses_unknown_keys_and_non_finite_measurements():
    model = small_model(env=cart_pole_env())
    observation = model.get_env().reset()
    with pytest.raises(ValueError, match=r"does not read, \['extra'\]"):
        model.predict({**observation, "extra": np.zeros((1, 1))})
    observation["measurements"][:] = np.nan
    with pytest.raises(ValueError, match="measurements must be finite"):
        model.predict(observation)
    with pytest.raises(ValueError, match="goal must be finite"):
        model.predict({**observation, "goal": np.array([["a"]])})


def test_misshaped_observations_are_clear_errors():
    model = small_model()
    obs, _ = corridor_env().reset(seed=0)
    with pytest.raises(ValueError, match="'measurements' has shape"):
        model.predict({**obs, "measurements": np.zeros(6, dtype=np.float32)}, deterministic=True)
    with pytest.raises(ValueError, match="not one batch"):
        model.predict({**obs, "goal": np.zeros((2, 3), dtype=np.float32)}, deterministic=True)
    with pytest.raises(ValueError, match=r"has no \['goal'\]"):
        model.predict({key: value for key, value in obs.items() if key != "goal"}, deterministic=True)


def test_a_raw_observation_is_a_clear_error():
    # The raw observation of an env trained through the plain-env path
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


def test_perception_layers_without_a_perception_input_are_refused():
    env = MeasurementWrapper(gym.make("CartPole-v1"), keep_observation=False)
    with pytest.raises(ValueError, match="no perception input"):
        DFP("MlpPolicy", env, policy_kwargs=dict(perception_arch=[256, 256]))
    with pytest.raises(ValueError, match="no perception input"):
        DFP("CnnPolicy", env)
    DFP("MlpPolicy", env, policy_kwargs=NO_PERCEPTION_NET)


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


@pytest.mark.parametrize("model_class", MODEL_LIST)
def test_an_action_space_dfp_cannot_use_is_refused_by_sb3s_own_check(model_class):
    with pytest.raises(AssertionError, match="only supports"):
        model_class("MlpPolicy", MeasurementWrapper(gym.make("Pendulum-v1")))


@pytest.mark.parametrize(
    "kwargs, message",
    [
        # SB3 only asserts inside learn()
        (dict(train_freq=0), r"^train_freq must be an integer >= 1, got 0"),
        (dict(train_freq=(-3, "step")), r"^train_freq must be an integer >= 1, got -3"),
        # A layer of 0 passes nothing on (the goal would never reach the network); torch fails deep on -4
        (dict(policy_kwargs=dict(SMALL_NET, goal_arch=[0])), r"^goal_arch must be layer sizes, integers >= 1"),
        (dict(policy_kwargs=dict(SMALL_NET, perception_arch=[16, 0])), r"^perception_arch must be layer sizes"),
        (dict(policy_kwargs=dict(SMALL_NET, stream_arch=[-4])), r"^stream_arch must be layer sizes"),
        (dict(policy_kwargs=dict(measurement_arch=[16], goal_arch=[16], net_arch=[0])), r"^net_arch must be layer sizes"),
    ],
)
@pytest.mark.parametrize("model_class", MODEL_LIST)
def test_frequencies_and_layer_sizes_are_checked_at_construction(model_class, kwargs, message):
    with pytest.raises(ValueError, match=message):
        small_model(model_class, **kwargs)
