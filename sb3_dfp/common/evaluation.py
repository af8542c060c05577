"""
Playing a trained model under goals chosen at test time, and counting what each goal achieved:
the DFP counterpart of SB3's ``evaluate_policy``.
"""

from collections.abc import Sequence
from typing import NamedTuple, Protocol, runtime_checkable

import gymnasium as gym
import numpy as np
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.type_aliases import PolicyPredictor
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv, VecEnvWrapper, VecMonitor, is_vecenv_wrapped

from sb3_dfp.common.contract import MEASUREMENTS_KEY, check_goal, check_measurement_space
from sb3_dfp.common.parameters import as_int
from sb3_dfp.common.wrappers import set_goal


@runtime_checkable
class FuturePredictor(Protocol):
    """A model that predicts the measurements' changes for every action (DFP, EnsembleDFP)."""

    future_steps: Sequence[int]

    def predict_future(self, observation: dict[str, np.ndarray]) -> np.ndarray: ...


class EpisodePredictions(NamedTuple):
    """
    What the model predicted at every step of one episode, beside what the measurements then did.

    :param actions: the action taken at each step, shape (n_steps,)
    :param predicted_changes: the model's predicted change of every measurement at every offset,
        for every action (``predict_future``), shape (n_steps, n_actions, n_future_steps, n_measurements)
    :param actual_changes: what the measurements did, by :func:`actual_future_changes`, shape
        (n_steps, n_future_steps, n_measurements)
    """

    actions: np.ndarray
    predicted_changes: np.ndarray
    actual_changes: np.ndarray


class GoalEvaluation(NamedTuple):
    """
    The episodes :func:`~sb3_dfp.evaluate_goals` played under one goal, in the order of the
    VecEnv's envs, then of each env's episodes.

    :param goal: the goal, one weight per measurement
    :param episode_returns: each episode's return, shape (n_episodes,)
    :param episode_lengths: each episode's number of steps, shape (n_episodes,)
    :param measurement_changes: each episode's last measurements minus its first, shape (n_episodes, n_measurements)
    :param final_measurements: each episode's last measurements, shape (n_episodes, n_measurements)
    :param terminated: whether each episode terminated (False: a time limit cut it), shape (n_episodes,)
    :param episode_measurements: each episode's measurements from its first observation to its last,
        shape (n_steps + 1, n_measurements) each
    :param predictions: with ``return_predictions``, each episode's predictions; None otherwise
    """

    goal: np.ndarray
    episode_returns: np.ndarray
    episode_lengths: np.ndarray
    measurement_changes: np.ndarray
    final_measurements: np.ndarray
    terminated: np.ndarray
    episode_measurements: tuple[np.ndarray, ...]
    predictions: tuple[EpisodePredictions, ...] | None


def actual_future_changes(measurements: np.ndarray, future_steps: Sequence[int], terminated: bool = False) -> np.ndarray:
    """
    What the measurements of one episode did after each of its steps: ``m[t + k] - m[t]`` for
    every step t and offset k. Past the episode's end (``t + k > n_steps``) the change is unknown,
    NaN, unless the episode terminated: then the measurements stay at their last value, as in
    DFP's targets.

    :param measurements: the episode's measurements from its first observation to its last, shape
        (n_steps + 1, n_measurements)
    :param future_steps: the offsets k
    :param terminated: whether the episode terminated (False: a time limit cut it, its future is unknown)
    :return: shape (n_steps, len(future_steps), n_measurements)
    """
    measurements = np.asarray(measurements, dtype=np.float64)
    n_steps = len(measurements) - 1
    future_rows = np.arange(n_steps)[:, None] + np.asarray(future_steps, dtype=int)[None, :]
    changes = measurements[np.minimum(future_rows, n_steps)] - measurements[:n_steps, None, :]
    if not terminated:
        changes[future_rows > n_steps] = np.nan
    return changes


def _vec_env_layers(venv: VecEnv) -> list[VecEnv]:
    """The VecEnv and every VecEnv it wraps, outermost first."""
    layers = [venv]
    while isinstance(layers[-1], VecEnvWrapper):
        layers.append(layers[-1].venv)
    return layers


