import gymnasium as gym
import numpy as np
import pandas as pd
import pytest
import torch as th
from gymnasium import spaces
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.logger import configure
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

from sb3_dfp import DFP, MeasurementWrapper
from sb3_dfp.common.torch_layers import PredictionStreams
from sb3_dfp.common.utils import StepSchedule

from sb3_dfp.common.policies import goal_objective
from sb3_dfp.envs import MountainCarMeasurements
from sb3_dfp.envs.corridor import TwoGoalCorridor, corridor_measurements

SMALL_NET = dict(perception_arch=[16], measurement_arch=[16], goal_arch=[16], stream_arch=[32])


def corridor_env(goal=(1.0, 0.0, 0.0), goal_space=None, max_steps=30) -> gym.Env:
    return MeasurementWrapper(
        TwoGoalCorridor(max_steps=max_steps), corridor_measurements, n_measurements=3, goal=goal, goal_space=goal_space
    )


def random_observations(n: int) -> dict[str, np.ndarray]:
    """A batch of corridor observations with random measurements and goals."""
    return {
        "measurements": np.random.randn(n, 3).astype(np.float32),
        "goal": np.random.randn(n, 3).astype(np.float32),
        "observation": np.random.randint(0, 7, size=n),
    }


def small_model(env=None, **kwargs) -> DFP:
    kwargs.setdefault("policy_kwargs", SMALL_NET)
    kwargs.setdefault("learning_starts", 50)
    return DFP("MlpPolicy", env if env is not None else corridor_env(), batch_size=16, **kwargs)


def test_network_shapes_and_defaults():
    model = DFP("MlpPolicy", corridor_env())
    policy = model.policy
    obs, _ = corridor_env().reset(seed=0)
    predictions = model.predict_future(obs)
    assert predictions.shape == (3, 6, 3)
    # The thesis' MiniGrid sizes: perception -> 128 -> 128, streams 384 -> 512 -> outputs
    assert [layer.out_features for layer in policy.perception_net if isinstance(layer, th.nn.Linear)] == [128, 128]
    assert policy.streams.hidden[0].weight.shape == (2, 384, 512)
    assert policy.streams.action.weight.shape == (1, 512, 3 * 6 * 3)
    assert isinstance(policy.optimizer, th.optim.Adam)
    assert policy.optimizer.defaults["betas"] == (0.95, 0.999)


def test_no_perception_module_without_observation():
    env = MountainCarMeasurements(gym.make("MountainCar-v0"))
    model = DFP("MlpPolicy", env)
    assert not model.policy.perception_keys
    # The thesis' MountainCar sizes: E 256 -> 512 -> 18, A 256 -> 512 -> 54
    assert model.policy.streams.hidden[0].weight.shape == (2, 256, 512)
    assert model.policy.streams.expectation.weight.shape[2] == 18
    assert model.policy.streams.action.weight.shape[2] == 54


def test_action_stream_is_mean_subtracted():
    model = small_model()
    streams = model.policy.streams
    captured = {}
    streams.expectation.register_forward_hook(lambda module, inputs, output: captured.update(expectation=output))
    joint = th.randn(5, streams.hidden[0].weight.shape[1])
    predictions = streams(joint)
    # Averaged over actions, the prediction is the expectation stream alone
    th.testing.assert_close(predictions.mean(dim=2), captured["expectation"].transpose(0, 1))
    assert not th.allclose(predictions[:, :, 0], predictions[:, :, 1])


@pytest.mark.parametrize("n_members", [1, 3])
@pytest.mark.parametrize("stream_arch", [[32], [32, 24]])
def test_action_stream_alone_is_the_full_forwards_action_stream(n_members, stream_arch):
    # Acting runs only the action streams' hidden layers: the same numbers as in the full forward pass
    th.manual_seed(0)
    streams = PredictionStreams(20, stream_arch, n_actions=3, n_outputs=12, n_members=n_members)
    captured = {}
    streams.action.register_forward_hook(lambda module, inputs, output: captured.update(action=output))
    joint = th.randn(7, 20)
    streams(joint)
    full_pass = captured["action"].view(n_members, 7, 3, 12).transpose(0, 1)
    alone = streams.action_stream(joint)
    assert alone.shape == (7, n_members, 3, 12)
    th.testing.assert_close(alone, full_pass)


