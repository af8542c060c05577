import dataclasses
import inspect
import io
import pathlib
import warnings
from collections.abc import Callable, Sequence
from typing import Any, ClassVar, TypeVar, cast

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.base_class import BaseAlgorithm, maybe_make_env
from stable_baselines3.common.callbacks import BaseCallback, CallbackList
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.preprocessing import get_obs_shape
from stable_baselines3.common.type_aliases import GymEnv, MaybeCallback, PyTorchObs, Schedule
from stable_baselines3.common.utils import LinearSchedule, obs_as_tensor, polyak_update, update_learning_rate
from stable_baselines3.common.vec_env import VecEnv

from sb3_dfp.common.buffers import EventReplayBuffer, MultiHorizonReplayBuffer, MultiHorizonReplayBufferSamples
from sb3_dfp.common.contract import ENV_CALLS_KEY, GOAL_KEY, MEASUREMENTS_KEY, check_dfp_env
from sb3_dfp.common.exploration import HeldRandomActions, epsilon_greedy
from sb3_dfp.common.parameters import DEFAULT_FUTURE_STEPS, NetworkValues, as_float, as_int, check_future_steps
from sb3_dfp.common.policies import BaseDFPPolicy
from sb3_dfp.common.utils import masked_mse_loss, objective_statistics, refuse_owned_kwargs
from sb3_dfp.common.wrappers import MeasurementWrapper, VecCumulativeReward, with_env_call_count
from sb3_dfp.dfp.policies import CnnPolicy, MlpPolicy, MultiInputPolicy

SelfDFP = TypeVar("SelfDFP", bound="DFP")

# The integer hyperparameters and their smallest values, and the hyperparameters in [0, 1]
INTEGER_PARAMETERS = dict(
    batch_size=1, buffer_size=1, learning_starts=0, gradient_steps=-1, min_horizon=1, exploration_max_duration=1
)
FRACTION_PARAMETERS = (
    "lr_decay_fraction", "exploration_fraction", "exploration_initial_eps", "exploration_final_eps", "event_replay_fraction"
)  # fmt: skip


class StoreBeforeCallbacks(CallbackList):
    """
    The callbacks of ``learn``, run once the step's transition is stored (SB3 stores it after them): a
    checkpoint's replay buffer holds the step, and a callback that stops the training loses none.

    :param callback: the callbacks as SB3 made them, already initialised
    """

    def __init__(self, callback: BaseCallback):
        super().__init__([callback])

    def _init_callback(self) -> None:
        pass  # (the callback is initialised already)

    def _on_step(self) -> bool:
        cast("DFP", self.model)._store_step(self.locals)
        return super()._on_step()


