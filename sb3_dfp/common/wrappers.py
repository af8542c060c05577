"""Gymnasium wrappers that turn an env into DFP's dict observation."""

import copy
import importlib
from abc import ABC, abstractmethod
from collections.abc import Callable, Sequence
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from stable_baselines3.common.env_util import unwrap_wrapper
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv, VecEnvWrapper, unwrap_vec_wrapper
from stable_baselines3.common.vec_env.base_vec_env import VecEnvObs, VecEnvStepReturn

from sb3_dfp.common.contract import (
    DFP_KEYS,
    ENV_CALLS_KEY,
    GOAL_KEY,
    MEASUREMENTS_DTYPE,
    MEASUREMENTS_KEY,
    OBSERVATION_KEY,
    REWARD_KEY,
    check_goal,
    check_measurement_space,
)
from sb3_dfp.common.parameters import as_int

MeasureFunction = Callable[[Any, float, dict[str, Any]], Any]

# Per weight uniform in [0, 1] or [-1, 1] (the paper's), or unit goals of uniformly drawn direction
GOAL_SPACES = ("pos", "pos-neg", "pos-sphere", "pos-neg-sphere")


class Measure(ABC):
    """
    A measurement function that keeps state within an episode (a cumulative reward, a counter...).

    The wrapper calls :meth:`reset` at every episode start, then the measure with
    ``(observation, reward, info)`` after the reset (with reward 0) and after every step.

    :param n_measurements: how many measurements the function returns
    """

    n_measurements: int

    def reset(self) -> None:  # noqa: B027 (stateless measures need no reset)
        """Forget the previous episode."""

    @abstractmethod
    def __call__(self, observation: Any, reward: float, info: dict[str, Any]) -> np.ndarray:
        """Return the measurements, shape (n_measurements,)."""


class CumulativeReward(Measure):
    """The episode's return so far, as the only measurement."""

    n_measurements = 1
    names: tuple[str, ...] = ("return",)

    def __init__(self) -> None:
        self.episode_return = 0.0

    def reset(self) -> None:
        self.episode_return = 0.0

    def __call__(self, observation: Any, reward: float, info: dict[str, Any]) -> np.ndarray:
        self.episode_return += float(reward)
        return np.array([self.episode_return])


def own_measure(measure: MeasureFunction | str | type[Measure] | None) -> MeasureFunction:
    """
    The measure a wrapper measures with: the cumulative reward by default; a function as it is; its
    own copy of a :class:`Measure`, which keeps state within an episode (a VecEnv's envs may be given
    one instance); what an import path (``"package.module:name"`` or ``"package.module.name"``)
    names, a :class:`Measure` class instantiated.

    :param measure: as given to :class:`MeasurementWrapper`
    """
    if isinstance(measure, str):
        module_name, _, name = measure.rpartition(":") if ":" in measure else measure.rpartition(".")
        try:
            measure = getattr(importlib.import_module(module_name), name)
        except (ImportError, AttributeError, ValueError) as error:
            raise ValueError(
                f"measure={measure!r} is no importable measure ({error}): give 'package.module:function' or "
                "'package.module.MeasureClass', importable where the env is made."
            ) from None
    if isinstance(measure, type) and issubclass(measure, Measure):
        return measure()
    if measure is None:
        return CumulativeReward()
    if not callable(measure):
        raise TypeError(f"measure must be a function of (observation, reward, info) or a Measure, got {measure!r}.")
    return copy.deepcopy(measure) if isinstance(measure, Measure) else measure


_COUNTED_CLASSES: dict[type[gym.Env], type[gym.Env]] = {}


def _counted_class(cls: type[gym.Env]) -> type[gym.Env]:
    """A subclass of an env class whose instances count every reset and step that reaches them (``sb3_dfp_base_calls``)."""
    if cls not in _COUNTED_CLASSES:

        def reset(self: Any, *args: Any, **kwargs: Any) -> Any:
            self.sb3_dfp_base_calls += 1
            return cls.reset(self, *args, **kwargs)

        def step(self: Any, action: Any) -> Any:
            self.sb3_dfp_base_calls += 1
            return cls.step(self, action)

        def __reduce_ex__(self: Any, protocol: Any) -> Any:
            # Pickled as an instance of the env's own class (importable), which counts again once unpickled
            return _counted_instance, (cls, self.__getstate__())

        # (its methods are in the class' own namespace: a mixin base would change the instances' layout)
        namespace = {"reset": reset, "step": step, "__reduce_ex__": __reduce_ex__, "sb3_dfp_base_calls": 0}
        _COUNTED_CLASSES[cls] = type(cls.__name__, (cls,), namespace)
    return _COUNTED_CLASSES[cls]