def test_goal_objective_and_action_choice():
    predictions = th.randn(4, 3, 6, 2)
    goal = th.randn(4, 2)
    temporal = th.tensor([0.0, 0.0, 0.0, 0.5, 0.5, 1.0])
    expected = th.zeros(4, 3)
    for b in range(4):
        for a in range(3):
            for k in range(6):
                for j in range(2):
                    expected[b, a] += temporal[k] * goal[b, j] * predictions[b, a, k, j]
    th.testing.assert_close(goal_objective(predictions, goal, temporal), expected)

    # The policy acts by the argmax of the objective for the goal of each observation
    # (computed from the action stream alone, which must rank the actions as the full predictions do)
    model = small_model()
    obs = random_observations(64)
    obs_tensor, _ = model.policy.obs_to_tensor(obs)
    with th.no_grad():
        objective = goal_objective(model.policy(obs_tensor), obs_tensor["goal"], model.policy.temporal)
    actions, _ = model.predict(obs, deterministic=True)
    np.testing.assert_array_equal(actions, objective.argmax(dim=1).numpy())
    assert len(np.unique(actions)) > 1


def test_epsilon_greedy_per_env():
    model = small_model(env=make_vec_env(corridor_env, n_envs=4))
    model.exploration_rate = 1.0
    obs = model.env.reset()
    actions = np.array([model.predict(obs)[0] for _ in range(50)])
    assert actions.shape == (50, 4)
    assert len(np.unique(actions)) == 3
    model.exploration_rate = 0.0
    greedy = np.array([model.predict(obs)[0] for _ in range(5)])
    assert (greedy == greedy[0]).all()


def test_predict_future_undoes_target_scaling():
    model = small_model(measurement_scales=[2.0, 4.0, 10.0])
    obs, _ = corridor_env().reset(seed=0)
    scaled = model.policy(model.policy.obs_to_tensor(obs)[0]).detach().numpy()[0]
    np.testing.assert_allclose(model.predict_future(obs), scaled * np.array([2.0, 4.0, 10.0]), rtol=1e-5)


def test_measurement_inputs_have_their_own_scales():
    """The measurement module reads m / measurement_input_scales (default 100, the DFP paper's), not the targets' scales."""
    obs = {key: th.as_tensor(value) for key, value in random_observations(4).items()}
    for input_scales, expected in ((None, [100.0] * 3), ([1.0, 2.0, 50.0], [1.0, 2.0, 50.0])):
        model = small_model(measurement_scales=[2.0, 4.0, 10.0], measurement_input_scales=input_scales)
        policy = model.policy
        joint = policy._joint(obs)
        measurement_part = joint[:, -2 * SMALL_NET["goal_arch"][0] : -SMALL_NET["goal_arch"][0]]
        reference = policy.measurement_net(obs["measurements"] / th.tensor(expected))
        th.testing.assert_close(measurement_part, reference)
        assert policy.measurement_input_scales == expected
    # Saved and loaded with the model
    assert model.policy._get_constructor_parameters()["measurement_input_scales"] == [1.0, 2.0, 50.0]


def test_goal_direction_input_ignores_the_goals_length(tmp_path):
    """With goal_direction_input the goal module reads goal / |goal|: predictions are the same for 3 x goal."""
    obs = {key: th.as_tensor(value) for key, value in random_observations(4).items()}
    longer = {**obs, "goal": 3.0 * obs["goal"]}
    for direction_input in (False, True):
        model = small_model(policy_kwargs={**SMALL_NET, "goal_direction_input": direction_input})
        with th.no_grad():
            same = th.allclose(model.policy(obs), model.policy(longer), atol=1e-6)
        assert same == direction_input
    # The zero goal stays a zero input (no division by zero)
    zero = {**obs, "goal": th.zeros_like(obs["goal"])}
    assert th.isfinite(model.policy(zero)).all()
    model.save(tmp_path / "model")
    assert DFP.load(tmp_path / "model").policy.goal_direction_input


