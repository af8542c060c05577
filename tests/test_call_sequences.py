"""
Every sequence of the calls an SB3 user makes keeps the targets true: a stateful property test.

The env is its own record: its observation names the env instance, the episode and the step, and
its measurements are a function of those, so that the true change of the measurements between any
two steps of a real episode is known whoever stepped the env (the model, an evaluation, a user).
After every call, each target the buffer computes for each stored row must be that change (or be
masked), and ``predict`` must act for the goal it is given.

``CALL_SEQUENCES_EXAMPLES`` and ``CALL_SEQUENCES_STEPS`` set the number of sequences and the calls
in each (``make call-sequences`` runs many, longer ones).
"""

import itertools
import os
import tempfile
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces
from hypothesis import HealthCheck, settings
from hypothesis import strategies as st
from hypothesis.stateful import RuleBasedStateMachine, initialize, invariant, rule
from stable_baselines3.common.callbacks import EvalCallback
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

from sb3_dfp import DFP, EnsembleDFP, EnvCallCounter, MeasurementWrapper, set_goal
from sb3_dfp.common.policies import goal_objective

N_EXAMPLES = int(os.environ.get("CALL_SEQUENCES_EXAMPLES", "20"))
N_STEPS = int(os.environ.get("CALL_SEQUENCES_STEPS", "8"))
# A level at which float32 has no digit left for the steps' changes of 0.1
LEVEL = 1e7
_instances = itertools.count(1)


class LedgerEnv(gym.Env):
    """Observes (instance, episode, step); episodes of 3 to 13 steps, which terminate or are truncated by episode."""

    observation_space = spaces.Box(0.0, 1e6, shape=(3,), dtype=np.float32)
    action_space = spaces.Discrete(2)

    def __init__(self) -> None:
        self.instance = next(_instances) * 1000 + os.getpid() % 1000
        self.episode = -1
        self.step_count = 0

    def _observation(self) -> np.ndarray:
        return np.array([self.instance, self.episode, self.step_count], dtype=np.float32)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        self.episode += 1
        self.step_count = 0
        return self._observation(), {}

    def step(self, action: int) -> tuple[np.ndarray, float, bool, bool, dict]:
        self.step_count += 1
        ended = self.step_count >= episode_length(self.instance, self.episode)
        terminated = ended and terminates(self.instance, self.episode)
        return self._observation(), float(action), terminated, ended and not terminated, {}


def episode_length(instance: float, episode: float) -> int:
    return 3 + int(7 * episode + instance) % 11


def terminates(instance: float, episode: float) -> bool:
    return int(episode + instance) % 2 == 0


def ledger_measurements(observation: np.ndarray, reward: float = 0.0, info: dict | None = None) -> np.ndarray:
    """A high level that grows by 0.1 a step, and a counter that falls in every third episode."""
    instance, episode, step = (float(value) for value in observation)
    direction = -1.0 if int(episode) % 3 == 0 else 1.0
    return np.array([LEVEL + 0.1 * step, instance + 10.0 * episode + direction * step])


def ledger_env() -> gym.Env:
    return MeasurementWrapper(LedgerEnv(), ledger_measurements, n_measurements=2, goal_space="pos-neg")


def true_targets(observation: np.ndarray, future_steps: tuple[int, ...]) -> tuple[np.ndarray, np.ndarray]:
    """The true changes at each offset from a stored observation, and whether each is known (not past a truncation)."""
    instance, episode, step = observation
    length = episode_length(instance, episode)
    last = length if terminates(instance, episode) else None
    now = ledger_measurements(observation)
    changes, known = [], []
    for offset in future_steps:
        later = step + offset
        if later > length and last is None:
            changes.append(np.zeros(2))
            known.append(False)
            continue
        changes.append(ledger_measurements(np.array([instance, episode, min(later, length)])) - now)
        known.append(True)
    return np.array(changes), np.array(known)