def _counted_instance(cls: type[gym.Env], state: Any) -> gym.Env:
    """An unpickled counting env: an instance of the env's own class given its state, then counting."""
    env = cls.__new__(cls)
    if hasattr(env, "__setstate__"):
        env.__setstate__(state)
    else:
        env.__dict__.update(state)
    env.__class__ = _counted_class(cls)
    return env


def count_base_calls(env: gym.Env) -> Any:
    """
    The env under all of ``env``'s wrappers (``env.unwrapped``), counting the calls that reach it, from any
    wrapper or caller (its class becomes a subclass that counts, for this instance only); None if its class
    cannot be changed (an extension type), whose calls from outside the wrappers then go unseen.
    """
    base = env.unwrapped
    if type(base) not in _COUNTED_CLASSES.values():
        try:
            base.__class__ = _counted_class(type(base))
        except TypeError:
            return None
    return base


class EnvCallCounter(gym.Wrapper):
    """
    Count the env's calls in ``info["env_calls"]``: the resets and steps made through this wrapper,
    and those that reached the env under it some other way (a caller of the env object itself, or of
    any wrapper in between). A model learns from it that another caller (an evaluation on its training
    env) moved the env between two of its steps, and ends its stored episode there. DFP puts it
    outermost on an env (each env of a ``DummyVecEnv``) whose outermost wrapper is no counter;
    :class:`MeasurementWrapper` counts as it does.

    :param env: the env to count the calls of
    """

    def __init__(self, env: gym.Env):
        super().__init__(env)
        self.env_calls = 0
        self._base = count_base_calls(env)
        self._base_calls_after = self._base_calls()
        self.unseen_calls = 0

    def _base_calls(self) -> int:
        return self._base.sb3_dfp_base_calls if self._base is not None else 0

    def _count(self, info: dict[str, Any], base_calls_before: int, reset: bool) -> dict[str, Any]:
        """
        The call's count: this wrapper's calls, the env's calls made since its previous one not through it,
        and whether it is a reset.
        """
        self.env_calls += 1
        self.unseen_calls += base_calls_before - self._base_calls_after
        self._base_calls_after = self._base_calls()
        return {**info, ENV_CALLS_KEY: (self.env_calls, self.unseen_calls, int(reset))}

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[Any, dict[str, Any]]:
        before = self._base_calls()
        observation, info = self.env.reset(seed=seed, options=options)
        return observation, self._count(info, before, reset=True)

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        before = self._base_calls()
        observation, reward, terminated, truncated, info = self.env.step(action)
        return (
            observation,
            reward,
            terminated,
            truncated,
            {**self._count(info, before, reset=False), REWARD_KEY: float(reward)},
        )


def counts_env_calls(env: gym.Env | VecEnv) -> bool:
    """Whether the env's outermost wrapper is an :class:`EnvCallCounter`; a VecEnv's envs: whether they have one at all."""
    if isinstance(env, VecEnv):
        return all(env.env_is_wrapped(EnvCallCounter))
    return isinstance(env, EnvCallCounter)


def count_inside(env: VecEnv) -> bool:
    """Put :class:`EnvCallCounter` outermost on a ``DummyVecEnv``'s envs, in place; whether it could (a Subproc's: no)."""
    inner = env.unwrapped
    if not isinstance(inner, DummyVecEnv):
        return False
    inner.envs = [sub_env if counts_env_calls(sub_env) else EnvCallCounter(sub_env) for sub_env in inner.envs]
    return True


def with_env_call_count(env: gym.Env | VecEnv) -> gym.Env | VecEnv:
    """
    The env, counting its calls in ``info["env_calls"]``: as it is if its outermost wrapper counts them,
    else with :class:`EnvCallCounter` outermost (on each env of a ``DummyVecEnv``, in place). The envs of
    another VecEnv (``SubprocVecEnv``) cannot be wrapped from here, and a counter above it would miss a
    caller of the VecEnv itself: they must have a counter, or are refused with the fix.
    """
    if not isinstance(env, VecEnv):
        return env if counts_env_calls(env) else EnvCallCounter(env)
    if count_inside(env) or counts_env_calls(env):
        return env
    raise ValueError(
        f"The envs of this {type(env.unwrapped).__name__} do not count their resets and steps, which DFP needs to "
        "end a stored episode where another caller (an evaluation) moves an env: wrap each env with "
        "sb3_dfp.EnvCallCounter, e.g. make_vec_env(env_id, n_envs, vec_env_cls=SubprocVecEnv, "
        "wrapper_class=sb3_dfp.EnvCallCounter), or build them with MeasurementWrapper (in the RL Zoo: "
        "sb3_dfp.EnvCallCounter or sb3_dfp.MeasurementWrapper last in env_wrapper)."
    )