def test_step_learning_rate_is_logged_and_decays(tmp_path):
    model = small_model(learning_rate=1e-3, train_freq=1)
    model.set_logger(configure(str(tmp_path), ["csv"]))
    model.learn(400, log_interval=1)
    log = pd.read_csv(tmp_path / "progress.csv")
    assert {"train/loss", "rollout/exploration_rate", "train/learning_rate"} <= set(log.columns)
    assert log["train/learning_rate"].dropna().iloc[-1] == pytest.approx(2e-4)
    assert log["rollout/exploration_rate"].dropna().is_monotonic_decreasing
    schedule = StepSchedule(1.0, 0.2, 0.5)
    assert (schedule(1.0), schedule(0.51), schedule(0.5), schedule(0.0)) == (1.0, 1.0, 0.2, 0.2)


def test_save_load_round_trip(tmp_path):
    model = small_model(measurement_scales=[1.0, 1.0, 5.0], future_steps=(1, 3, 9), temporal_coefficients=(0, 1, 1))
    model.learn(300)
    model.save(tmp_path / "dfp")
    loaded = DFP.load(tmp_path / "dfp", env=corridor_env())
    obs = random_observations(8)
    np.testing.assert_array_equal(loaded.predict_future(obs), model.predict_future(obs))
    np.testing.assert_array_equal(loaded.predict(obs, deterministic=True)[0], model.predict(obs, deterministic=True)[0])
    assert list(loaded.future_steps) == [1, 3, 9]
    assert loaded.policy.temporal_coefficients == [0.0, 1.0, 1.0]
    # It learns on, with a replay buffer saved apart
    model.save_replay_buffer(tmp_path / "buffer")
    loaded.load_replay_buffer(tmp_path / "buffer")
    assert loaded.replay_buffer.size() == model.replay_buffer.size()
    loaded.set_env(corridor_env(goal=(0.0, 1.0, 0.0)))
    loaded.learn(200, reset_num_timesteps=False)
    assert loaded.num_timesteps >= 500


def test_a_loaded_replay_buffer_samples_what_the_model_needs(tmp_path):
    without = small_model()
    without.learn(200)
    # A buffer pickled before later_steps existed
    del without.replay_buffer.later_steps
    without.save_replay_buffer(tmp_path / "buffer")
    bootstrapped = small_model(bootstrapped_target_weight=0.5)
    bootstrapped.load_replay_buffer(tmp_path / "buffer")
    assert bootstrapped.replay_buffer.later_steps == (1, 2, 4, 8, 16)
    bootstrapped.learn(100, reset_num_timesteps=False)
    plain = small_model()
    plain.load_replay_buffer(tmp_path / "buffer")
    assert plain.replay_buffer.sample(4).later_observations is None


def test_event_replay_is_the_models_choice_and_needs_recorded_changes(tmp_path):
    model = small_model(event_replay_fraction=0.5)
    model.learn(200)
    assert model.replay_buffer.event_replay_fraction == 0.5
    # The corridor's counters change: their changes were recorded, row by row
    assert model.replay_buffer.measurement_changes[:, : model.replay_buffer.size()].any()
    model.save_replay_buffer(tmp_path / "with_changes")
    plain = small_model()
    plain.learn(200)
    plain.save_replay_buffer(tmp_path / "without_changes")
    with pytest.raises(ValueError, match="this one has no records"):
        small_model(event_replay_fraction=0.5).load_replay_buffer(tmp_path / "without_changes")
    uniform = small_model()
    uniform.load_replay_buffer(tmp_path / "with_changes")
    assert uniform.replay_buffer.event_replay_fraction == 0.0
    # Sampled uniformly, it still records the changes of its new rows, for a later model that replays them
    uniform.learn(200, reset_num_timesteps=False)
    assert uniform.replay_buffer.measurement_changes[:, 200:400].any()
    again = small_model(event_replay_fraction=0.25)
    again.load_replay_buffer(tmp_path / "with_changes")
    again.learn(100, reset_num_timesteps=False)
    assert again.replay_buffer.event_replay_fraction == 0.25
    # A buffer saved before the change index keeps no records: refused for the event replay, fine without it
    del model.replay_buffer.change_positions
    model.save_replay_buffer(tmp_path / "before_the_index")
    with pytest.raises(ValueError, match="this one has no records"):
        small_model(event_replay_fraction=0.5).load_replay_buffer(tmp_path / "before_the_index")
    older = small_model()
    older.load_replay_buffer(tmp_path / "before_the_index")
    older.learn(100, reset_num_timesteps=False)
    assert not older.replay_buffer.records_changes