class DFP(OffPolicyAlgorithm):
    """
    Direct Future Prediction (DFP): learns to predict how the measurements will change at
    several future offsets for every action, and acts by the argmax of a goal applied to
    these predictions. The goal is an input, so it can be changed at test time.

    Paper: https://arxiv.org/abs/1611.01779 (Dosovitskiy & Koltun, "Learning to Act by Predicting
    the Future", ICLR 2017). Defaults are those of the thesis "Solving Long Term Planning Problems
    with Direct Future Prediction" (University of Oslo, 2021), which follow the paper.

    The observation must be a Dict with ``measurements`` and ``goal`` (see ``MeasurementWrapper``);
    a plain gymnasium env or VecEnv is wrapped to use its cumulative reward as the only measurement.

    :param policy: The policy model to use (MlpPolicy, CnnPolicy, MultiInputPolicy)
    :param env: The environment to learn from (if registered in Gym, can be str)
    :param learning_rate: The learning rate, or a schedule of it (either decays by ``lr_decay_factor``)
    :param buffer_size: size of the replay buffer
    :param learning_starts: how many steps of the model to collect transitions for before learning starts
    :param batch_size: Minibatch size for each gradient update
    :param train_freq: Update the model every ``train_freq`` steps, or a tuple such as ``(2, "episode")``
    :param gradient_steps: How many gradient steps to do after each rollout (-1: as many as env steps)
    :param future_steps: The offsets ``k`` (in steps) at which the changes ``m[t + k] - m[t]`` are predicted
    :param temporal_coefficients: The weight of each offset in the objective, or a preset: "thesis", "last", "uniform"
    :param measurement_scales: Per-measurement scales the targets are divided by (default 1)
    :param measurement_input_scales: Per-measurement scales the measurement module divides its input by (default 100)
    :param min_horizon: Minimum number of remaining steps in its episode for a transition to be sampled
    :param lr_decay_factor: Factor applied once to the learning rate or its schedule (1: no decay)
    :param lr_decay_fraction: Fraction of the training after which the learning rate decays
    :param exploration_fraction: fraction of entire training period over which the exploration rate is reduced
    :param exploration_initial_eps: initial value of random action probability
    :param exploration_final_eps: final value of random action probability
    :param exploration_max_duration: The longest a random action is held while collecting (1: epsilon-greedy)
    :param event_replay_fraction: The share of each batch drawn before measurement changes (``EventReplayBuffer``)
    :param weight_averaging_tau: The soft update coefficient of the acting weights (1: the trained weights act)
    :param replay_buffer_class: Replay buffer class to use (a ``MultiHorizonReplayBuffer``)
    :param replay_buffer_kwargs: Keyword arguments to pass to the replay buffer on creation
    :param stats_window_size: Window size for the rollout logging, in episodes
    :param tensorboard_log: the log location for tensorboard (if None, no logging)
    :param policy_kwargs: additional arguments to be passed to the policy on creation (layer sizes...)
    :param verbose: the verbosity level: 0 no output, 1 info, 2 debug
    :param seed: Seed for the pseudo random generators
    :param device: Device (cpu, cuda, ...) on which the code should be run ("auto": the GPU if possible)
    :param _init_setup_model: Whether or not to build the network at the creation of the instance
    """

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {
        "MlpPolicy": MlpPolicy,
        "CnnPolicy": CnnPolicy,
        "MultiInputPolicy": MultiInputPolicy,
    }
    # Entries of policy_kwargs and replay_buffer_kwargs that the algorithm's own parameters set
    owned_policy_kwargs: ClassVar[tuple[str, ...]] = (
        "network_values",
        *(field.name for field in dataclasses.fields(NetworkValues) if field.name != "n_measurements"),
    )
    owned_replay_buffer_kwargs: ClassVar[tuple[str, ...]] = ("future_steps", "min_horizon", "event_replay_fraction")
    # Linear schedule will be defined in `_setup_model()`
    exploration_schedule: Schedule
    # What the network computes with, checked and declared once by _setup_model (and saved)
    network_values: NetworkValues
    policy: BaseDFPPolicy
    replay_buffer: MultiHorizonReplayBuffer

    def __init__(
        self,
        policy: str | type[BaseDFPPolicy],
        env: GymEnv | str | None,
        learning_rate: float | Schedule = 1e-4,
        buffer_size: int = 20_000,
        learning_starts: int = 1000,
        batch_size: int = 64,
        train_freq: int | tuple[int, str] = 4,
        gradient_steps: int = 1,
        future_steps: Sequence[int] = DEFAULT_FUTURE_STEPS,
        temporal_coefficients: Sequence[float] | str = "thesis",
        measurement_scales: Sequence[float] | None = None,
        measurement_input_scales: Sequence[float] | None = None,
        min_horizon: int = 1,
        lr_decay_factor: float = 0.2,
        lr_decay_fraction: float = 0.5,
        exploration_fraction: float = 0.5,
        exploration_initial_eps: float = 1.0,
        exploration_final_eps: float = 0.15,
        exploration_max_duration: int = 1,
        event_replay_fraction: float = 0.0,
        weight_averaging_tau: float = 1.0,
        replay_buffer_class: type[MultiHorizonReplayBuffer] | None = None,
        replay_buffer_kwargs: dict[str, Any] | None = None,
        stats_window_size: int = 100,
        tensorboard_log: str | None = None,
        policy_kwargs: dict[str, Any] | None = None,
        verbose: int = 0,
        seed: int | None = None,
        device: th.device | str = "auto",
        _init_setup_model: bool = True,
    ):
        if replay_buffer_class is not None and not issubclass(replay_buffer_class, MultiHorizonReplayBuffer):
            raise ValueError(f"DFP needs a MultiHorizonReplayBuffer (or a subclass), got {replay_buffer_class.__name__}.")
        if isinstance(policy, str):
            # Resolved here: DFP's own MlpPolicy reads Dict observations, which SB3 refuses for "MlpPolicy"
            policy = self._get_policy_from_name(policy)  # type: ignore[assignment]
        assert not isinstance(policy, str)
        own_policy = self.policy_aliases["MlpPolicy"]
        if not issubclass(policy, own_policy):
            raise ValueError(
                f"{type(self).__name__} cannot use {policy.__name__}, which is no {own_policy.__name__}: a model saved by "
                "another algorithm loads with that algorithm's load() (DFP.load, EnsembleDFP.load)."
            )
        refuse_owned_kwargs(policy_kwargs, "policy_kwargs", self.owned_policy_kwargs)
        refuse_owned_kwargs(replay_buffer_kwargs, "replay_buffer_kwargs", self.owned_replay_buffer_kwargs)

        super().__init__(
            policy,
            env,  # type: ignore[arg-type]
            learning_rate,
            buffer_size,
            learning_starts,
            batch_size,
            train_freq=train_freq,
            gradient_steps=gradient_steps,
            action_noise=None,
            replay_buffer_class=replay_buffer_class,
            replay_buffer_kwargs=replay_buffer_kwargs,
            policy_kwargs=policy_kwargs,
            stats_window_size=stats_window_size,
            tensorboard_log=tensorboard_log,
            verbose=verbose,
            device=device,
            seed=seed,
            sde_support=False,
            supported_action_spaces=(spaces.Discrete,),
            support_multi_env=True,
        )
        self.future_steps = future_steps
        self.temporal_coefficients = temporal_coefficients
        self.measurement_scales = measurement_scales
        self.measurement_input_scales = measurement_input_scales
        self.min_horizon = min_horizon
        self.lr_decay_factor = lr_decay_factor
        self.lr_decay_fraction = lr_decay_fraction
        self.exploration_initial_eps = exploration_initial_eps
        self.exploration_final_eps = exploration_final_eps
        self.exploration_fraction = exploration_fraction
        self.exploration_max_duration = exploration_max_duration
        self.event_replay_fraction = event_replay_fraction
        self.weight_averaging_tau = weight_averaging_tau
        # "epsilon" for the epsilon-greedy exploration
        self.exploration_rate = 0.0
        # Whether the learning rate decay applies (once the training passed lr_decay_fraction)
        self._lr_decayed = False
        # Per env, the random actions held while collecting (exploration_max_duration > 1), made by _setup_model
        self._held_random_actions: HeldRandomActions | None = None
        # Per env, its ENV_CALLS_KEY count as of the model's last step (None: unknown, not saved)
        self._env_calls_seen: np.ndarray | None = None
        # Whether a step since the last reset made by learn moved each counter by one call, as it should
        self._counted_once_per_step = True
        # Whether the step collect_rollouts took is stored already (before its callbacks)
        self._step_stored = False
        # Whether learn continues from a last observation whose counts were not kept (a load)
        self._counts_unknown = False

        if _init_setup_model:
            self._setup_model()

    @staticmethod
    def _wrap_env(env: GymEnv, verbose: int = 0, monitor_wrapper: bool = True) -> VecEnv:
        if not isinstance(env.observation_space, spaces.Dict):
            warnings.warn(
                f"The env's observation {env.observation_space} has no measurements: DFP uses the episode's "
                "cumulative reward as its only measurement, with goal [1]. Wrap the env with "
                "sb3_dfp.MeasurementWrapper to choose the measurements.",
                stacklevel=2,
            )
            # (its envs count their calls, so that an evaluation on the env ends the stored episode)
            env = (
                VecCumulativeReward(cast(VecEnv, with_env_call_count(env)))
                if isinstance(env, VecEnv)
                else MeasurementWrapper(env)
            )
        else:
            env = with_env_call_count(env)
        check_dfp_env(env)
        return BaseAlgorithm._wrap_env(env, verbose, monitor_wrapper)

    def _update_learning_rate(self, optimizers: list[th.optim.Optimizer] | th.optim.Optimizer) -> None:
        """
        The learning rate schedule's value, times ``lr_decay_factor`` once the training has passed
        ``lr_decay_fraction``: the decay composes with any schedule, and it stays through later
        ``learn(..., reset_num_timesteps=False)`` calls (SB3's progress restarts with each call).
        """
        self._lr_decayed = self._lr_decayed or 1.0 - self._current_progress_remaining >= self.lr_decay_fraction
        factor = self.lr_decay_factor if self._lr_decayed else 1.0
        learning_rate = self.lr_schedule(self._current_progress_remaining) * factor
        self.logger.record("train/learning_rate", learning_rate)
        for optimizer in optimizers if isinstance(optimizers, list) else [optimizers]:
            update_learning_rate(optimizer, learning_rate)

    def _check_hyperparameters(self) -> None:
        """
        Check the hyperparameters and give them their canonical types, once, where they enter: when
        the model is set up, so that values given to ``load`` (the RL Zoo's ``-i``) are checked too.
        The buffer and the policy trust them.
        """
        self.weight_averaging_tau = as_float(
            "weight_averaging_tau (1 for no averaging)", self.weight_averaging_tau, low=0.0, high=1.0, low_open=True
        )
        saved = self.__dict__.get("network_values")  # (a loaded model's, from its file)
        if saved is not None:
            # (compared first: the other values' checks count on the number of offsets)
            saved.refuse_changes("load() was given", future_steps=check_future_steps(self.future_steps))
        asked = self._asked_network_values()
        if saved is not None:
            saved.refuse_changes("load() was given", **dataclasses.asdict(asked))
        self.network_values = asked
        self.future_steps, self.temporal_coefficients = asked.future_steps, asked.temporal_coefficients
        self.measurement_scales, self.measurement_input_scales = asked.measurement_scales, asked.measurement_input_scales
        for name, minimum in INTEGER_PARAMETERS.items():
            setattr(self, name, as_int(name, getattr(self, name), minimum=minimum))
        # (SB3 converts train_freq itself, an int or (frequency, unit), and only asserts it inside learn())
        as_int("train_freq", self.train_freq[0] if isinstance(self.train_freq, tuple) else self.train_freq, minimum=1)
        if not callable(self.learning_rate):
            # (0 is allowed: the RL Zoo's enjoy loads a model with learning_rate=0)
            self.learning_rate = as_float("learning_rate", self.learning_rate, low=0.0)
        self.lr_decay_factor = as_float("lr_decay_factor", self.lr_decay_factor, low=0.0, high=1.0, low_open=True)
        for name in FRACTION_PARAMETERS:
            setattr(self, name, as_float(name, getattr(self, name), low=0.0, high=1.0))
        if self.exploration_fraction == 0:
            # (SB3's LinearSchedule divides by it)
            raise ValueError(
                "exploration_fraction must be in (0, 1], got 0: for a constant exploration rate give "
                "exploration_initial_eps equal to exploration_final_eps."
            )
        if self.replay_buffer_class is None:
            self.replay_buffer_class = EventReplayBuffer if self.event_replay_fraction > 0 else MultiHorizonReplayBuffer
        events = issubclass(self.replay_buffer_class, EventReplayBuffer)
        if events != (self.event_replay_fraction > 0):
            raise ValueError(
                f"event_replay_fraction={self.event_replay_fraction} and replay_buffer_class="
                f"{self.replay_buffer_class.__name__} disagree: the event replay needs an EventReplayBuffer, which "
                "needs event_replay_fraction > 0. Give the fraction alone and the buffer follows (a loaded model "
                "keeps its saved buffer class: give load() the replay_buffer_class too)."
            )

    def _asked_network_values(self) -> NetworkValues:
        """The network values the hyperparameters ask for (checked and canonical; EnsembleDFP adds its members)."""
        n_measurements = int(self.observation_space[MEASUREMENTS_KEY].shape[0])  # type: ignore[index]
        return NetworkValues(
            n_measurements,
            self.future_steps,
            self.temporal_coefficients,
            self.measurement_scales,
            self.measurement_input_scales,
            weight_averaging=self.weight_averaging_tau < 1.0,
        )

    def _owned_replay_buffer_kwargs(self) -> dict[str, Any]:
        owned: dict[str, Any] = dict(future_steps=self.future_steps, min_horizon=self.min_horizon)
        if self.event_replay_fraction > 0:
            owned["event_replay_fraction"] = self.event_replay_fraction
        return owned

    def _setup_model(self) -> None:
        self._check_hyperparameters()
        # SB3 builds the buffer and the policy from these two dicts; they hold the owned entries only
        # meanwhile, so that the saved policy_kwargs stay what the user gave (load() compares them)
        given_policy_kwargs, given_replay_buffer_kwargs = self.policy_kwargs, self.replay_buffer_kwargs
        self.policy_kwargs = {**given_policy_kwargs, "network_values": self.network_values}
        self.replay_buffer_kwargs = {**given_replay_buffer_kwargs, **self._owned_replay_buffer_kwargs()}
        try:
            super()._setup_model()
        finally:
            self.policy_kwargs, self.replay_buffer_kwargs = given_policy_kwargs, given_replay_buffer_kwargs
        self.exploration_schedule = LinearSchedule(
            self.exploration_initial_eps, self.exploration_final_eps, self.exploration_fraction
        )
        if self.exploration_max_duration > 1:
            n_actions = int(self.action_space.n)  # type: ignore[attr-defined]
            self._held_random_actions = HeldRandomActions(self.n_envs, n_actions, self.exploration_max_duration)

    @classmethod
    def load(
        cls: type[SelfDFP],
        path: str | pathlib.Path | io.BufferedIOBase,
        env: GymEnv | str | None = None,
        device: th.device | str = "auto",
        custom_objects: dict[str, Any] | None = None,
        print_system_info: bool = False,
        force_reset: bool = True,
        **kwargs: Any,
    ) -> SelfDFP:
        """
        See SB3's ``load()``. Hyperparameters given as ``kwargs`` (or ``custom_objects``) are checked and
        applied like the constructor's; the network values the saved weights compute with cannot change.
        """
        unknown = sorted(set(kwargs) - set(inspect.signature(cls.__init__).parameters) - {"policy", "env"})
        if unknown:
            raise TypeError(f"{cls.__name__}.load() got {unknown}, which are no parameters of {cls.__name__}: a typo?")
        refuse_owned_kwargs(kwargs.get("policy_kwargs"), "policy_kwargs", cls.owned_policy_kwargs)
        refuse_owned_kwargs(kwargs.get("replay_buffer_kwargs"), "replay_buffer_kwargs", cls.owned_replay_buffer_kwargs)
        try:
            model = super().load(
                path,
                None if env is None else maybe_make_env(env, 0),
                device,
                custom_objects,
                print_system_info,
                force_reset,
                **kwargs,
            )
        except ValueError as error:
            if not str(error).startswith("Observation spaces do not match"):
                raise
            raise ValueError(
                f"{error}: build the env as it was trained (the same measurements and wrappers: the RL Zoo entry's "
                "env_wrapper, or sb3_dfp.envs.make_dfp_env for the project's envs)."
            ) from error
        # The exploration rate follows the schedule it is given
        model.exploration_rate = model.exploration_schedule(model._current_progress_remaining)
        return model

    def _get_torch_save_params(self) -> tuple[list[str], list[str]]:
        # As DQN: the optimizer's state too, so that training resumes where it stopped
        return ["policy", "policy.optimizer"], []

    def _setup_learn(
        self,
        total_timesteps: int,
        callback: MaybeCallback = None,
        reset_num_timesteps: bool = True,
        tb_log_name: str = "run",
        progress_bar: bool = False,
    ) -> tuple[int, Any]:
        new_episodes = reset_num_timesteps or self._last_obs is None
        if self.replay_buffer is not None and new_episodes:
            # The envs are about to be reset: the stored episodes end here
            self.replay_buffer.truncate_last_trajectory()
        if reset_num_timesteps:
            self._lr_decayed = False
        self._step_stored = False  # (a callback that stopped the last learn left its step stored)
        result = super()._setup_learn(total_timesteps, callback, reset_num_timesteps, tb_log_name, progress_bar)
        # (a continued learn with no count: a load that kept the saved last observation)
        self._counts_unknown = not new_episodes and self._env_calls_seen is None
        if new_episodes:
            # The envs were just reset, and nothing else steps them before the first step: a count that
            # moves more there comes from a wrapper above the counter that makes several calls a step
            self._start_counts()
            # SB3 moves the progress after each step only: the episodes starting now read this call's
            # (not the last call's end, or a loaded model's); a budget of 0 takes no step, as in SB3
            if self._total_timesteps > 0:
                self._update_current_progress_remaining(self.num_timesteps, self._total_timesteps)
            self._on_episode_end(np.arange(self.n_envs))
        return result

    def load_replay_buffer(
        self,
        path: str | pathlib.Path | io.BufferedIOBase,
        truncate_last_traj: bool = True,
    ) -> None:
        """
        Load a replay buffer from a pickle file: it must hold what this model stores (the same env and
        number of envs); its targets are drawn as this model draws them (``future_steps``, ``min_horizon``...).

        :param path: Path to the pickled replay buffer.
        :param truncate_last_traj: End the episodes being collected when the buffer was saved
        """
        kept = self.replay_buffer
        super().load_replay_buffer(path, truncate_last_traj)
        buffer = self.replay_buffer
        try:
            self._check_loaded_buffer(buffer)
        except ValueError:
            self.replay_buffer = kept  # (a refused buffer must not be the one the next learn fills)
            raise
        if isinstance(buffer, EventReplayBuffer):
            buffer.event_replay_fraction = self.event_replay_fraction
        mask_after_termination = self.replay_buffer_kwargs.get("mask_after_termination", False)
        buffer.set_targets(self.network_values.future_steps, self.min_horizon, mask_after_termination)
        if truncate_last_traj:
            self.replay_buffer.truncate_last_trajectory()

    def _check_loaded_buffer(self, buffer: Any) -> None:
        """A loaded replay buffer holds what this model stores and feeds what it samples."""
        if not isinstance(buffer, MultiHorizonReplayBuffer):
            raise ValueError(f"DFP needs a MultiHorizonReplayBuffer, the file holds a {type(buffer).__name__}.")
        handles_timeouts = self.replay_buffer_kwargs.get("handle_timeout_termination", True)
        stored, expected = (
            (buffer.n_envs, buffer.obs_shape, buffer.handle_timeout_termination, buffer.buffer_size),
            (self.n_envs, get_obs_shape(self.observation_space), handles_timeouts, max(self.buffer_size // self.n_envs, 1)),
        )
        if stored != expected:
            raise ValueError(
                f"The replay buffer holds (n_envs, observation shapes, handle_timeout_termination, rows per env) {stored}, "
                f"the model collects {expected}: load it into a model of the same env, as many envs and the same "
                "buffer_size, or collect a new one."
            )
        if self.event_replay_fraction > 0 and not isinstance(buffer, EventReplayBuffer):
            raise ValueError(
                f"event_replay_fraction={self.event_replay_fraction} needs an EventReplayBuffer, which records the "
                f"measurement changes of every row it stores, and the file holds a {type(buffer).__name__}: "
                "collect a new one, or load it into a model with event_replay_fraction=0."
            )

    def _init_callback(self, callback: MaybeCallback, progress_bar: bool = False) -> BaseCallback:
        stored_first = StoreBeforeCallbacks(super()._init_callback(callback, progress_bar))
        stored_first.init_callback(self)
        return stored_first

    def _store_step(self, collected: dict[str, Any]) -> None:
        """Store the step ``collect_rollouts`` just took, from its locals, before the callbacks run."""
        self._step_stored = False  # (a callback that stopped the last collection left its step marked stored)
        self._store_transition(
            collected["replay_buffer"],
            collected["buffer_actions"],
            collected["new_obs"],
            collected["rewards"],
            collected["dones"],
            collected["infos"],
        )
        self._step_stored = True

    def _store_transition(
        self,
        replay_buffer: Any,
        buffer_action: np.ndarray,
        new_obs: Any,
        reward: np.ndarray,
        dones: np.ndarray,
        infos: list[dict[str, Any]],
    ) -> None:
        """Store the transition, unless another caller moved an env since the model's last step (then end the episodes)."""
        if self._step_stored:  # (stored before the callbacks, by StoreBeforeCallbacks)
            self._step_stored = False
            return
        if self._moved_elsewhere(infos, dones):
            # Another caller (an evaluation on the training env) reset or stepped it since the model's last
            # step: this transition joins two episodes. Not stored; the stored episodes end where they were,
            # and the envs start new ones (the measurements of the one under way missed that caller's steps)
            replay_buffer.truncate_last_trajectory()
            assert self.env is not None
            self._last_obs = self.env.reset()  # type: ignore[assignment]
            self._last_episode_starts = np.ones(self.n_envs, dtype=bool)
            if self._vec_normalize_env is not None:
                self._last_original_obs = self._vec_normalize_env.get_original_obs()
            self._start_counts()
            self._counted_once_per_step = True  # (a callback may move it again before the next step)
            self._on_episode_end(np.arange(self.n_envs))
            return
        super()._store_transition(replay_buffer, buffer_action, new_obs, reward, dones, infos)
        if dones.any():
            self._on_episode_end(np.flatnonzero(dones))

    @staticmethod
    def _counts(infos: list[dict[str, Any]]) -> np.ndarray:
        """
        Per env, its ``ENV_CALLS_KEY`` count: the calls through its counter, those past it, and whether the last
        call was a reset ([-1, -1, -1]: not counted).
        """
        return np.array([info.get(ENV_CALLS_KEY, (-1, -1, -1)) for info in infos], dtype=np.int64).reshape(len(infos), 3)

    def _start_counts(self) -> None:
        """The envs' counts right after a reset, before anything else can step them."""
        assert self.env is not None
        self._env_calls_seen = self._counts(self.env.unwrapped.reset_infos)
        if (self._env_calls_seen[:, 2] == 0).any():
            raise ValueError(
                "An env's reset ends with a step that its call counter sees (a wrapper above sb3_dfp.EnvCallCounter "
                "or MeasurementWrapper steps the env on reset, as a no-op start does): make the counter the last "
                "wrapper, e.g. wrapper_class=sb3_dfp.EnvCallCounter in make_vec_env (in the RL Zoo: the last of env_wrapper)."
            )
        self._counted_once_per_step = False

    def _moved_elsewhere(self, infos: list[dict[str, Any]], dones: np.ndarray) -> bool:
        """Whether an env was reset or stepped by another caller since the model's previous step (``ENV_CALLS_KEY``)."""
        counts = self._counts(infos)[:, :2]
        previous = self._env_calls_seen
        self._env_calls_seen = self._counts(infos)
        self._env_calls_seen[:, 0] += dones  # (an ended episode's env is reset by the VecEnv: one call)
        if previous is None:
            # No count to compare with: after a load that kept the saved last observation (force_reset=False)
            # where the env went since is unknown, so this transition is not trusted
            unknown, self._counts_unknown = self._counts_unknown, False
            return unknown
        # One call through the counter (this step), none past it
        moved = bool((((counts[:, 0] != previous[:, 0] + 1) | (counts[:, 1] != previous[:, 1])) & (counts[:, 0] >= 0)).any())
        if moved and not self._counted_once_per_step:
            raise ValueError(
                "An env's call counter moved by more than the model's first step after learn's reset. Either a "
                "callback moved the training env before that step (in on_training_start or on_rollout_start: evaluate "
                "on a separate env there), or a wrapper above sb3_dfp.EnvCallCounter (or MeasurementWrapper) makes "
                "several calls per step (an action repeat): make the counter the last wrapper, e.g. RepeatAction "
                "inside MeasurementWrapper, or wrapper_class=sb3_dfp.EnvCallCounter in make_vec_env (in the RL Zoo: "
                "the last of env_wrapper)."
            )
        self._counted_once_per_step = True
        return moved

    def _on_episode_end(self, env_indices: np.ndarray) -> None:
        """
        Called once for each episode that ends while collecting, after its last transition is stored (and for
        every env when ``learn`` resets them): what the collection keeps per episode starts anew.

        :param env_indices: the envs whose episode ended
        """
        if self._held_random_actions is not None:
            self._held_random_actions.end_episodes(env_indices)

    def _on_step(self) -> None:
        """Update the exploration rate, after each step in the environment."""
        self.exploration_rate = self.exploration_schedule(self._current_progress_remaining)
        self.logger.record("rollout/exploration_rate", self.exploration_rate)

    def _prediction_loss(
        self, replay_data: MultiHorizonReplayBufferSamples, with_statistics: bool = True
    ) -> tuple[th.Tensor, dict[str, float]]:
        """
        :param with_statistics: compute the statistics too (``train()`` asks for them on its last
            gradient step only: the loss does not need them)
        :return: the loss on a sampled batch, and statistics to log (as ``train/<name>``)
        """
        predictions = self.policy(replay_data.observations)
        taken = predictions[th.arange(len(predictions)), replay_data.actions.long().flatten()]
        loss = masked_mse_loss(taken, replay_data.targets / self.policy.measurement_scales, replay_data.target_mask)
        return loss, self._statistics(predictions, replay_data) if with_statistics else {}

    def _statistics(self, predictions: th.Tensor, replay_data: MultiHorizonReplayBufferSamples) -> dict[str, float]:
        """What ``train()`` logs of a batch: the actions' objective spread beside the objective's size."""
        goal = replay_data.observations[GOAL_KEY].float()
        return objective_statistics(predictions.detach(), goal, self.policy.temporal_coefficients)

    def train(self, gradient_steps: int, batch_size: int = 64) -> None:
        # Switch to train mode (this affects batch norm / dropout)
        self.policy.set_training_mode(True)
        # Update learning rate according to schedule
        self._update_learning_rate(self.policy.optimizer)

        losses, statistics = [], {}
        for step in range(gradient_steps):
            replay_data = self.replay_buffer.sample(batch_size, env=self._vec_normalize_env)
            loss, step_statistics = self._prediction_loss(replay_data, with_statistics=step == gradient_steps - 1)
            losses.append(loss.item())
            statistics.update(step_statistics)

            self.policy.optimizer.zero_grad()
            loss.backward()
            self.policy.optimizer.step()
            if self.policy.averaged_network is not None:
                # The average starts from the first trained weights, not from the random initial ones
                tau = 1.0 if self._n_updates + step == 0 else self.weight_averaging_tau
                polyak_update(self.policy.network.parameters(), self.policy.averaged_network.parameters(), tau)

        self._n_updates += gradient_steps
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        self.logger.record("train/loss", np.mean(losses))
        for name, value in statistics.items():
            self.logger.record(f"train/{name}", value)

    def predict(
        self,
        observation: np.ndarray | dict[str, np.ndarray],
        state: tuple[np.ndarray, ...] | None = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = False,
    ) -> tuple[np.ndarray, tuple[np.ndarray, ...] | None]:
        """
        The goal-weighted argmax of the acting weights' predictions, with the goal read from the
        observation (a dict with ``measurements`` and ``goal``); unless ``deterministic``, each env
        takes a random action with probability ``exploration_rate`` (epsilon-greedy; while collecting,
        ``learn`` may explore otherwise: held random actions, EnsembleDFP's uncertainty, the trained weights).
        ``state`` and ``episode_start`` are unused (no recurrent policy).
        """
        actions, state = self.policy.predict(observation, state, episode_start, deterministic)
        if deterministic or self.exploration_rate == 0.0:
            return actions, state
        n_actions = int(self.action_space.n)  # type: ignore[attr-defined]
        explored = epsilon_greedy(self.exploration_rate, n_actions, actions.size, lambda: actions.reshape(-1))
        return explored.reshape(actions.shape), state

    def _collect_actions(self, observation: PyTorchObs) -> th.Tensor:
        """The actions the training collects with, before the random ones: the trained weights' greedy actions."""
        return self.policy.greedy_actions(observation, self.policy.network)

    def _sample_action(self, learning_starts: int, action_noise: Any = None, n_envs: int = 1) -> tuple[np.ndarray, np.ndarray]:
        if self.num_timesteps < learning_starts:
            return super()._sample_action(learning_starts, action_noise, n_envs)
        # The VecEnv's own observations, of the model's space: to the network without predict()'s
        # checks and copies, which cost more than the forward pass of a small network
        assert isinstance(self._last_obs, dict)
        observation = self._last_obs

        def policy_actions() -> np.ndarray:
            self.policy.set_training_mode(False)
            # (inference mode skips the autograd bookkeeping no_grad still does: 10-20% of acting's cost)
            with th.inference_mode():
                return self._collect_actions(obs_as_tensor(observation, self.device)).cpu().numpy()

        if self._held_random_actions is not None:
            actions = self._held_random_actions(self.exploration_rate, policy_actions)
        else:
            actions = epsilon_greedy(self.exploration_rate, int(self.action_space.n), n_envs, policy_actions)  # type: ignore[attr-defined]
        return actions, actions

    def predict_future(self, observation: dict[str, np.ndarray]) -> np.ndarray:
        """
        Predicted changes of every measurement, in measurement units, for every action.

        :param observation: a dict observation, of one env or of a VecEnv
        :return: the acting weights' predictions, shape (n_envs, n_actions, len(future_steps),
            n_measurements), without the first dimension for the observation of a single env
        """
        return self._in_measurement_units(observation, lambda obs: self.policy(obs, self.policy.acting_network))

    def _in_measurement_units(
        self, observation: dict[str, np.ndarray], predict: Callable[[PyTorchObs], th.Tensor]
    ) -> np.ndarray:
        """``predict``'s (scaled) predictions for an observation, in measurement units, as a numpy array."""
        obs_tensor, vectorized = self.policy.obs_to_tensor(observation)
        with th.no_grad():
            predictions_in_units = (predict(obs_tensor) * self.policy.measurement_scales).cpu().numpy()
        return predictions_in_units if vectorized else predictions_in_units[0]

    def learn(
        self: SelfDFP,
        total_timesteps: int,
        callback: MaybeCallback = None,
        log_interval: int = 4,
        tb_log_name: str | None = None,
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> SelfDFP:
        """See SB3's ``learn()``; the tensorboard run is named after the class unless ``tb_log_name`` is given."""
        return super().learn(
            total_timesteps=total_timesteps,
            callback=callback,
            log_interval=log_interval,
            tb_log_name=type(self).__name__ if tb_log_name is None else tb_log_name,
            reset_num_timesteps=reset_num_timesteps,
            progress_bar=progress_bar,
        )

    def _excluded_save_params(self) -> list[str]:
        # What the collection keeps per episode: a loaded model starts new episodes (as SB3's load resets the env)
        return [
            *super()._excluded_save_params(),
            "_held_random_actions",
            "_env_calls_seen",
            "_counted_once_per_step",
            "_step_stored",
        ]