def check_every_stored_target(model: DFP) -> None:
    """Each target the buffer computes for each of its rows is the true change, or masked."""
    buffer = model.replay_buffer
    if buffer is None or buffer.size() == 0:
        return
    rows, env_indices = np.divmod(np.arange(buffer.size() * buffer.n_envs), buffer.n_envs)
    samples = buffer._get_samples(rows, env_indices, *buffer._find_episode_end(rows, env_indices))
    targets, masks = samples.targets.numpy(), samples.target_mask.numpy()
    observations = samples.observations["observation"].numpy()
    for observation, target, mask in zip(observations, targets, masks, strict=True):
        expected, known = true_targets(observation, model.future_steps)
        assert not (mask & ~known).any(), f"a target past a truncation is unmasked at {observation}"
        np.testing.assert_allclose(target[mask], expected[mask], rtol=0, atol=1e-3, err_msg=f"row {observation}")


INDEX_FORMS = st.sampled_from(["none", "int", "numpy int", "list", "array", "empty array", "range"])


def index_form(form: str, n_envs: int) -> Any:
    return {
        "none": None,
        "int": n_envs - 1,
        "numpy int": np.int64(0),
        "list": list(range(n_envs)),
        "array": np.flatnonzero(np.ones(n_envs)),
        "empty array": np.flatnonzero(np.zeros(n_envs)),
        "range": range(n_envs),
    }[form]


class CallSequences(RuleBasedStateMachine):
    def __init__(self) -> None:
        super().__init__()
        self.folder = Path(tempfile.mkdtemp())
        self.envs: list[Any] = []

    def make_env(self) -> Any:
        env = make_vec_env(ledger_env, n_envs=self.n_envs, vec_env_cls=self.vec_env_cls, **self.vec_env_kwargs)
        self.envs.append(env)
        return env

    @property
    def training_env_started(self) -> bool:
        """Whether the training env was reset (SB3's envs refuse a step before)."""
        return self.model.get_env() is not self.envs[-1] or self.model._last_obs is not None

    @initialize(
        algorithm=st.sampled_from([DFP, EnsembleDFP]),
        n_envs=st.sampled_from([1, 2]),
        subprocesses=st.booleans(),
        seed=st.integers(0, 3),
    )
    def make_model(self, algorithm: type[DFP], n_envs: int, subprocesses: bool, seed: int) -> None:
        self.n_envs = n_envs
        self.vec_env_cls = SubprocVecEnv if subprocesses else DummyVecEnv
        self.vec_env_kwargs = dict(vec_env_kwargs=dict(start_method="fork")) if subprocesses else {}
        small_net = dict(measurement_arch=[8], goal_arch=[8], perception_arch=[8], stream_arch=[8])
        self.model = algorithm(
            "MlpPolicy",
            self.make_env(),
            buffer_size=60 * n_envs,  # (it wraps around within a sequence)
            learning_starts=10,
            batch_size=8,
            measurement_scales=[1.0, 10.0],
            policy_kwargs=small_net,
            seed=seed,
        )
        self.saved = False

    @rule(steps=st.integers(1, 60), continued=st.booleans())
    def learn(self, steps: int, continued: bool) -> None:
        self.model.learn(steps, reset_num_timesteps=not continued)

    @rule(episodes=st.integers(1, 2))
    def evaluate_on_the_training_env(self, episodes: int) -> None:
        evaluate_policy(self.model, self.model.get_env(), n_eval_episodes=episodes)

    @rule(steps=st.integers(10, 50), own_env=st.booleans())
    def learn_with_an_eval_callback(self, steps: int, own_env: bool) -> None:
        eval_env = self.make_env() if own_env else self.model.get_env()
        callback = EvalCallback(eval_env, eval_freq=5, n_eval_episodes=1, verbose=0)
        self.model.learn(steps, callback=callback, reset_num_timesteps=False)

    @rule(reset=st.booleans(), steps=st.integers(0, 5))
    def step_the_training_env_by_hand(self, reset: bool, steps: int) -> None:
        env = self.model.get_env()
        if reset or not self.training_env_started:
            env.reset()
        for _ in range(steps):
            env.step(np.random.randint(2, size=self.n_envs))

    # A goal weighing no measurement (all zero in float32) is refused, so the sequences use the others
    @rule(
        goal=st.lists(st.floats(-1.0, 1.0), min_size=2, max_size=2).filter(lambda goal: np.float32(goal).any()),
        form=INDEX_FORMS,
    )
    def set_a_goal(self, goal: list[float], form: str) -> None:
        set_goal(self.model.get_env(), goal, indices=index_form(form, self.n_envs))

    @rule(with_buffer=st.booleans())
    def save_and_load(self, with_buffer: bool) -> None:
        path = self.folder / "model.zip"
        self.model.save(path)
        self.saved = True
        if with_buffer:
            self.model.save_replay_buffer(self.folder / "buffer.pkl")
        self.model = type(self.model).load(path, env=self.model.get_env())
        if with_buffer:
            self.model.load_replay_buffer(self.folder / "buffer.pkl")

    @rule()
    def set_a_new_env(self) -> None:
        self.model.set_env(self.make_env())

    @rule()
    def set_saved_parameters(self) -> None:
        if self.saved:
            self.model.set_parameters(self.folder / "model.zip")

    @invariant()
    def targets_are_true_changes(self) -> None:
        check_every_stored_target(self.model)

    @invariant()
    def predict_acts_for_the_goal(self) -> None:
        observation = {
            "measurements": np.array([[LEVEL, 5.0], [LEVEL + 1.0, -3.0]]),
            "goal": np.array([[1.0, -1.0], [-0.5, 1.0]], dtype=np.float32),
            "observation": np.array([[1001, 2, 3], [1001, 4, 0]], dtype=np.float32),
        }
        saved_rate, self.model.exploration_rate = self.model.exploration_rate, 0.0
        try:
            greedy = self.model.predict(observation, deterministic=True)[0]
            default = self.model.predict(observation)[0]
        finally:
            self.model.exploration_rate = saved_rate
        np.testing.assert_array_equal(default, greedy)
        predictions = self.model.predict_future(observation)
        import torch as th

        objective = goal_objective(
            th.as_tensor(predictions / np.asarray(self.model.measurement_scales)),
            th.as_tensor(observation["goal"]),
            self.model.policy.temporal_coefficients.double(),
        ).numpy()
        ranked = np.sort(objective, axis=1)
        clear = ranked[:, -1] - ranked[:, -2] > 1e-4 * np.abs(ranked).max()
        np.testing.assert_array_equal(greedy[clear], objective.argmax(axis=1)[clear])

    def teardown(self) -> None:
        for env in self.envs:
            env.close()