def _base_envs(env: gym.Env | VecEnv) -> list[gym.Env]:
    """The envs under every wrapper (``unwrapped``) of a gym env, or of a VecEnv's envs where it holds them (a DummyVecEnv)."""
    if isinstance(env, VecEnv):
        return [sub_env.unwrapped for sub_env in getattr(env.unwrapped, "envs", ())]
    return [env.unwrapped]


def _is_training_env(model: PolicyPredictor, env: gym.Env | VecEnv) -> bool:
    """Whether ``env`` plays any env the model trains on: its training env, a wrapper of it, what it wraps, its envs."""
    training_env = model.get_env() if isinstance(model, BaseAlgorithm) else None
    if training_env is None:
        return False
    if isinstance(env, VecEnv):
        training_layers = _vec_env_layers(training_env)
        if any(layer is training_layer for layer in _vec_env_layers(env) for training_layer in training_layers):
            return True
    # (the same envs under other wrappers, or in another DummyVecEnv)
    training_bases = {id(base) for base in _base_envs(training_env)}
    return any(id(base) in training_bases for base in _base_envs(env))


class _EpisodeRecord:
    """The episode an env is playing: what :class:`GoalEvaluation` and :class:`EpisodePredictions` keep of it."""

    def __init__(self, first_measurements: np.ndarray) -> None:
        self.measurements = [first_measurements]
        self.episode_return = 0.0
        self.length = 0
        self.terminated = False
        self.actions: list[int] = []
        self.predicted_changes: list[np.ndarray] = []


def evaluate_goals(
    model: PolicyPredictor,
    env: gym.Env | VecEnv,
    goals: Sequence[Sequence[float] | np.ndarray] | np.ndarray,
    n_eval_episodes: int = 10,
    deterministic: bool = True,
    seed: int | None = None,
    return_predictions: bool = False,
) -> list[GoalEvaluation]:
    """
    Play the model under each goal in turn, ``n_eval_episodes`` episodes per goal, and return what
    each episode achieved. Each goal is set on every env (:func:`~sb3_dfp.set_goal`) and the env is
    reset, so that every episode is played entirely under it; the env keeps the last goal. As in
    SB3's ``evaluate_policy``, the episodes are divided evenly among the VecEnv's envs beforehand
    (so that short episodes are not counted more often), and the returns and lengths are Monitor's
    when the env has a ``Monitor``, which then also decides where an episode ends.

    :param model: the model to play (a DFP or an EnsembleDFP, or anything with SB3's ``predict``)
    :param env: the env to play in, not the model's training env: a VecEnv, or a gymnasium env (put
        in a ``DummyVecEnv``), with DFP's measurements and goal
    :param goals: the goals, each one weight per measurement
    :param n_eval_episodes: the episodes played under each goal
    :param deterministic: whether the model acts greedily
    :param seed: if given, the env is seeded with it before each goal (env i with ``seed + i``), so
        that every goal's episodes start from the same states
    :param return_predictions: also record what the model predicted at every step (needs
        ``predict_future``: a DFP or an EnsembleDFP)
    :return: one :class:`~sb3_dfp.common.evaluation.GoalEvaluation` per goal, in the order of ``goals``
    """
    if _is_training_env(model, env):
        raise ValueError(
            "evaluate_goals was given the model's own training env: setting goals on it would change the goals "
            "the model trains with. Give it a separate env made the same way, e.g. make_vec_env(env_id, n_envs=1)."
        )
    if not isinstance(env, VecEnv):
        single_env = env
        env = DummyVecEnv([lambda: single_env])
    n_measurements = check_measurement_space(env.observation_space)
    if len(goals) == 0:
        raise ValueError("evaluate_goals was given no goals: give a list of goals, each one weight per measurement.")
    checked_goals = [check_goal(goal, n_measurements) for goal in goals]
    n_eval_episodes = as_int("n_eval_episodes", n_eval_episodes, minimum=1)
    future_predictor = None
    if return_predictions:
        if not isinstance(model, FuturePredictor):
            raise ValueError(
                "return_predictions needs a model that predicts the future, a DFP or an EnsembleDFP, "
                f"got {type(model).__name__}."
            )
        future_predictor = model
    return [_play_goal(model, env, goal, n_eval_episodes, deterministic, seed, future_predictor) for goal in checked_goals]