def test_weight_averaging_acts_with_the_moving_average_of_the_trained_weights(tmp_path):
    # (a large learning rate, so that one step moves the weights far beyond the float tolerance)
    model = small_model(weight_averaging_tau=0.25, learning_starts=0, train_freq=1, learning_rate=0.05)
    # Before any gradient step the trained weights act
    assert model.acting_policy is model.policy
    model.learn(1)
    first = [parameter.detach().clone() for parameter in model.policy.parameters()]
    model.learn(1, reset_num_timesteps=False)
    # The first update copies the trained weights; each later one moves a quarter of the way to them
    for start, new, averaged in zip(first, model.policy.parameters(), model.acting_policy.parameters(), strict=True):
        th.testing.assert_close(averaged, 0.75 * start + 0.25 * new.detach())
    assert not all(th.allclose(start, new) for start, new in zip(first, model.policy.parameters(), strict=True))
    assert model.acting_policy is not model.policy
    # predict() and predict_future() use the average, collecting the trained weights
    obs = random_observations(16)
    averaged_obs, _ = model.acting_policy.obs_to_tensor(obs)
    with th.no_grad():
        averaged_predictions = model.acting_policy(averaged_obs) * model.policy.scales
    np.testing.assert_allclose(model.predict_future(obs), averaged_predictions.numpy(), rtol=1e-6)
    assert not np.allclose(model.predict_future(obs), model._in_measurement_units(obs, model.policy))
    model.exploration_rate = 0.0
    model._last_obs = {key: np.asarray(value) for key, value in obs.items()}
    model.num_timesteps = model.learning_starts
    with th.no_grad():
        trained_actions = model.policy._predict(model.policy.obs_to_tensor(obs)[0]).numpy()
    np.testing.assert_array_equal(model._sample_action(0, n_envs=16)[0], trained_actions)
    # Saved and loaded with the average; loaded without it, the trained weights act
    model.save(tmp_path / "averaged")
    loaded = DFP.load(tmp_path / "averaged")
    np.testing.assert_array_equal(loaded.predict_future(obs), model.predict_future(obs))
    plain = DFP.load(tmp_path / "averaged", weight_averaging_tau=1.0)
    assert plain.averaged_policy is None
    np.testing.assert_array_equal(plain.predict_future(obs), model._in_measurement_units(obs, model.policy))
    # A model saved without the average starts one from its loaded weights
    plain.save(tmp_path / "plain")
    restarted = DFP.load(tmp_path / "plain", env=corridor_env(), weight_averaging_tau=0.5)
    assert restarted.acting_policy is restarted.policy
    restarted.learn(restarted.train_freq.frequency, reset_num_timesteps=False)
    for trained_parameter, averaged in zip(restarted.policy.parameters(), restarted.acting_policy.parameters(), strict=True):
        th.testing.assert_close(averaged, trained_parameter.detach())


def test_collection_acts_as_predict_does():
    # learn()'s acting path skips predict()'s checks and copies: the same actions for the same observations
    model = small_model(env=make_vec_env(corridor_env, n_envs=4))
    model._last_obs = {key: np.asarray(value) for key, value in random_observations(4).items()}
    model.num_timesteps = model.learning_starts
    for exploration_rate in (0.0, 0.5):
        model.exploration_rate = exploration_rate
        np.random.seed(0)
        expected = model.predict(model._last_obs)[0]
        np.random.seed(0)
        actions, buffer_actions = model._sample_action(model.learning_starts, n_envs=4)
        np.testing.assert_array_equal(actions, expected)
        np.testing.assert_array_equal(buffer_actions, expected)