CallSequences.TestCase.settings = settings(
    max_examples=N_EXAMPLES,
    stateful_step_count=N_STEPS,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow],
)
test_call_sequences = CallSequences.TestCase


def small_ledger_model(algorithm: type[DFP] = DFP, n_envs: int = 1) -> DFP:
    small_net = dict(measurement_arch=[8], goal_arch=[8], perception_arch=[8], stream_arch=[8])
    env = make_vec_env(ledger_env, n_envs=n_envs)
    return algorithm("MlpPolicy", env, learning_starts=10, batch_size=8, policy_kwargs=small_net, seed=0)


def test_evaluating_on_the_training_env_between_learn_calls_joins_no_episodes():
    # SB3's own first example evaluates on model.get_env()
    model = small_ledger_model()
    model.learn(100)
    evaluate_policy(model, model.get_env(), n_eval_episodes=2)
    model.learn(100, reset_num_timesteps=False)
    check_every_stored_target(model)


def test_an_eval_callback_on_the_training_env_joins_no_episodes():
    model = small_ledger_model(EnsembleDFP, n_envs=2)
    model.learn(200, callback=EvalCallback(model.get_env(), eval_freq=15, n_eval_episodes=1, verbose=0))
    check_every_stored_target(model)
    # (what the check reads: stored episodes ended where the evaluations moved the env)
    assert model.replay_buffer.timeouts[: model.replay_buffer.pos].sum() > 0


class OwnMeasurements(gym.Env):
    """An env that gives its own measurements (a step counter) and goal, without MeasurementWrapper."""

    observation_space = spaces.Dict({"measurements": spaces.Box(-np.inf, np.inf, (1,)), "goal": spaces.Box(-1.0, 1.0, (1,))})
    action_space = spaces.Discrete(2)

    def _observation(self) -> dict[str, np.ndarray]:
        return {"measurements": np.array([self.steps], np.float32), "goal": np.ones(1, np.float32)}

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[dict, dict]:
        self.steps = 0
        return self._observation(), {}

    def step(self, action: int) -> tuple[dict, float, bool, bool, dict]:
        self.steps += 1
        return self._observation(), 1.0, self.steps >= 30, False, {}


