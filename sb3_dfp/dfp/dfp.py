import io
import pathlib
import warnings
from collections.abc import Callable, Sequence
from typing import Any, ClassVar, TypeVar

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.save_util import load_from_zip_file
from stable_baselines3.common.type_aliases import GymEnv, MaybeCallback, PyTorchObs, Schedule, TensorDict
from stable_baselines3.common.utils import FloatSchedule, LinearSchedule, obs_as_tensor
from stable_baselines3.common.vec_env import VecEnv, unwrap_vec_normalize
from torch.optim.swa_utils import AveragedModel, get_ema_multi_avg_fn

from sb3_dfp.common.buffers import MultiHorizonReplayBuffer, MultiHorizonReplayBufferSamples
from sb3_dfp.common.contract import (
    DEFAULT_FUTURE_STEPS,
    DFP_KEYS,
    GOAL_KEY,
    MEASUREMENTS_KEY,
    as_float,
    as_int,
    check_future_steps,
    check_measurement_space,
    check_observation,
)
from sb3_dfp.common.utils import StepSchedule, refuse_owned_kwargs
from sb3_dfp.common.wrappers import MeasurementWrapper, VecCumulativeReward
from sb3_dfp.dfp.policies import (
    DEFAULT_TEMPORAL_COEFFICIENTS,
    CnnPolicy,
    DFPPolicy,
    MlpPolicy,
    MultiInputPolicy,
    goal_objective,
)

SelfDFP = TypeVar("SelfDFP", bound="DFP")