def test_temporally_extended_exploration_holds_random_actions(tmp_path):
    model = small_model(env=make_vec_env(corridor_env, n_envs=2), exploration_duration=8, seed=0)
    model._setup_learn(1000)
    model.num_timesteps = model.learning_starts
    # The policy's action is constant here: the steps that take another one are random
    model.exploration_rate = 0.0
    greedy = model._sample_action(model.learning_starts, n_envs=2)[0]
    model.exploration_rate = 0.3
    durations, random_steps = [], 0
    for _ in range(4000):
        held_before = model._held_steps.copy()
        actions = model._sample_action(model.learning_starts, n_envs=2)[0]
        started = (held_before == 0) & (model._held_steps > 0)
        # A hold of n steps leaves n - 1 to go; the envs holding one take its action
        durations.extend(model._held_steps[started] + 1)
        holding = (held_before > 0) | started
        np.testing.assert_array_equal(actions[holding], model._held_actions[holding])
        random_steps += int(np.sum(actions != greedy))
    counts = np.bincount(durations, minlength=9)
    assert max(durations) == 8
    # P(n) ~ 1 / n^2: twice as many holds of 2 steps as of 3 (9 / 4), of 2 as of 4 (16 / 4)
    assert 1.7 < counts[2] / counts[3] < 2.9
    assert 3.0 < counts[2] / counts[4] < 5.5
    # More steps are random than with one-step epsilon-greedy at the same rate (0.3 x 2 / 3 = 0.2):
    # holds of 1.78 steps on average start at 30% of the free steps, 43% of the steps held, 2 / 3 of them not greedy
    assert 0.25 < random_steps / 8000 < 0.33

    # An episode's end drops the held action
    model._held_steps[:] = 5
    model._store_transition(model.replay_buffer, greedy, model._last_obs, np.zeros(2), np.array([True, False]), [{}, {}])
    np.testing.assert_array_equal(model._held_steps, [0, 5])

    # A saved model holds nothing: a loaded one starts without held actions, for its own envs
    model.save(tmp_path / "model")
    loaded = DFP.load(tmp_path / "model", env=make_vec_env(corridor_env, n_envs=3))
    assert loaded.exploration_duration == 8 and len(loaded._held_steps) == 0
    loaded.learn(200, reset_num_timesteps=False)
    assert len(loaded._held_steps) == 3


def test_exploration_duration_is_checked():
    with pytest.raises(ValueError, match="exploration_duration"):
        small_model(exploration_duration=0)


def test_stored_transitions_are_those_sb3_would_store():
    # DFP copies only the next measurements; the buffer then holds what SB3's own method stores
    env = DummyVecEnv([lambda: corridor_env(max_steps=5), lambda: corridor_env(max_steps=7)])
    model = small_model(env=env)
    ours, theirs = (type(model.replay_buffer)(100, env.observation_space, env.action_space, n_envs=2) for _ in range(2))
    obs = env.reset()
    for _ in range(23):
        actions = np.random.randint(3, size=2)
        next_obs, rewards, dones, infos = env.step(actions)
        model._last_obs = obs
        DFP._store_transition(model, ours, actions, next_obs, rewards, dones, infos)
        assert model._last_obs is next_obs
        model._last_obs = obs
        super(DFP, model)._store_transition(theirs, actions, next_obs, rewards, dones, infos)
        obs = next_obs
    assert ours.pos == theirs.pos == 23 and ours.dones.sum() == 4 + 3  # ends of different lengths per env
    for key in ours.observations:
        np.testing.assert_array_equal(ours.observations[key][:23], theirs.observations[key][:23])
    np.testing.assert_array_equal(ours.next_observations["measurements"], theirs.next_observations["measurements"])
    np.testing.assert_array_equal(ours.rows_to_episode_end, theirs.rows_to_episode_end)


def test_same_seed_same_run():
    def run(seed):
        model = small_model(seed=seed, train_freq=1)
        model.learn(300)
        return th.cat([p.flatten() for p in model.policy.parameters()])

    th.testing.assert_close(run(3), run(3), rtol=0, atol=0)
    assert not th.allclose(run(3), run(4))


@pytest.mark.parametrize("vec_env_cls", [DummyVecEnv, SubprocVecEnv])
def test_multi_env(vec_env_cls):
    env = make_vec_env(corridor_env, n_envs=2, vec_env_cls=vec_env_cls)
    model = small_model(env=env, train_freq=2)
    model.learn(300)
    assert model.replay_buffer.n_envs == 2
    assert model.replay_buffer.size() == 150
    env.close()