def test_an_env_with_its_own_measurements_evaluated_between_learn_calls_joins_no_episodes():
    # DFP counts the calls of such an env itself (gymnasium env or VecEnv of them)
    for env in (OwnMeasurements(), make_vec_env(OwnMeasurements, n_envs=2)):
        model = DFP("MlpPolicy", env, learning_starts=10, future_steps=[1, 2], policy_kwargs=dict(stream_arch=[8]))
        model.learn(15)
        evaluate_policy(model, model.get_env(), n_eval_episodes=1)
        model.learn(15, reset_num_timesteps=False)
        samples = model.replay_buffer.sample(2000)
        changes = samples.targets[samples.target_mask.bool()].numpy()
        assert set(np.unique(changes).tolist()) <= {1.0, 2.0}


def test_an_eval_callback_on_the_vec_env_the_user_holds_joins_no_episodes():
    # The envs of a DummyVecEnv with their own measurements count their calls: the user's own VecEnv object,
    # evaluated as it is (below model.get_env()'s wrappers), is counted too
    env = DummyVecEnv([OwnMeasurements])
    model = DFP("MlpPolicy", env, learning_starts=10, future_steps=[1, 2], policy_kwargs=dict(stream_arch=[8]))
    model.learn(200, callback=EvalCallback(env, eval_freq=31, n_eval_episodes=1, verbose=0))
    samples = model.replay_buffer.sample(2000)
    assert set(np.unique(samples.targets[samples.target_mask.bool()].numpy()).tolist()) <= {1.0, 2.0}


def test_a_subprocess_vec_env_of_envs_with_their_own_measurements_counts_or_is_refused():
    # Its envs cannot be wrapped from the main process, and a counter above it misses a caller of the VecEnv itself
    make = dict(n_envs=2, vec_env_cls=SubprocVecEnv, vec_env_kwargs=dict(start_method="fork"))
    uncounted = make_vec_env(OwnMeasurements, **make)
    with pytest.raises(ValueError, match=r"wrap each env with\s+sb3_dfp.EnvCallCounter, e.g. make_vec_env"):
        DFP("MlpPolicy", uncounted)
    uncounted.close()
    env = make_vec_env(OwnMeasurements, wrapper_class=EnvCallCounter, **make)
    model = DFP("MlpPolicy", env, learning_starts=10, future_steps=[1, 2], policy_kwargs=dict(stream_arch=[8]))
    model.learn(100, callback=EvalCallback(env, eval_freq=17, n_eval_episodes=1, verbose=0))
    samples = model.replay_buffer.sample(2000)
    assert set(np.unique(samples.targets[samples.target_mask.bool()].numpy()).tolist()) <= {1.0, 2.0}
    env.close()


class PlainSteps(gym.Env):
    """Reward 1 a step, 10-step episodes, a plain observation: DFP's measurement is its return so far."""

    observation_space = spaces.Box(0.0, 100.0, (1,), np.float32)
    action_space = spaces.Discrete(2)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        self.steps = 0
        return np.zeros(1, np.float32), {}

    def step(self, action: int) -> tuple[np.ndarray, float, bool, bool, dict]:
        self.steps += 1
        return np.array([self.steps], np.float32), 1.0, self.steps >= 10, False, {}


def test_a_plain_vec_env_the_user_steps_between_learn_calls_joins_no_episodes():
    # The auto-wrapped return is counted inside the DummyVecEnv's envs: stepping the user's own object is seen
    env = DummyVecEnv([PlainSteps])
    with pytest.warns(UserWarning, match="cumulative reward"):
        model = DFP("MlpPolicy", env, learning_starts=20, future_steps=[1, 2, 4], policy_kwargs=dict(stream_arch=[8]))
    model.learn(100)
    for _ in range(5):
        env.step(np.array([0]))
    model.learn(100, reset_num_timesteps=False)
    samples = model.replay_buffer.sample(2000)
    steps = samples.observations["observation"][:, 0].numpy()
    for offset_index, offset in enumerate(model.future_steps):
        known = samples.target_mask[:, offset_index].bool().numpy()
        true_change = np.minimum(steps + offset, 10) - steps
        np.testing.assert_array_equal(samples.targets[known, offset_index, 0].numpy(), true_change[known])