def _play_goal(
    model: PolicyPredictor,
    env: VecEnv,
    goal: np.ndarray,
    n_eval_episodes: int,
    deterministic: bool,
    seed: int | None,
    future_predictor: FuturePredictor | None,
) -> GoalEvaluation:
    """:func:`evaluate_goals`' episodes under one goal; ``future_predictor``: the model, if its predictions are recorded."""
    monitored = is_vecenv_wrapped(env, VecMonitor) or env.env_is_wrapped(Monitor)[0]
    n_envs = env.num_envs
    # Each env's share of the episodes, fixed beforehand: counting the first episodes to end would favour short ones
    episode_targets = [(n_eval_episodes + index) // n_envs for index in range(n_envs)]
    finished: list[list[_EpisodeRecord]] = [[] for _ in range(n_envs)]
    set_goal(env, goal)
    if seed is not None:
        env.seed(seed)
    observations = env.reset()
    assert isinstance(observations, dict)
    playing = [_EpisodeRecord(observations[MEASUREMENTS_KEY][index].copy()) for index in range(n_envs)]
    states = None
    episode_starts = np.ones(n_envs, dtype=bool)
    while any(len(finished[index]) < episode_targets[index] for index in range(n_envs)):
        actions, states = model.predict(observations, state=states, episode_start=episode_starts, deterministic=deterministic)
        if future_predictor is not None:
            predicted_changes = future_predictor.predict_future(observations)
        observations, rewards, dones, infos = env.step(actions)
        assert isinstance(observations, dict)
        episode_starts = dones
        for index in range(n_envs):
            if len(finished[index]) == episode_targets[index]:
                continue  # (the env plays on until the others are done)
            record, info = playing[index], infos[index]
            record.episode_return += float(rewards[index])
            record.length += 1
            if future_predictor is not None:
                record.actions.append(int(actions[index]))
                record.predicted_changes.append(predicted_changes[index])
            # With a Monitor, a done without Monitor's episode info (a life lost) does not end the episode
            if not dones[index] or (monitored and "episode" not in info):
                record.measurements.append(observations[MEASUREMENTS_KEY][index].copy())
                continue
            # The VecEnv has reset the env: the episode's last observation is in the info
            record.measurements.append(info["terminal_observation"][MEASUREMENTS_KEY])
            if monitored:
                record.episode_return, record.length = float(info["episode"]["r"]), int(info["episode"]["l"])
            record.terminated = not info.get("TimeLimit.truncated", False)
            finished[index].append(record)
            playing[index] = _EpisodeRecord(observations[MEASUREMENTS_KEY][index].copy())

    episodes = [record for env_episodes in finished for record in env_episodes]
    episode_measurements = tuple(np.array(record.measurements) for record in episodes)
    predictions = None
    if future_predictor is not None:
        predictions = tuple(
            EpisodePredictions(
                actions=np.array(record.actions, dtype=int),
                predicted_changes=np.array(record.predicted_changes),
                actual_changes=actual_future_changes(measurements, future_predictor.future_steps, record.terminated),
            )
            for record, measurements in zip(episodes, episode_measurements, strict=True)
        )
    return GoalEvaluation(
        goal=goal,
        episode_returns=np.array([record.episode_return for record in episodes]),
        episode_lengths=np.array([record.length for record in episodes], dtype=int),
        measurement_changes=np.array([measurements[-1] - measurements[0] for measurements in episode_measurements]),
        final_measurements=np.array([measurements[-1] for measurements in episode_measurements]),
        terminated=np.array([record.terminated for record in episodes], dtype=bool),
        episode_measurements=episode_measurements,
        predictions=predictions,
    )