class MeasurementWrapper(EnvCallCounter):
    """
    Give an env DFP's dict observation: ``measurements`` (a few scalars whose future changes DFP
    predicts), ``goal`` (the weight of each measurement in the objective) and, unless told
    otherwise, the env's own observation under ``observation``.

    :param env: the env to wrap
    :param measure: a function of ``(observation, reward, info)`` giving the measurements, or a
        :class:`Measure` (which is reset at each episode start; each wrapper measures with its own
        copy, so one instance given to several envs keeps one state per env), or the import path of
        either (``"package.module:name"`` or ``"package.module.name"``, as an RL Zoo file can give
        it; a :class:`Measure` class is instantiated). Default: the cumulative reward.
    :param n_measurements: how many measurements ``measure`` returns (read from a :class:`Measure`)
    :param goal: the fixed goal, one weight per measurement (default: all ones). A goal given
        fixes the goal even where ``goal_space`` is set too, so that a goal chosen at test time (the
        RL Zoo's ``--env-kwargs goal:[1.0,0.0]`` for an env whose maker takes the goal, as the maps') replaces
        the training's goal space
    :param goal_space: draw a new goal for every episode instead (unless ``goal`` is given), uniformly from [0, 1] ("pos")
        or [-1, 1] ("pos-neg") per measurement (goal-agnostic training, as in the thesis), or as a
        unit vector whose direction is uniform over those of [0, 1]^n ("pos-sphere") or of
        [-1, 1]^n ("pos-neg-sphere"): only a goal's direction decides the greedy action, and
        per-weight draws put up to twice as many goals near the diagonals as near the axes
    :param keep_observation: keep the env's own observation under ``observation`` (an env whose
        observation is already a Dict keeps its own keys instead, as SB3 has no nested spaces)
    :param reward_from_goal: replace the env's reward by the goal-weighted change of the
        measurements, ``goal . (m[t+1] - m[t])``: for tasks defined by their measurements (the
        MiniGrid maps), so that episode rewards (Monitor, evaluation, Optuna) count what the goal asks for;
        refused above a Monitor, which would count the env's own
    """

    def __init__(
        self,
        env: gym.Env,
        measure: MeasureFunction | str | type[Measure] | None = None,
        n_measurements: int | None = None,
        goal: Sequence[float] | np.ndarray | None = None,
        goal_space: str | None = None,
        keep_observation: bool = True,
        reward_from_goal: bool = False,
    ):
        super().__init__(env)
        if reward_from_goal and unwrap_wrapper(env, Monitor) is not None:
            raise ValueError(
                "reward_from_goal=True on an env that a Monitor already wraps: the Monitor, and the evaluations that read it, "
                "would count the env's own reward, not the goal's. Apply MeasurementWrapper below the Monitor: in the env's "
                "maker (a registered id whose entry point wraps it, as the maps' do), not as make_vec_env's wrapper_class or "
                "an RL Zoo env_wrapper, which SB3 puts above its Monitor."
            )
        self.measure = own_measure(measure)
        if n_measurements is None:
            n_measurements = getattr(self.measure, "n_measurements", None)
        if n_measurements is None:
            raise ValueError("Pass n_measurements: how many values the measure function returns.")
        self.n_measurements = as_int("n_measurements", n_measurements, minimum=1)
        if goal_space is not None and goal_space not in GOAL_SPACES:
            raise ValueError(f"goal_space must be one of {GOAL_SPACES} or None (a fixed goal), got {goal_space!r}.")
        self.goal_space = goal_space if goal is None else None
        self.goal = check_goal(np.ones(self.n_measurements) if goal is None else goal, self.n_measurements)
        self.keep_observation = keep_observation
        self.reward_from_goal = reward_from_goal
        self._last_measurements = np.zeros(self.n_measurements, dtype=MEASUREMENTS_DTYPE)

        measurement_space = spaces.Box(-np.inf, np.inf, shape=(self.n_measurements,), dtype=MEASUREMENTS_DTYPE)
        goal_space_box = spaces.Box(-np.inf, np.inf, shape=(self.n_measurements,), dtype=np.float32)
        entries: dict[str, spaces.Space] = {MEASUREMENTS_KEY: measurement_space, GOAL_KEY: goal_space_box}
        if keep_observation and isinstance(env.observation_space, spaces.Dict):
            clashing = [key for key in DFP_KEYS if key in env.observation_space.spaces]
            if clashing:
                raise ValueError(f"The env's Dict observation already has {clashing}: rename them, DFP owns these keys.")
            entries.update(env.observation_space.spaces)
        elif keep_observation:
            entries[OBSERVATION_KEY] = env.observation_space
        self.observation_space = spaces.Dict(entries)

    def set_goal(self, goal: Sequence[float] | np.ndarray) -> None:
        """
        Fix the goal from the next observation on (and stop drawing goals per episode).
        Through a VecEnv: :func:`set_goal` (which checks the goal in the main process first).

        :param goal: one weight per measurement
        """
        self.goal = check_goal(goal, self.n_measurements)
        self.goal_space = None

    def _draw_goal(self, goal_space: str) -> np.ndarray:
        if goal_space.endswith("-sphere"):
            # An isotropic normal's direction is uniform on the sphere; |.| folds it onto [0, 1]^n
            direction = self.np_random.standard_normal(self.n_measurements)
            if goal_space == "pos-sphere":
                direction = np.abs(direction)
            return (direction / np.maximum(np.linalg.norm(direction), 1e-8)).astype(np.float32)
        low = 0.0 if goal_space == "pos" else -1.0
        return self.np_random.uniform(low, 1.0, size=self.n_measurements).astype(np.float32)

    def _measurements(self, observation: Any, reward: SupportsFloat, info: dict[str, Any]) -> np.ndarray:
        returned = self.measure(observation, float(reward), info)
        try:
            measurements = np.asarray(returned, dtype=MEASUREMENTS_DTYPE).reshape(-1)
        except (TypeError, ValueError):
            measurements = None
        if returned is None or measurements is None or measurements.shape != (self.n_measurements,):
            raise ValueError(
                f"The measure {self.measure!r} returned {returned!r}, expected n_measurements={self.n_measurements} "
                "numbers (a list or an array; a measure without a return statement returns None)."
            )
        return measurements

    def _dict_observation(self, observation: Any, measurements: np.ndarray) -> dict[str, Any]:
        dict_observation = {MEASUREMENTS_KEY: measurements, GOAL_KEY: self.goal.copy()}
        if self.keep_observation and isinstance(observation, dict):
            dict_observation.update(observation)
        elif self.keep_observation:
            dict_observation[OBSERVATION_KEY] = observation
        return dict_observation

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, Any], dict[str, Any]]:
        observation, info = super().reset(seed=seed, options=options)
        if isinstance(self.measure, Measure):
            self.measure.reset()
        if self.goal_space is not None:
            self.goal = self._draw_goal(self.goal_space)
        self._last_measurements = self._measurements(observation, 0.0, info)
        return self._dict_observation(observation, self._last_measurements), info

    def step(self, action: Any) -> tuple[dict[str, Any], SupportsFloat, bool, bool, dict[str, Any]]:
        observation, reward, terminated, truncated, info = super().step(action)
        measurements = self._measurements(observation, reward, info)
        if self.reward_from_goal:
            reward = float(self.goal @ (measurements - self._last_measurements))
        self._last_measurements = measurements
        return self._dict_observation(observation, measurements), reward, terminated, truncated, info