def bootstrap_splits(future_steps: Sequence[int]) -> tuple[tuple[int, int, int], ...]:
    """
    How bootstrapped targets split the offsets: for each offset ``k`` that is the sum ``i + j`` of two
    offsets, the indices of ``k``, ``i`` and ``j`` with ``i`` the largest (the longest Monte Carlo part).

    :param future_steps: the offsets, strictly increasing
    :return: (offset index, first part's index, rest's index) per offset that splits
    """
    index = {step: n for n, step in enumerate(future_steps)}
    splits = []
    for n, step in enumerate(future_steps):
        firsts = [first for first in future_steps[:n] if step - first in index]
        if firsts:
            first = max(firsts)
            splits.append((n, index[first], index[step - first]))
    return tuple(splits)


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
    Integer and float parameters may come as YAML gives them (``1e5``, "1e-4"); the hyperparameters
    are checked when the model is set up, so values given to ``load`` are checked and applied alike.

    :param policy: The policy model to use (MlpPolicy, CnnPolicy, MultiInputPolicy)
    :param env: The environment to learn from (if registered in Gym, can be str)
    :param learning_rate: The learning rate; a float is decayed once by ``lr_decay_factor``
        after ``lr_decay_fraction`` of the training, a callable of the progress remaining
        (from 1 to 0) is used as it is
    :param buffer_size: size of the replay buffer
    :param learning_starts: how many steps of the model to collect transitions for before learning starts
    :param batch_size: Minibatch size for each gradient update
    :param train_freq: Update the model every ``train_freq`` steps. Alternatively pass a tuple of frequency and unit
        like ``(5, "step")`` or ``(2, "episode")``.
    :param gradient_steps: How many gradient steps to do after each rollout
        (-1: as many as steps done in the environment during the rollout)
    :param future_steps: The offsets ``k`` (in steps) at which the changes ``m[t + k] - m[t]`` are predicted
    :param temporal_coefficients: The weight of each offset in the objective (zero for auxiliary
        offsets, which are still trained), or a preset name: "thesis", "last" or "uniform"
    :param measurement_scales: Per-measurement scales of the changes: the targets are divided by
        them before the loss; the goal weights act on the scaled predictions
    :param measurement_input_scales: Per-measurement scales of the levels: the measurement module
        reads the measurements divided by them (default: 100, the DFP paper's input normalisation,
        which keeps counters that grow all episode small inputs; give the measurements' own
        ranges where they are the state, as in MountainCar)
    :param min_horizon: Minimum number of remaining steps in its episode for a transition to be sampled
    :param lr_decay_factor: Factor applied once to a float learning rate (1 for a constant one)
    :param lr_decay_fraction: Fraction of the training after which the learning rate decays
    :param exploration_fraction: fraction of entire training period over which the exploration rate is reduced
    :param exploration_initial_eps: initial value of random action probability
    :param exploration_final_eps: final value of random action probability
    :param exploration_duration: The longest a random action is held while collecting: an env that
        explores (probability ``exploration_rate``, when it holds no random action) takes one random
        action for a number of steps drawn from a zeta distribution of exponent 2 truncated at this
        value, then acts by the policy again (temporally-extended epsilon-greedy, Dabney et al., 2021,
        https://arxiv.org/abs/2006.01782). 1 is the paper's epsilon-greedy; ``predict()`` (stateless) always
        uses it
    :param bootstrapped_target_weight: The weight ``w`` of bootstrapped targets. An offset ``k`` that is
        the sum of two offsets, ``k = i + j`` (``i`` the largest such), gets the target
        ``(1 - w) (m[t + k] - m[t]) + w (m[t + i] - m[t] + p_j)``, where ``p_j`` is the predicted change
        over ``j`` steps of the greedy action at ``t + i`` (when ``t + i`` is within the episode): after
        the first ``i`` steps the targets follow the policy being learned instead of the exploring one
        that collected the data. 0 is the paper's Monte Carlo targets; the other offsets keep theirs
    :param event_replay_fraction: The share of each batch drawn among the transitions whose targets
        see a measurement change, split evenly between the measurements that changed in the buffer
        (see ``MultiHorizonReplayBuffer``): a goal reached a few times in the whole buffer is learned
        from as often as a common one. 0 is the paper's uniform replay
    :param weight_averaging_tau: The soft update coefficient of the acting weights: after every
        gradient step they move this fraction of the way to the trained weights (an exponential moving
        average; Nikishin et al., 2018, https://arxiv.org/abs/1806.01626, "weight averaging"). They
        are what ``predict()`` and ``predict_future()`` use (evaluation, test time); collecting
        uses the trained weights. A greedy policy read off one snapshot of weights can loop where
        its predictions err by more than the actions' small margins, and the errors change from one
        snapshot to the next; the average's are smaller. 1 (the paper's): the trained weights act
    :param replay_buffer_class: Replay buffer class to use (a ``MultiHorizonReplayBuffer``)
    :param replay_buffer_kwargs: Keyword arguments to pass to the replay buffer on creation
        (for instance ``mask_after_termination=True`` for the DFP paper's targets)
    :param stats_window_size: Window size for the rollout logging, specifying the number of episodes to average
        the reported success rate, mean episode length, and mean reward over
    :param tensorboard_log: the log location for tensorboard (if None, no logging)
    :param policy_kwargs: additional arguments to be passed to the policy on creation (layer sizes...)
    :param verbose: the verbosity level: 0 no output, 1 info, 2 debug
    :param seed: Seed for the pseudo random generators
    :param device: Device (cpu, cuda, ...) on which the code should be run.
        Setting it to auto, the code will be run on the GPU if possible.
    :param _init_setup_model: Whether or not to build the network at the creation of the instance
    """

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {
        "MlpPolicy": MlpPolicy,
        "CnnPolicy": CnnPolicy,
        "MultiInputPolicy": MultiInputPolicy,
    }
    # Entries of policy_kwargs and replay_buffer_kwargs that the algorithm's own parameters set
    owned_policy_kwargs: ClassVar[tuple[str, ...]] = (
        "n_future_steps",
        "temporal_coefficients",
        "measurement_scales",
        "measurement_input_scales",
    )
    owned_replay_buffer_kwargs: ClassVar[tuple[str, ...]] = (
        "future_steps",
        "min_horizon",
        "later_steps",
        "event_replay_fraction",
    )
    # Whether the policy is an ensemble: DFP and EnsembleDFP refuse each other's policies (and files)
    ensemble: ClassVar[bool] = False
    # Hyperparameters that fix the network's shape: load() checks them against the saved model
    network_shape_parameters: ClassVar[tuple[str, ...]] = ("future_steps",)
    # Linear schedule will be defined in `_setup_model()`
    exploration_schedule: Schedule
    policy: DFPPolicy
    # The exponential moving average of the policy's weights (weight_averaging_tau < 1)
    averaged_policy: AveragedModel | None
    replay_buffer: MultiHorizonReplayBuffer

    def __init__(
        self,
        policy: str | type[DFPPolicy],
        env: GymEnv | str | None,
        learning_rate: float | Schedule = 1e-4,
        buffer_size: int = 20_000,
        learning_starts: int = 1000,
        batch_size: int = 64,
        train_freq: int | tuple[int, str] = 4,
        gradient_steps: int = 1,
        future_steps: Sequence[int] = DEFAULT_FUTURE_STEPS,
        temporal_coefficients: Sequence[float] | str = DEFAULT_TEMPORAL_COEFFICIENTS,
        measurement_scales: Sequence[float] | None = None,
        measurement_input_scales: Sequence[float] | None = None,
        min_horizon: int = 1,
        lr_decay_factor: float = 0.2,
        lr_decay_fraction: float = 0.5,
        exploration_fraction: float = 0.5,
        exploration_initial_eps: float = 1.0,
        exploration_final_eps: float = 0.15,
        exploration_duration: int = 1,
        bootstrapped_target_weight: float = 0.0,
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
        if not issubclass(policy, DFPPolicy) or policy.ensemble != self.ensemble:
            owner = "EnsembleDFP" if getattr(policy, "ensemble", False) else "DFP"
            raise ValueError(
                f"{type(self).__name__} cannot use {policy.__name__}, a policy of {owner}: a model saved by {owner} "
                f"loads with {owner}.load()."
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
            replay_buffer_class=replay_buffer_class or MultiHorizonReplayBuffer,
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
        # Checked by the policy (presets resolved, one value per offset or measurement, finite)
        self.temporal_coefficients = temporal_coefficients
        self.measurement_scales = measurement_scales
        self.measurement_input_scales = measurement_input_scales
        self.min_horizon = min_horizon
        self.lr_decay_factor = lr_decay_factor
        self.lr_decay_fraction = lr_decay_fraction
        self.exploration_initial_eps = exploration_initial_eps
        self.exploration_final_eps = exploration_final_eps
        self.exploration_fraction = exploration_fraction
        self.exploration_duration = exploration_duration
        self.bootstrapped_target_weight = bootstrapped_target_weight
        self.event_replay_fraction = event_replay_fraction
        self.weight_averaging_tau = weight_averaging_tau
        # "epsilon" for the epsilon-greedy exploration
        self.exploration_rate = 0.0
        # Per env: the random action being held and for how many more steps (exploration_duration > 1)
        self._held_actions = np.zeros(0, dtype=np.int64)
        self._held_steps = np.zeros(0, dtype=np.int64)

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
            env = VecCumulativeReward(env) if isinstance(env, VecEnv) else MeasurementWrapper(env)
        check_measurement_space(env.observation_space)
        vec_normalize = unwrap_vec_normalize(env) if isinstance(env, VecEnv) else None
        if vec_normalize is not None and vec_normalize.norm_obs:
            normalized = [key for key in DFP_KEYS if key in (vec_normalize.norm_obs_keys or [])]
            if normalized:
                raise ValueError(
                    f"VecNormalize normalises {normalized}: the goal must reach the policy unchanged and the targets "
                    "are the measurements' own changes. Normalise the other keys only: "
                    "VecNormalize(venv, norm_obs_keys=['observation']), or in an RL Zoo file "
                    "normalize: \"dict(norm_obs_keys=['observation'])\" (or norm_obs=False)."
                )
        return BaseAlgorithm._wrap_env(env, verbose, monitor_wrapper)

    def _setup_lr_schedule(self) -> None:
        if callable(self.learning_rate):
            super()._setup_lr_schedule()
        else:
            self.lr_schedule = FloatSchedule(
                StepSchedule(float(self.learning_rate), self.lr_decay_factor, self.lr_decay_fraction)
            )

    def _check_hyperparameters(self) -> None:
        """
        Check the hyperparameters and give them their canonical types. Run when the model is set up,
        so that values given to ``load`` (and so by the RL Zoo's ``-i``) are checked and applied
        exactly like the constructor's.
        """
        self.future_steps = check_future_steps(self.future_steps)
        self.batch_size = as_int("batch_size", self.batch_size, minimum=1)
        self.buffer_size = as_int("buffer_size", self.buffer_size, minimum=1)
        self.learning_starts = as_int("learning_starts", self.learning_starts, minimum=0)
        self.gradient_steps = as_int("gradient_steps", self.gradient_steps, minimum=-1)
        self.min_horizon = as_int("min_horizon", self.min_horizon, minimum=1)
        self.exploration_duration = as_int("exploration_duration", self.exploration_duration, minimum=1)
        if isinstance(self.train_freq, int | float | str):
            self.train_freq = as_int("train_freq", self.train_freq, minimum=1)
        if not callable(self.learning_rate):
            # (0 is allowed: the RL Zoo's enjoy loads a model with learning_rate=0)
            self.learning_rate = as_float("learning_rate", self.learning_rate, low=0.0)
        self.lr_decay_factor = as_float("lr_decay_factor", self.lr_decay_factor, low=0.0, high=1.0, low_open=True)
        for name in (
            "lr_decay_fraction",
            "exploration_fraction",
            "exploration_initial_eps",
            "exploration_final_eps",
            "bootstrapped_target_weight",
            "event_replay_fraction",
        ):
            setattr(self, name, as_float(name, getattr(self, name), low=0.0, high=1.0))
        self.weight_averaging_tau = as_float(
            "weight_averaging_tau (1 for no averaging)", self.weight_averaging_tau, low=0.0, high=1.0, low_open=True
        )
        self._bootstrap_splits = bootstrap_splits(self.future_steps) if self.bootstrapped_target_weight > 0 else ()
        if self.bootstrapped_target_weight > 0 and not self._bootstrap_splits:
            raise ValueError(
                f"bootstrapped_target_weight={self.bootstrapped_target_weight} needs an offset that is the sum of two "
                f"offsets, and future_steps={self.future_steps} has none: add one (e.g. [1, 2, 4, 8, 16, 32]) or use 0."
            )

    def _owned_policy_kwargs(self) -> dict[str, Any]:
        return dict(
            n_future_steps=len(self.future_steps),
            temporal_coefficients=self.temporal_coefficients,
            measurement_scales=self.measurement_scales,
            measurement_input_scales=self.measurement_input_scales,
        )

    def _owned_replay_buffer_kwargs(self) -> dict[str, Any]:
        later_steps = sorted({self.future_steps[first] for _, first, _ in self._bootstrap_splits})
        return dict(
            future_steps=self.future_steps,
            min_horizon=self.min_horizon,
            later_steps=later_steps,
            event_replay_fraction=self.event_replay_fraction,
        )

    def _setup_model(self) -> None:
        self._check_hyperparameters()
        # SB3 builds the buffer and the policy from these two dicts; they hold the owned entries only
        # meanwhile, so that the saved policy_kwargs stay what the user gave (load() compares them)
        given_policy_kwargs, given_replay_buffer_kwargs = self.policy_kwargs, self.replay_buffer_kwargs
        self.policy_kwargs = {**given_policy_kwargs, **self._owned_policy_kwargs()}
        self.replay_buffer_kwargs = {**given_replay_buffer_kwargs, **self._owned_replay_buffer_kwargs()}
        try:
            super()._setup_model()
        finally:
            self.policy_kwargs, self.replay_buffer_kwargs = given_policy_kwargs, given_replay_buffer_kwargs
        # The policy checked them: keep its canonical values
        self.temporal_coefficients = tuple(self.policy.temporal_coefficients)
        self.measurement_scales = tuple(self.policy.measurement_scales)
        self.measurement_input_scales = tuple(self.policy.measurement_input_scales)
        self.exploration_schedule = LinearSchedule(
            self.exploration_initial_eps, self.exploration_final_eps, self.exploration_fraction
        )
        self.averaged_policy = None
        if self.weight_averaging_tau < 1.0:
            decay = 1.0 - self.weight_averaging_tau
            self.averaged_policy = AveragedModel(self.policy, multi_avg_fn=get_ema_multi_avg_fn(decay))
        # For _targets(): the splits' columns, and where each first part is among the buffer's later steps
        # (their distinct values, in increasing order)
        offset, first, rest = np.array(self._bootstrap_splits, dtype=np.int64).reshape(-1, 3).T
        later_index = np.searchsorted(np.unique(first), first)
        self._bootstrap_index = tuple(
            th.as_tensor(column, device=self.device) for column in (offset, first, rest, later_index)
        )

    @classmethod
    def _check_load_overrides(cls, saved: dict[str, Any], overrides: dict[str, Any]) -> None:
        """
        Refuse values given to ``load`` that would change the saved network's shape.

        :param saved: the saved model's data
        :param overrides: the keyword arguments given to ``load``
        """
        if "future_steps" in overrides and len(check_future_steps(overrides["future_steps"])) != len(saved["future_steps"]):
            raise ValueError(
                f"The saved network predicts {len(saved['future_steps'])} future steps ({saved['future_steps']}), "
                f"got future_steps={overrides['future_steps']} at load: keep their number, or train a new model."
            )

    @classmethod
    def load(
        cls: type[SelfDFP],
        path: str | pathlib.Path | io.BufferedIOBase,
        env: GymEnv | None = None,
        device: th.device | str = "auto",
        custom_objects: dict[str, Any] | None = None,
        print_system_info: bool = False,
        force_reset: bool = True,
        **kwargs: Any,
    ) -> SelfDFP:
        """
        See SB3's ``load()``. Hyperparameters given as ``kwargs`` are checked and applied to the policy
        and the replay buffer like the constructor's; those that would change the network's shape
        (``network_shape_parameters``) are refused.
        """
        if set(kwargs) & set(cls.network_shape_parameters):
            start = path.tell() if isinstance(path, io.BufferedIOBase) else 0
            saved, _, _ = load_from_zip_file(path, device=device, custom_objects=custom_objects)
            if isinstance(path, io.BufferedIOBase):
                path.seek(start)
            assert saved is not None
            cls._check_load_overrides(saved, kwargs)
        return super().load(path, env, device, custom_objects, print_system_info, force_reset, **kwargs)

    def _setup_learn(
        self,
        total_timesteps: int,
        callback: MaybeCallback = None,
        reset_num_timesteps: bool = True,
        tb_log_name: str = "run",
        progress_bar: bool = False,
    ) -> tuple[int, Any]:
        if self.replay_buffer is not None and (reset_num_timesteps or self._last_obs is None):
            # The envs are about to be reset: the stored episodes end here
            self.replay_buffer.truncate_last_trajectory()
        if reset_num_timesteps or self._last_obs is None or len(self._held_steps) != self.n_envs:
            # New episodes: no random action is held
            self._held_actions = np.zeros(self.n_envs, dtype=np.int64)
            self._held_steps = np.zeros(self.n_envs, dtype=np.int64)
        return super()._setup_learn(total_timesteps, callback, reset_num_timesteps, tb_log_name, progress_bar)

    def load_replay_buffer(
        self,
        path: str | pathlib.Path | io.BufferedIOBase,
        truncate_last_traj: bool = True,
    ) -> None:
        """
        Load a replay buffer from a pickle file.

        :param path: Path to the pickled replay buffer.
        :param truncate_last_traj: End the episodes being collected when the buffer was saved
            (set to False to continue them with the same, not reset, envs)
        """
        super().load_replay_buffer(path, truncate_last_traj)
        if not isinstance(self.replay_buffer, MultiHorizonReplayBuffer):
            raise ValueError(f"DFP needs a MultiHorizonReplayBuffer, the file holds a {type(self.replay_buffer).__name__}.")
        if not hasattr(self.replay_buffer, "rows_to_episode_end"):
            raise ValueError("The replay buffer was saved by sb3-dfp 0.1.0 before its episode bookkeeping: collect a new one.")
        if self.replay_buffer.n_envs != self.n_envs:
            raise ValueError(
                f"The replay buffer was collected with {self.replay_buffer.n_envs} envs, the model has {self.n_envs}: "
                "load it into a model with as many envs (its rows hold one transition per env)."
            )
        # Which later observations to sample is the model's choice (bootstrapped targets), not the data's;
        # buffers saved before later_steps existed have none
        self.replay_buffer.later_steps = tuple(self._owned_replay_buffer_kwargs()["later_steps"])
        # So is the event replay, but it needs the measurement changes of every stored row. Buffers
        # saved before the change index (sb3-dfp 0.1.0) may have stopped recording them: they keep none
        if not hasattr(self.replay_buffer, "change_positions"):
            self.replay_buffer.reset_change_records(record=False)
        if self.event_replay_fraction and not self.replay_buffer.records_changes:
            raise ValueError(
                f"event_replay_fraction={self.event_replay_fraction} needs a replay buffer that recorded its measurement "
                "changes, and this one has no records (collected with event_replay_fraction=0, or saved by an older "
                "sb3-dfp): collect a new one, or load it into a model with event_replay_fraction=0."
            )
        self.replay_buffer.event_replay_fraction = self.event_replay_fraction
        if truncate_last_traj:
            self.replay_buffer.truncate_last_trajectory()

    def _store_transition(
        self,
        replay_buffer: Any,
        buffer_action: np.ndarray,
        new_obs: Any,
        reward: np.ndarray,
        dones: np.ndarray,
        infos: list[dict[str, Any]],
    ) -> None:
        """
        As SB3's, but of the next observations only the measurements are copied, the one key the
        replay buffer keeps of them (SB3 deep-copies the whole observation at every step). The
        measurements are never normalised (``_wrap_env`` refuses it), so a terminal one is stored as it is.
        """
        if self._vec_normalize_env is not None:
            new_original_obs = self._vec_normalize_env.get_original_obs()
            reward_ = self._vec_normalize_env.get_original_reward()
        else:
            self._last_original_obs, new_original_obs, reward_ = self._last_obs, new_obs, reward
        # An env whose episode ended was reset: its last measurements are in the terminal observation
        next_measurements = np.array(new_original_obs[MEASUREMENTS_KEY])
        for env_index in np.flatnonzero(dones):
            terminal_observation = infos[env_index].get("terminal_observation")
            if terminal_observation is not None:
                next_measurements[env_index] = terminal_observation[MEASUREMENTS_KEY]
        replay_buffer.add(self._last_original_obs, {MEASUREMENTS_KEY: next_measurements}, buffer_action, reward_, dones, infos)
        if self.exploration_duration > 1:
            # A held random action ends with its episode
            self._held_steps[dones] = 0
        self._last_obs = new_obs
        if self._vec_normalize_env is not None:
            self._last_original_obs = new_original_obs

    def _on_step(self) -> None:
        """Update the exploration rate, after each step in the environment."""
        self.exploration_rate = self.exploration_schedule(self._current_progress_remaining)
        self.logger.record("rollout/exploration_rate", self.exploration_rate)

    def _sample_replay(self, batch_size: int) -> MultiHorizonReplayBufferSamples:
        return self.replay_buffer.sample(batch_size, env=self._vec_normalize_env)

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
        return self._masked_mse(taken, self._targets(replay_data), replay_data.target_mask), {}

    def _targets(self, replay_data: MultiHorizonReplayBufferSamples) -> th.Tensor:
        """
        The raw targets of a batch: the buffer's Monte Carlo ones, with the bootstrapped ones mixed
        in at the offsets of ``_bootstrap_splits`` (``bootstrapped_target_weight > 0``).
        """
        if not self._bootstrap_splits:
            return replay_data.targets
        assert replay_data.later_observations is not None and replay_data.later_mask is not None
        offset, first, rest, later_index = self._bootstrap_index
        batch_size, n_later = replay_data.later_mask.shape
        later = {key: value.flatten(0, 1) for key, value in replay_data.later_observations.items()}
        with th.no_grad():
            predictions = self.policy(later)
            greedy = goal_objective(predictions, later[GOAL_KEY].float(), self.policy.temporal).argmax(dim=1)
            greedy_predictions = predictions[th.arange(len(predictions)), greedy] * self.policy.scales
        greedy_predictions = greedy_predictions.view(batch_size, n_later, *greedy_predictions.shape[1:])
        targets = replay_data.targets.clone()
        bootstrapped = targets[:, first] + greedy_predictions[:, later_index, rest]
        weight = self.bootstrapped_target_weight
        mixed = (1 - weight) * targets[:, offset] + weight * bootstrapped
        targets[:, offset] = th.where(replay_data.later_mask[:, later_index, None], mixed, targets[:, offset])
        return targets

    def _masked_mse(self, taken: th.Tensor, targets: th.Tensor, mask: th.Tensor) -> th.Tensor:
        """
        Mean squared error of the predictions for the actions taken, over the unmasked targets, in
        scaled units. Extra dimensions between the batch and the offsets (copies of the predictor)
        are averaged each on its own, then summed: each copy learns as one DFP would.

        :param taken: (batch, *copies, n_future_steps, n_measurements)
        :param targets: raw targets, broadcastable to ``taken``
        :param mask: (batch, *copies, n_future_steps), broadcastable to ``taken`` without its last dimension
        """
        squared_errors = th.where(mask[..., None], (taken - targets / self.policy.scales) ** 2, 0.0)
        mask = mask.expand(taken.shape[:-1])
        counts = mask.sum(dim=(0, mask.dim() - 1)).clamp(min=1) * taken.shape[-1]
        return (squared_errors.sum(dim=(0, -2, -1)) / counts).sum()

    def train(self, gradient_steps: int, batch_size: int = 64) -> None:
        # Switch to train mode (this affects batch norm / dropout)
        self.policy.set_training_mode(True)
        # Update learning rate according to schedule
        self._update_learning_rate(self.policy.optimizer)

        losses, statistics = [], {}
        for step in range(gradient_steps):
            last_step = step == gradient_steps - 1
            loss, step_statistics = self._prediction_loss(self._sample_replay(batch_size), with_statistics=last_step)
            losses.append(loss.item())
            statistics.update(step_statistics)

            self.policy.optimizer.zero_grad()
            loss.backward()
            self.policy.optimizer.step()
            if self.averaged_policy is not None:
                self.averaged_policy.update_parameters(self.policy)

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
        Get the action from an observation: the goal-weighted argmax of the ``acting_policy``'s
        predictions, with the goal read from the observation. Unless ``deterministic``, each env
        takes a random action with probability ``exploration_rate`` (epsilon-greedy, as during ``learn``).

        :param observation: the input observation (a dict with ``measurements`` and ``goal``)
        :param state: unused (no recurrent policy)
        :param episode_start: unused (no recurrent policy)
        :param deterministic: Whether or not to return deterministic actions.
        :return: the model's action and the next hidden state (None)
        """
        policy = self.acting_policy
        if deterministic or self.exploration_rate == 0.0:
            return policy.predict(observation, state, episode_start, deterministic)
        check_observation(observation, policy.observation_space)
        assert isinstance(observation, dict)
        vectorized = policy.is_vectorized_observation(observation)
        n_batch = len(observation[MEASUREMENTS_KEY]) if vectorized else 1

        def policy_actions() -> np.ndarray:
            return np.reshape(policy.predict(observation, state, episode_start, deterministic)[0], n_batch)

        actions = self._epsilon_greedy(n_batch, policy_actions)
        return (actions if vectorized else actions[0]), state

    def _epsilon_greedy(self, n_batch: int, policy_actions: Callable[[], np.ndarray]) -> np.ndarray:
        """Each of ``n_batch`` rows takes a random action with probability ``exploration_rate``, the others the policy's."""
        if self.exploration_rate == 0.0:
            return policy_actions()
        explore = np.random.rand(n_batch) < self.exploration_rate
        random_actions = np.random.randint(int(self.action_space.n), size=n_batch)  # type: ignore[attr-defined]
        if explore.all():
            # No need for a forward pass
            return random_actions
        return np.where(explore, random_actions, policy_actions())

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
                return self.policy._predict(obs_as_tensor(observation, self.device), deterministic=False).cpu().numpy()

        if self.exploration_duration == 1:
            actions = self._epsilon_greedy(n_envs, policy_actions)
        else:
            actions = self._temporally_extended_epsilon_greedy(policy_actions)
        return actions, actions

    def _temporally_extended_epsilon_greedy(self, policy_actions: Callable[[], np.ndarray]) -> np.ndarray:
        """
        Each env that holds no random action starts holding one with probability ``exploration_rate``,
        for a duration n in [1, ``exploration_duration``] with P(n) proportional to 1 / n^2; the envs
        holding one take it, the others the policy's action.
        """
        starting = (self._held_steps == 0) & (np.random.rand(self.n_envs) < self.exploration_rate)
        n_starting = int(starting.sum())
        if n_starting:
            durations = np.arange(1, self.exploration_duration + 1)
            probabilities = 1.0 / durations**2
            self._held_steps[starting] = np.random.choice(durations, size=n_starting, p=probabilities / probabilities.sum())
            self._held_actions[starting] = np.random.randint(int(self.action_space.n), size=n_starting)  # type: ignore[attr-defined]
        holding = self._held_steps > 0
        self._held_steps[holding] -= 1
        if holding.all():
            return self._held_actions.copy()
        return np.where(holding, self._held_actions, policy_actions())

    def predict_future(self, observation: dict[str, np.ndarray]) -> np.ndarray:
        """
        Predicted changes of every measurement, in measurement units, for every action.

        :param observation: a dict observation, of one env or of a VecEnv
        :return: the ``acting_policy``'s predictions, shape (n_envs, n_actions, len(future_steps),
            n_measurements), without the first dimension for the observation of a single env
        """
        return self._in_measurement_units(observation, self.acting_policy)

    @property
    def acting_policy(self) -> DFPPolicy:
        """
        The policy that ``predict()`` acts with: the averaged weights (``weight_averaging_tau`` < 1)
        once a gradient step has made them, else the trained ones (``policy``).
        """
        if self.averaged_policy is None or self.averaged_policy.n_averaged == 0:
            return self.policy
        assert isinstance(self.averaged_policy.module, DFPPolicy)
        return self.averaged_policy.module

    def _in_measurement_units(
        self, observation: dict[str, np.ndarray], predict: Callable[[PyTorchObs], th.Tensor]
    ) -> np.ndarray:
        """``predict``'s (scaled) predictions for an observation, in measurement units, as a numpy array."""
        obs_tensor, vectorized = self.policy.obs_to_tensor(observation)
        with th.no_grad():
            predictions_in_units = (predict(obs_tensor) * self.policy.scales).cpu().numpy()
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
        """
        See SB3's ``learn()``; the tensorboard run is named after the class unless ``tb_log_name`` is given.
        """
        return super().learn(
            total_timesteps=total_timesteps,
            callback=callback,
            log_interval=log_interval,
            tb_log_name=type(self).__name__ if tb_log_name is None else tb_log_name,
            reset_num_timesteps=reset_num_timesteps,
            progress_bar=progress_bar,
        )

    def _excluded_save_params(self) -> list[str]:
        # The held random actions belong to the episodes being collected, which a saved model does not keep;
        # the bootstrap's splits are recomputed from future_steps at load
        return [
            *super()._excluded_save_params(),
            "_held_actions",
            "_held_steps",
            "_bootstrap_splits",
            "_bootstrap_index",
            "averaged_policy",
        ]

    def _get_torch_save_params(self) -> tuple[list[str], list[str]]:
        averaged = [] if self.averaged_policy is None else ["averaged_policy"]
        return ["policy", "policy.optimizer", *averaged], []

    def set_parameters(
        self,
        load_path_or_dict: str | TensorDict,
        exact_match: bool = True,
        device: th.device | str = "auto",
    ) -> None:
        """
        See SB3's ``set_parameters()``. Parameters saved with weight averaging load into a model without
        it (the trained weights act), and those saved without into a model with it (the average starts
        from the loaded weights at the next gradient step; until then they act).
        """
        if isinstance(load_path_or_dict, dict):
            loaded: TensorDict | None = load_path_or_dict
        else:
            _, loaded, _ = load_from_zip_file(load_path_or_dict, load_data=False, device=device)
        assert loaded is not None
        # (state dicts by object name, as SB3 stores them)
        params: dict[str, Any] = dict(loaded)
        if self.averaged_policy is None:
            params.pop("averaged_policy", None)
        elif "averaged_policy" not in params:
            params["averaged_policy"] = {**self.averaged_policy.state_dict(), "n_averaged": th.tensor(0)}
        super().set_parameters(params, exact_match, device)