class OwnLedger(LedgerEnv):
    """The ledger env giving its own measurements and goal (a Dict observation, without MeasurementWrapper)."""

    observation_space = spaces.Dict(
        {
            "measurements": spaces.Box(-np.inf, np.inf, (2,), np.float64),
            "goal": spaces.Box(-1.0, 1.0, (2,), np.float32),
            "observation": LedgerEnv.observation_space,
        }
    )

    def _observation(self) -> dict[str, np.ndarray]:
        observation = super()._observation()
        return {"measurements": ledger_measurements(observation), "goal": np.ones(2, np.float32), "observation": observation}


def test_a_single_env_the_user_steps_or_evaluates_between_learn_calls_joins_no_episodes():
    # The env object given to DFP (not a VecEnv): DFP's counter sits above it, and the calls that reach the
    # env past the counter are counted by the env itself
    small_net = dict(measurement_arch=[8], goal_arch=[8], perception_arch=[8], stream_arch=[8])
    env = OwnLedger()
    model = DFP("MlpPolicy", env, learning_starts=10, batch_size=8, policy_kwargs=small_net, seed=0)
    model.learn(60)
    evaluate_policy(model, env, n_eval_episodes=1)
    model.learn(60, reset_num_timesteps=False, callback=EvalCallback(env, eval_freq=7, n_eval_episodes=1, verbose=0))
    check_every_stored_target(model)
    # A plain env, measured by its return (reward 1 for action 1): every stored level is its own episode's
    env = LedgerEnv()
    with pytest.warns(UserWarning, match="cumulative reward"):
        model = DFP("MlpPolicy", env, learning_starts=10, batch_size=8, policy_kwargs=small_net, seed=0)
    model.learn(60)
    env.reset()
    env.step(0)
    model.learn(60, reset_num_timesteps=False)
    stored = slice(0, model.replay_buffer.pos)
    returns = model.replay_buffer.observations["measurements"][stored, 0, 0]
    steps = model.replay_buffer.observations["observation"][stored, 0, 2]
    assert (returns <= steps).all()  # (no level carried over from another episode)


class NoopStart(gym.Wrapper):
    """A step after each reset (as a no-op start does): two calls of the env per reset."""

    def reset(self, **kwargs: Any) -> tuple[Any, dict]:
        self.env.reset(**kwargs)
        return self.env.step(0)[0], {}


@pytest.mark.parametrize("outer", ["repeat", "noop start"])
def test_a_wrapper_above_the_measurement_wrapper_that_makes_several_calls_loses_no_transition(outer):
    def make() -> gym.Env:
        env = ledger_env()
        return gym.wrappers.RepeatAction(env, num_repeats=2) if outer == "repeat" else NoopStart(env)

    small_net = dict(measurement_arch=[8], goal_arch=[8], perception_arch=[8], stream_arch=[8])
    model = DFP("MlpPolicy", make_vec_env(make, n_envs=2), learning_starts=10, policy_kwargs=small_net, seed=0)
    model.learn(200)
    # DFP put its counter outermost: every step stored, the stored episodes ended only by the envs
    assert model.replay_buffer.size() * 2 == 200 and not model.replay_buffer.timeouts[: model.replay_buffer.pos].all()
    if outer == "noop start":
        check_every_stored_target(model)
    # In subprocesses DFP cannot put it there: refused at the first step, with the fix
    env = make_vec_env(make, n_envs=2, vec_env_cls=SubprocVecEnv, vec_env_kwargs=dict(start_method="fork"))
    model = DFP("MlpPolicy", env, learning_starts=10, policy_kwargs=small_net, seed=0)
    with pytest.raises(ValueError, match=r"[Mm]ake the counter the last\s+wrapper"):
        model.learn(20)
    env.close()