def test_tensorboard_and_progress_bar(tmp_path):
    model = small_model(tensorboard_log=str(tmp_path))
    model.learn(200, progress_bar=True)
    assert list(tmp_path.glob("DFP_1/events.out.tfevents.*"))


def test_plain_env_uses_cumulative_reward():
    with pytest.warns(UserWarning, match="cumulative reward"):
        model = DFP("MlpPolicy", "CartPole-v1", learning_starts=50, policy_kwargs=SMALL_NET)
    assert model.observation_space["measurements"].shape == (1,)
    obs = model.env.reset()
    np.testing.assert_array_equal(obs["goal"], [[1.0]])
    model.learn(200)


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


class NaNMeasurement(gym.Wrapper):
    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        obs["measurements"] = np.full_like(obs["measurements"], np.nan)
        return obs, reward, terminated, truncated, info


@pytest.mark.parametrize(
    "make_model, message",
    [
        (
            lambda: DFP("MultiInputPolicy", _dict_env_without_measurements()),
            "'measurements' entry",
        ),
        (lambda: DFP("MlpPolicy", _goal_mismatch_env()), "one goal weight per measurement"),
        (lambda: DFP("MlpPolicy", corridor_env(), temporal_coefficients=(1.0, 1.0)), "one per future step"),
        (lambda: DFP("MlpPolicy", corridor_env(), future_steps=(1, 4, 2)), "strictly increasing"),
        (lambda: DFP("MlpPolicy", corridor_env(), future_steps=(0, 1)), "future_steps must be an integer >= 1"),
        (lambda: DFP("MlpPolicy", corridor_env(), measurement_scales=[1.0]), "measurement_scales"),
        (
            lambda: DFP("MlpPolicy", corridor_env(), measurement_input_scales=[1.0, 0.0, 1.0]),
            "measurement_input_scales must be positive",
        ),
        (lambda: DFP("MlpPolicy", corridor_env(), measurement_input_scales=[1.0, np.inf, 1.0]), "3 finite numbers"),
        (lambda: DFP("MlpPolicy", corridor_env(), measurement_scales=[1.0, np.nan, 1.0]), "3 finite numbers"),
        (lambda: DFP("MlpPolicy", corridor_env(), measurement_scales="123"), "3 finite numbers"),
        (lambda: DFP("MlpPolicy", corridor_env(), exploration_final_eps=1.5), "exploration_final_eps"),
        (lambda: DFP("MlpPolicy", corridor_env(), learning_rate=-1e-3), r"learning_rate must be in \[0.0"),
        (
            lambda: DFP("MlpPolicy", corridor_env(), policy_kwargs=dict(n_future_steps=3)),
            "Pass n_future_steps to the algorithm itself",
        ),
        (lambda: MeasurementWrapper(TwoGoalCorridor(), corridor_measurements, n_measurements=3, goal=[1, 0]), "one weight"),
        (
            lambda: MeasurementWrapper(TwoGoalCorridor(), corridor_measurements, n_measurements=3, goal_space="neg"),
            "goal_space",
        ),
        (lambda: small_model(env=NaNMeasurement(corridor_env())).learn(10), "non-finite measurement"),
        (lambda: small_model(bootstrapped_target_weight=0.5, future_steps=(1, 3)), "sum of two offsets"),
        (lambda: small_model(bootstrapped_target_weight=1.5), "bootstrapped_target_weight must be in"),
        (lambda: small_model(event_replay_fraction=-0.1), "event_replay_fraction must be in"),
        (lambda: small_model(weight_averaging_tau=0.0), r"weight_averaging_tau \(1 for no averaging\) must be in"),
        (
            lambda: small_model(replay_buffer_kwargs=dict(event_replay_fraction=0.5)),
            "Pass event_replay_fraction to the algorithm itself",
        ),
    ],
)
def test_bad_input_is_a_clear_value_error(make_model, message):
    with pytest.raises(ValueError, match=message):
        make_model()


def _dict_env_without_measurements() -> gym.Env:
    env = gym.make("CartPole-v1")
    return gym.wrappers.TransformObservation(env, lambda obs: {"state": obs}, spaces.Dict({"state": env.observation_space}))


def _goal_mismatch_env() -> gym.Env:
    env = corridor_env()
    env.observation_space = spaces.Dict(
        {**env.observation_space.spaces, "goal": spaces.Box(-np.inf, np.inf, shape=(2,), dtype=np.float32)}
    )
    return env