class VecCumulativeReward(VecEnvWrapper):
    """
    The VecEnv counterpart of ``MeasurementWrapper(env)`` with its defaults: each env's episode
    return so far is the only measurement, the goal is [1], and the VecEnv's own observation is
    kept under ``observation``. DFP wraps a VecEnv of plain observations with it (what
    ``make_vec_env`` and the RL Zoo build for an entry without ``env_wrapper``), its envs counting
    their calls (:func:`with_env_call_count`).

    :param venv: the VecEnv to wrap
    """

    def __init__(self, venv: VecEnv):
        observation_space = spaces.Dict(
            {
                MEASUREMENTS_KEY: spaces.Box(-np.inf, np.inf, shape=(1,), dtype=MEASUREMENTS_DTYPE),
                GOAL_KEY: spaces.Box(-np.inf, np.inf, shape=(1,), dtype=np.float32),
                OBSERVATION_KEY: venv.observation_space,
            }
        )
        super().__init__(venv, observation_space=observation_space)
        self.episode_returns = np.zeros(self.num_envs, dtype=MEASUREMENTS_DTYPE)
        self.goals = np.ones((self.num_envs, 1), dtype=np.float32)

    def set_goal(self, goal: Sequence[float] | np.ndarray, indices: Sequence[int] | None = None) -> None:
        """
        Fix the goal of the envs (all of them, or ``indices``) from their next observation on.

        :param goal: one weight, for the return
        :param indices: the envs to change (default: all)
        """
        self.goals[slice(None) if indices is None else list(indices)] = check_goal(goal, 1)

    def _dict_observation(
        self, observation: Any, returns: np.ndarray, env_indices: Any = slice(None)
    ) -> dict[str, np.ndarray]:
        goals = self.goals[env_indices].copy()
        return {MEASUREMENTS_KEY: returns[:, None].copy(), GOAL_KEY: goals, OBSERVATION_KEY: observation}

    def reset(self) -> VecEnvObs:
        self.episode_returns[:] = 0.0
        return self._dict_observation(self.venv.reset(), self.episode_returns)

    def step_wait(self) -> VecEnvStepReturn:
        observations, rewards, dones, infos = self.venv.step_wait()
        # The envs' own rewards where their counters kept them (and nothing above changed them): float64
        kept = [info.get(REWARD_KEY) for info in infos]
        self.episode_returns += [
            reward if own is None or np.float32(own) != reward else own for own, reward in zip(kept, rewards, strict=True)
        ]
        for env_index in np.flatnonzero(dones):
            # The episode's last observation, which the replay buffer stores as the next one
            if "terminal_observation" in infos[env_index]:
                # (as an array: a Discrete observation comes as a plain int)
                last = self._dict_observation(
                    np.asarray(infos[env_index]["terminal_observation"])[None], self.episode_returns[[env_index]], [env_index]
                )
                infos[env_index]["terminal_observation"] = {key: value[0] for key, value in last.items()}
        self.episode_returns[dones] = 0.0
        return self._dict_observation(observations, self.episode_returns), rewards, dones, infos


