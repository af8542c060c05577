"""Replay buffer that computes DFP's multi-horizon measurement targets at sample time."""

from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.buffers import DictReplayBuffer
from stable_baselines3.common.type_aliases import TensorDict
from stable_baselines3.common.vec_env import VecNormalize

from sb3_dfp.common.contract import MEASUREMENTS_DTYPE, MEASUREMENTS_KEY
from sb3_dfp.common.parameters import DEFAULT_FUTURE_STEPS

# Rejection sampling rounds for ``min_horizon`` before giving up with an error
_MAX_RESAMPLING_ROUNDS = 1000


class MultiHorizonReplayBufferSamples(NamedTuple):
    observations: TensorDict
    actions: th.Tensor
    targets: th.Tensor
    target_mask: th.Tensor


class MultiHorizonReplayBuffer(DictReplayBuffer):
    """
    Replay buffer for Direct Future Prediction.

    It stores transitions like SB3's ``DictReplayBuffer`` (one column per env) and, when sampling
    a transition at step ``t``, computes the raw targets ``m[t + k] - m[t]`` for every offset ``k``
    in ``future_steps`` from the stored rows, never crossing an episode or an env boundary.
    Past the end of an episode that terminated, the episode's last measurement is repeated
    (the thesis' choice: a reward received just before the end shows in every later offset);
    past a time-limit truncation, and past what has been collected so far, the target is masked.

    :param buffer_size: Max number of transitions in the buffer (over all envs)
    :param observation_space: Observation space, a Dict with ``measurements`` and ``goal``
    :param action_space: Action space
    :param device: PyTorch device
    :param n_envs: Number of parallel environments
    :param optimize_memory_usage: Not supported, as in ``DictReplayBuffer``
    :param handle_timeout_termination: Treat time-limit truncations (``info["TimeLimit.truncated"]``)
        as an unknown future (masked targets) instead of a termination
    :param future_steps: The offsets ``k`` of the targets ``m[t + k] - m[t]``
    :param min_horizon: Minimum number of remaining steps in its episode (counting the sampled one)
        for a transition to be sampled (the thesis uses 1, the DFP paper 4)
    :param mask_after_termination: Mask the targets past a termination too, instead of repeating
        the last measurement (the DFP paper's behaviour)
    """

    def __init__(
        self,
        buffer_size: int,
        observation_space: spaces.Dict,
        action_space: spaces.Space,
        device: th.device | str = "auto",
        n_envs: int = 1,
        optimize_memory_usage: bool = False,
        handle_timeout_termination: bool = True,
        future_steps: Sequence[int] = DEFAULT_FUTURE_STEPS,
        min_horizon: int = 1,
        mask_after_termination: bool = False,
    ):
        super().__init__(
            buffer_size,
            observation_space,
            action_space,
            device=device,
            n_envs=n_envs,
            optimize_memory_usage=optimize_memory_usage,
            handle_timeout_termination=handle_timeout_termination,
        )
        # Targets only need the measurements of the next observations: drop the other arrays
        # (their zero pages were never written, so this frees them before they cost memory). The
        # measurements are kept as float64 whatever their space's dtype (a float32 level of 1e7 has
        # no digit left for a change of 0.1, an unsigned one wraps around a fall)
        measurements_shape = self.next_observations[MEASUREMENTS_KEY].shape
        self.observations[MEASUREMENTS_KEY] = np.zeros(measurements_shape, dtype=MEASUREMENTS_DTYPE)
        self.next_observations = {MEASUREMENTS_KEY: np.zeros(measurements_shape, dtype=MEASUREMENTS_DTYPE)}
        self.set_targets(future_steps, min_horizon, mask_after_termination)
        # Episode bookkeeping per env, as SB3's HerReplayBuffer keeps it: for every row, how many
        # rows after it its episode's last row is (-1 while the episode is open), written when the
        # episode ends, so that sampling needs no look-ahead over the stored dones
        self.rows_to_episode_end = np.full((self.buffer_size, self.n_envs), -1, dtype=np.int32)
        self._episode_lengths = np.zeros(self.n_envs, dtype=np.int64)

    def set_targets(self, future_steps: Sequence[int], min_horizon: int, mask_after_termination: bool) -> None:
        """
        How targets are drawn from the stored rows (they are computed at sample time, so a buffer serves
        any offsets): see the constructor's parameters. A model sets its own on a buffer it loads.
        """
        self.future_steps = tuple(future_steps)
        self.min_horizon = min_horizon
        self.mask_after_termination = mask_after_termination
        # Episode ends further than this from a sampled row are reported this far: past every
        # offset and min_horizon, which is all the targets need
        self._window = max(self.future_steps[-1], self.min_horizon)

    def add(  # type: ignore[override]
        self,
        obs: dict[str, np.ndarray],
        next_obs: dict[str, np.ndarray],
        action: np.ndarray,
        reward: np.ndarray,
        done: np.ndarray,
        infos: list[dict[str, Any]],
    ) -> None:
        # (one check for both at every env step; which of them, only once it failed)
        measurements, next_measurements = obs[MEASUREMENTS_KEY], next_obs[MEASUREMENTS_KEY]
        if not (np.isfinite(measurements).all() and np.isfinite(next_measurements).all()):
            name, bad = (
                ("observation", measurements)
                if not np.isfinite(measurements).all()
                else ("next observation", next_measurements)
            )
            raise ValueError(
                f"A non-finite measurement reached the replay buffer in the {name}: {bad}. "
                "Make the measurement function return finite values (clip them or replace NaN)."
            )
        row = self.pos
        self._index_row(row, measurements, next_measurements)
        super().add(obs, next_obs, action, reward, done, infos)
        self.rows_to_episode_end[row] = -1
        self._episode_lengths += 1
        if done.any():
            self._end_episodes(row, np.flatnonzero(done))

    def _index_row(self, row: int, measurements: np.ndarray, next_measurements: np.ndarray) -> None:
        """Called by ``add()`` before it writes ``row``: for subclasses that index what they store."""

    def _end_episodes(self, last_row: int, env_indices: np.ndarray) -> None:
        """Record that the episodes of ``env_indices`` end at ``last_row``, for each of their stored rows."""
        for env_index in env_indices:
            # (an episode longer than the buffer has lost its first rows)
            length = min(int(self._episode_lengths[env_index]), self.buffer_size)
            steps_to_end = np.arange(length - 1, -1, -1)
            self.rows_to_episode_end[(last_row - steps_to_end) % self.buffer_size, env_index] = steps_to_end
        self._episode_lengths[env_indices] = 0

    def truncate_last_trajectory(self) -> None:
        """
        End the episode being collected in every env as a time-limit truncation.

        Called when the envs are reset while an episode is open (a new ``learn()``,
        or a replay buffer loaded for another run), so that its targets never run
        into the next episode's rows.
        """
        if self.pos == 0 and not self.full:
            return
        last = (self.pos - 1) % self.buffer_size
        open_episode = self.dones[last] == 0
        self.dones[last, open_episode] = 1.0
        self.timeouts[last, open_episode] = 1.0
        self._end_episodes(last, np.flatnonzero(open_episode))

    def sample(self, batch_size: int, env: VecNormalize | None = None) -> MultiHorizonReplayBufferSamples:  # type: ignore[override]
        """
        Sample transitions with their multi-horizon targets.

        :param batch_size: Number of transitions to sample
        :param env: associated VecEnv, to normalize the observations when sampling
        :return: observations, actions, raw targets ``m[t + k] - m[t]`` of shape
            (batch_size, len(future_steps), n_measurements) and their mask (batch_size, len(future_steps))
        """
        if self.size() == 0:
            raise ValueError("Cannot sample from an empty replay buffer: collect transitions first (learning_starts > 0).")
        rows, env_indices = self._draw_batch(batch_size)
        episode_end, n_written = self._find_episode_end(rows, env_indices)
        # A sampled row always counts itself: only a longer min_horizon can reject it
        if self.min_horizon > 1:
            self._redraw_short_horizons(rows, env_indices, episode_end, n_written)
        return self._get_samples(rows, env_indices, episode_end, n_written, env)

    def _redraw_short_horizons(
        self, rows: np.ndarray, env_indices: np.ndarray, episode_end: np.ndarray, n_written: np.ndarray
    ) -> None:
        """Draw again, in place, the sampled rows with fewer than ``min_horizon`` steps left in their episode."""
        for _ in range(_MAX_RESAMPLING_ROUNDS):
            too_short = np.minimum(episode_end + 1, n_written) < self.min_horizon
            if not too_short.any():
                return
            rows[too_short], env_indices[too_short] = self._draw(int(too_short.sum()))
            episode_end[too_short], n_written[too_short] = self._find_episode_end(rows[too_short], env_indices[too_short])
        raise ValueError(
            f"Could not sample transitions with at least min_horizon={self.min_horizon} remaining steps: "
            "the stored episodes are too short. Lower min_horizon or collect longer episodes."
        )

    def _draw(self, n: int) -> tuple[np.ndarray, np.ndarray]:
        upper_bound = self.buffer_size if self.full else self.pos
        return np.random.randint(0, upper_bound, size=n), np.random.randint(0, self.n_envs, size=n)

    def _draw_batch(self, batch_size: int) -> tuple[np.ndarray, np.ndarray]:
        """The rows and envs of a batch, before ``min_horizon``'s redraws: uniform over the stored transitions."""
        return self._draw(batch_size)

    def _find_episode_end(self, rows: np.ndarray, env_indices: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """
        :return: for each sampled row, how many rows after it its episode's last stored row is
            (``self._window`` when the episode is still open or ends later than that), and how
            many rows of its env have been written from it on (itself included)
        """
        n_written = (self.pos - 1 - rows) % self.buffer_size + 1
        rows_to_end = self.rows_to_episode_end[rows, env_indices]
        episode_end = np.where(rows_to_end >= 0, np.minimum(rows_to_end, self._window), self._window)
        return episode_end, n_written

    def _get_samples(  # type: ignore[override]
        self,
        rows: np.ndarray,
        env_indices: np.ndarray,
        episode_end: np.ndarray,
        n_written: np.ndarray,
        env: VecNormalize | None = None,
    ) -> MultiHorizonReplayBufferSamples:
        # m[t + k] is the next measurement of row t + k - 1, or, past the episode's end,
        # of its last row (the final observation), which is repeated after a termination
        offsets = np.asarray(self.future_steps) - 1
        source = np.minimum(offsets, episode_end[:, None])
        past_end = offsets > episode_end[:, None]
        last_row = (rows + np.minimum(episode_end, self._window - 1)) % self.buffer_size
        unknown_future = np.logical_or(self.mask_after_termination, self.timeouts[last_row, env_indices] > 0)
        target_mask = (source < n_written[:, None]) & ~(past_end & unknown_future[:, None])

        # Rows x envs flattened, so that every gather is one take(): about twice as fast as
        # indexing with a row and an env array. Read within what was written (the rest is masked),
        # rows wrap around once at most: no modulo needed
        source_rows = rows[:, None] + np.minimum(source, n_written[:, None] - 1)
        source_rows[source_rows >= self.buffer_size] -= self.buffer_size
        flat_index = rows * self.n_envs + env_indices
        targets = self._take(self.next_observations[MEASUREMENTS_KEY], source_rows * self.n_envs + env_indices[:, None])
        targets -= self._take(self.observations[MEASUREMENTS_KEY], flat_index)[:, None, :]
        targets[~target_mask] = 0.0

        # Every array here is a new one (fancy indexing copies): the tensors may share their memory
        return MultiHorizonReplayBufferSamples(
            observations=self._observations_at(flat_index, env),
            actions=self.to_torch(self._take(self.actions, flat_index), copy=False),
            targets=self.to_torch(targets.astype(np.float32, copy=False), copy=False),
            target_mask=self.to_torch(target_mask, copy=False),
        )

    def _take(self, stored: np.ndarray, flat_index: np.ndarray) -> np.ndarray:
        """The entries of ``stored`` (buffer_size, n_envs, ...) at ``flat_index`` (row * n_envs + env), a new array."""
        return np.take(stored.reshape(-1, *stored.shape[2:]), flat_index, axis=0)

    def _observations_at(self, flat_index: np.ndarray, env: VecNormalize | None) -> TensorDict:
        """The stored observations at ``flat_index`` (row * n_envs + env, any shape), normalised, as tensors."""
        obs = self._normalize_obs({key: self._take(obs, flat_index) for key, obs in self.observations.items()}, env)
        assert isinstance(obs, dict)
        return {key: self.to_torch(value, copy=False) for key, value in obs.items()}


class EventReplayBuffer(MultiHorizonReplayBuffer):
    """
    ``MultiHorizonReplayBuffer`` that draws a share of each batch among the transitions whose targets
    see a measurement change (a goal reached, a kill...), split evenly between the measurements that
    changed in the stored data, the rest uniformly: a measurement that changed a handful of times in
    the whole buffer is then learned from as often as one that changes all the time. Meant for
    counters; a measurement that changes at every step (a position, the health under a constant
    drain) makes its share uniform again. DFP uses it when ``event_replay_fraction > 0``.

    :param event_replay_fraction: the share of each batch drawn among the changes
    :param args: see :class:`MultiHorizonReplayBuffer`
    :param kwargs: see :class:`MultiHorizonReplayBuffer`
    """

    def __init__(self, *args: Any, event_replay_fraction: float = 0.5, **kwargs: Any):
        super().__init__(*args, **kwargs)
        self.event_replay_fraction = event_replay_fraction
        n_measurements = self.obs_shape[MEASUREMENTS_KEY][0]
        # Per row: which measurements it changes, and its step in its episode (how far back its episode goes)
        self.measurement_changes = np.zeros((n_measurements, self.buffer_size, self.n_envs), dtype=bool)
        self.episode_steps = np.zeros((self.buffer_size, self.n_envs), dtype=np.int32)
        # Per measurement, the flat positions (row * n_envs + env) of the stored rows that change it,
        # oldest first, in a ring: rows are overwritten oldest first, so their changes leave from the
        # front, and sampling draws from the ring instead of searching the whole buffer
        self.change_positions = np.zeros((n_measurements, self.buffer_size * self.n_envs), dtype=np.int64)
        self.change_starts = np.zeros(n_measurements, dtype=np.int64)
        self.change_counts = np.zeros(n_measurements, dtype=np.int64)

    def _index_row(self, row: int, measurements: np.ndarray, next_measurements: np.ndarray) -> None:
        """Record which measurements the transitions about to be written at ``row`` change, per env."""
        changed = (next_measurements != measurements).T
        capacity = self.change_positions.shape[1]
        if self.full and self.measurement_changes[:, row].any():
            overwritten = self.measurement_changes[:, row].sum(axis=1)
            self.change_starts = (self.change_starts + overwritten) % capacity
            self.change_counts -= overwritten
        self.measurement_changes[:, row] = changed
        self.episode_steps[row] = self._episode_lengths
        # (counters change at few steps)
        if not changed.any():
            return
        measurements, env_indices = np.nonzero(changed)
        added = changed.sum(axis=1)
        # (the rank of each change among its measurement's, to append them after its last one)
        rank = np.arange(len(measurements)) - (np.cumsum(added) - added)[measurements]
        ends = self.change_starts[measurements] + self.change_counts[measurements]
        self.change_positions[measurements, (ends + rank) % capacity] = row * self.n_envs + env_indices
        self.change_counts += added

    def _draw_batch(self, batch_size: int) -> tuple[np.ndarray, np.ndarray]:
        rows, env_indices = super()._draw_batch(batch_size)
        n_events = round(self.event_replay_fraction * batch_size)
        if n_events:
            self._draw_before_events(rows[:n_events], env_indices[:n_events])
        return rows, env_indices

    def _draw_before_events(self, rows: np.ndarray, env_indices: np.ndarray) -> None:
        """
        Draw again, in place, rows whose targets see a measurement change: a measurement among those
        that changed in the stored rows, one of its changes, then a row of the same episode at most
        ``max(future_steps) - 1`` rows before it. Left as drawn when no measurement changed.
        """
        changed = np.flatnonzero(self.change_counts)
        if not len(changed):
            return
        measurement = changed[np.random.randint(len(changed), size=len(rows))]
        nth_change = self.change_starts[measurement] + np.random.randint(self.change_counts[measurement])
        change = self.change_positions[measurement, nth_change % self.change_positions.shape[1]]
        change_rows, env_indices[:] = np.divmod(change, self.n_envs)
        # A change's targets start up to max(future_steps) - 1 rows before it, within its episode
        # and within what is still stored (when full, the oldest row is at self.pos)
        stored_before = (change_rows - self.pos) % self.buffer_size if self.full else change_rows
        reach = np.minimum(np.minimum(self.episode_steps[change_rows, env_indices], stored_before), self.future_steps[-1] - 1)
        rows[:] = (change_rows - np.random.randint(reach + 1)) % self.buffer_size