@pytest.mark.slow
def test_learns_two_goals_and_follows_a_goal_switched_at_test_time():
    # The corridor of the goal-following issue: 4 steps from the middle to either end, 60 steps,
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


def test_bootstrap_splits_take_the_longest_first_part():
    assert bootstrap_splits((1, 2, 4, 8, 16, 32)) == ((1, 0, 0), (2, 1, 1), (3, 2, 2), (4, 3, 3), (5, 4, 4))
    # 4 = 3 + 1 (not 1 + 3); 10 is no sum of two offsets
    assert bootstrap_splits((1, 3, 4, 10)) == ((2, 1, 0),)
    assert bootstrap_splits((2, 3)) == ()


def test_bootstrapped_targets_mix_in_the_greedy_prediction_where_the_later_state_is_known():
    weight = 0.25
    model = small_model(bootstrapped_target_weight=weight, measurement_scales=[2.0, 1.0, 4.0], seed=0)
    model.learn(300)
    assert model.replay_buffer.later_steps == (1, 2, 4, 8, 16)
    samples = model.replay_buffer.sample(32)
    targets = model._targets(samples).numpy()
    monte_carlo = samples.targets.numpy()
    n_bootstrapped = 0
    for row in range(32):
        for offset in range(6):
            if offset == 0 or not samples.later_mask[row, offset - 1]:
                # The one-step offset has no split, and past the episode's end the Monte Carlo target is kept
                np.testing.assert_array_equal(targets[row, offset], monte_carlo[row, offset])
                continue
            # As a batch of one (the buffer stores the corridor's Discrete index as one number)
            later = {key: value[row, offset - 1].numpy()[None] for key, value in samples.later_observations.items()}
            later["observation"] = later["observation"][:, 0]
            greedy = model.predict(later, deterministic=True)[0][0]
            # offset k = 2^offset splits into k / 2 steps observed, then the greedy action's k / 2 predicted
            bootstrapped = monte_carlo[row, offset - 1] + model.predict_future(later)[0, greedy, offset - 1]
            expected = (1 - weight) * monte_carlo[row, offset] + weight * bootstrapped
            np.testing.assert_allclose(targets[row, offset], expected, rtol=1e-4, atol=1e-5)
            n_bootstrapped += 1
    assert n_bootstrapped > 32


def test_no_bootstrap_by_default():
    model = small_model()
    model.learn(100)
    samples = model.replay_buffer.sample(8)
    assert samples.later_observations is None
    assert model._targets(samples) is samples.targets


@pytest.mark.parametrize("n_members", [1, 3])
def test_loss_is_the_mse_of_the_taken_action_over_unmasked_targets(n_members):
    model = small_model(measurement_scales=[2.0, 1.0, 4.0])
    rng = np.random.default_rng(0)
    batch, n_actions, n_steps, n_measurements = 8, 3, 6, 3
    predictions = th.as_tensor(rng.normal(size=(batch, n_members, n_actions, n_steps, n_measurements)), dtype=th.float32)
    actions = th.as_tensor(rng.integers(0, n_actions, size=(batch, 1)))
    targets = th.as_tensor(rng.normal(size=(batch, 1, n_steps, n_measurements)), dtype=th.float32)
    mask = th.as_tensor(rng.random((batch, 1, n_steps)) < 0.7)
    scales = np.array([2.0, 1.0, 4.0])
    total = 0.0
    for member in range(n_members):
        errors = []
        for b in range(batch):
            for k in range(n_steps):
                if mask[b, 0, k]:
                    scaled_target = targets[b, 0, k].numpy() / scales
                    errors += list((predictions[b, member, actions[b, 0], k].numpy() - scaled_target) ** 2)
        total += np.mean(errors)
    # The predictions of the actions taken, with the copies' dimension only where there are several
    taken = predictions[th.arange(batch), :, actions[:, 0]]
    if n_members == 1:
        taken, targets, mask = taken[:, 0], targets[:, 0], mask[:, 0]
    loss = model._masked_mse(taken, targets, mask)
    assert loss.item() == pytest.approx(total, rel=1e-5)