def test_a_plain_subprocess_vec_env_counts_its_envs_or_is_refused():
    make = dict(n_envs=2, vec_env_cls=SubprocVecEnv, vec_env_kwargs=dict(start_method="fork"))
    uncounted = make_vec_env(PlainSteps, **make)
    with pytest.warns(UserWarning, match="cumulative reward"), pytest.raises(ValueError, match="wrap each env with"):
        DFP("MlpPolicy", uncounted)
    uncounted.close()
    env = make_vec_env(PlainSteps, wrapper_class=EnvCallCounter, **make)
    with pytest.warns(UserWarning, match="cumulative reward"):
        model = DFP("MlpPolicy", env, learning_starts=20, future_steps=[1, 2], policy_kwargs=dict(stream_arch=[8]))
    model.learn(60)
    env.reset()  # the user's own SubprocVecEnv, stepped as it is
    env.step(np.zeros(2, dtype=np.int64))
    model.learn(60, reset_num_timesteps=False)
    samples = model.replay_buffer.sample(1000)
    assert set(np.unique(samples.targets[samples.target_mask.bool()].numpy()).tolist()) <= {1.0, 2.0}
    env.close()


def test_a_callback_that_stops_the_training_or_saves_the_buffer_sees_every_step_stored(tmp_path):
    from stable_baselines3.common.callbacks import CheckpointCallback, StopTrainingOnMaxEpisodes

    model = small_ledger_model(n_envs=2)
    model.learn(1000, callback=StopTrainingOnMaxEpisodes(2))  # (SB3 stops before it stores the step)
    assert model.replay_buffer.pos * 2 == model.num_timesteps
    model.learn(60, reset_num_timesteps=False, callback=CheckpointCallback(20, str(tmp_path), save_replay_buffer=True))
    assert model.replay_buffer.pos * 2 == model.num_timesteps
    check_every_stored_target(model)
    saved = sorted(tmp_path.glob("rl_model_*_steps.zip"))
    assert saved
    for path in saved:  # each checkpoint's buffer holds the step it was saved at
        checkpoint = DFP.load(path)
        checkpoint.load_replay_buffer(
            path.with_name(path.name.replace("rl_model_", "rl_model_replay_buffer_")).with_suffix(".pkl")
        )
        assert checkpoint.replay_buffer.pos * 2 == checkpoint.num_timesteps


class LargeReward(PlainSteps):
    """A reward of 1e7 + 0.1, then 0.1 a step, 20-step episodes: float32 holds neither the return nor the first reward."""

    def step(self, action: int) -> tuple[np.ndarray, float, bool, bool, dict]:
        self.steps += 1
        reward = LEVEL + 0.1 if self.steps == 1 else 0.1
        return np.array([self.steps], np.float32), reward, False, self.steps >= 20, {}


def test_the_return_of_a_vec_env_of_plain_envs_keeps_the_envs_own_rewards():
    # (SB3's VecEnvs keep their rewards as float32, which rounds 1e7 + 0.1 to 1e7)
    with pytest.warns(UserWarning, match="cumulative reward"):
        model = DFP("MlpPolicy", DummyVecEnv([LargeReward]), learning_starts=5, future_steps=[1, 2])
    model.learn(30)
    stored = slice(0, model.replay_buffer.pos)
    steps = model.replay_buffer.observations["observation"][stored, 0, 0].astype(np.float64)
    levels = model.replay_buffer.observations["measurements"][stored, 0, 0]
    np.testing.assert_allclose(levels, np.where(steps > 0, LEVEL + 0.1 * steps, 0.0), rtol=0, atol=1e-6)


def test_a_model_loaded_without_a_reset_trusts_no_step_from_before_the_load(tmp_path):
    # load(force_reset=False) keeps the saved last observation; the env may have moved on since
    model = small_ledger_model()
    env = model.get_env()
    model.learn(60)
    model.save(tmp_path / "model")
    model.save_replay_buffer(tmp_path / "buffer")
    evaluate_policy(model, env, n_eval_episodes=2)
    loaded = DFP.load(tmp_path / "model", env=env, force_reset=False)
    loaded.load_replay_buffer(tmp_path / "buffer")
    loaded.learn(40, reset_num_timesteps=False)
    check_every_stored_target(loaded)


def test_a_callback_that_moves_the_env_before_the_first_step_is_named():
    from stable_baselines3.common.callbacks import BaseCallback

    class ResetAtStart(BaseCallback):
        def _on_training_start(self) -> None:
            self.training_env.reset()

        def _on_step(self) -> bool:
            return True

    with pytest.raises(ValueError, match="a callback moved the training env before that step"):
        small_ledger_model().learn(20, callback=ResetAtStart())