def set_goal(
    env: gym.Env | VecEnv, goal: Sequence[float] | np.ndarray, indices: int | Sequence[int] | np.ndarray | None = None
) -> None:
    """
    Fix the goal of a ``MeasurementWrapper`` env, or of the envs of a VecEnv (all of them, or
    ``indices``), from their next observation on. The goal is checked here first: a bad goal raised
    inside a ``SubprocVecEnv`` worker shows in the main process only as an EOFError.

    :param env: a gymnasium env wrapped by ``MeasurementWrapper``, or a VecEnv of them
    :param goal: one weight per measurement
    :param indices: the VecEnv's envs to change (default: all): an index or any sequence or array of them
    """
    checked = check_goal(goal, check_measurement_space(env.observation_space))
    if isinstance(env, VecEnv):
        if indices is not None:
            index_array = np.asarray(indices)
            if index_array.dtype == bool or (not np.issubdtype(index_array.dtype, np.integer) and index_array.size):
                raise ValueError(f"set_goal's indices must be env indices (integers), got {indices!r}.")
            indices = index_array.astype(np.int64).reshape(-1).tolist()
        outside = [index for index in indices or [] if not 0 <= index < env.num_envs]
        if outside:
            raise ValueError(f"set_goal was given env indices {outside}, outside the VecEnv's 0..{env.num_envs - 1}.")
        # The measurements may come from a VecEnv wrapper (DFP's default for a VecEnv of plain observations)
        measuring_wrapper = unwrap_vec_wrapper(env, VecCumulativeReward)
        if measuring_wrapper is not None:
            measuring_wrapper.set_goal(checked, indices)
        else:
            if not env.has_attr("set_goal"):
                raise ValueError(_NO_SET_GOAL)
            env.env_method("set_goal", checked, indices=indices)
    else:
        try:
            setter = env.get_wrapper_attr("set_goal")
        except AttributeError:
            raise ValueError(_NO_SET_GOAL) from None
        setter(checked)


_NO_SET_GOAL = (
    "This env has no set_goal: its goal is its own (a Dict observation without MeasurementWrapper). Give it a "
    "set_goal(goal) method, or build it with sb3_dfp.MeasurementWrapper, whose goal set_goal can change."
)
