"""
The replay buffers (MultiHorizonReplayBuffer against a naive reference that replays the episodes
step by step, EventReplayBuffer's draws), and what DFP stores in them.
"""

from dataclasses import dataclass, field

import numpy as np
import pytest
from conftest import MODEL_LIST, corridor_env, small_model
from gymnasium import spaces
from hypothesis import given, settings
from hypothesis import strategies as st
from stable_baselines3.common.buffers import DictReplayBuffer
from stable_baselines3.common.vec_env import DummyVecEnv

from sb3_dfp import DFP, EventReplayBuffer, MultiHorizonReplayBuffer

N_MEASUREMENTS = 2


def make_space() -> spaces.Dict:
    vector = spaces.Box(-np.inf, np.inf, shape=(N_MEASUREMENTS,), dtype=np.float32)
    # "observation" carries a transition id, so that a sampled row can be looked up in the reference
    return spaces.Dict(
        {"measurements": vector, "goal": vector, "observation": spaces.Box(0, np.inf, shape=(1,), dtype=np.float32)}
    )


@dataclass
class Episode:
    measurements: list = field(default_factory=list)  # m_0 .. m_L (m_L: the final observation)
    end: str | None = None  # None (still running), "terminated" or "truncated"


@dataclass
class Reference:
    """Every transition ever added: id -> (episode, step in episode)."""

    transitions: dict = field(default_factory=dict)

    def targets(self, transition_id: int, future_steps, mask_after_termination: bool):
        episode, step = self.transitions[transition_id]
        n_known = len(episode.measurements) - 1  # last index whose measurement is known
        targets, mask = [], []
        for k in future_steps:
            if step + k <= n_known:
                targets.append(episode.measurements[step + k] - episode.measurements[step])
                mask.append(True)
            elif episode.end == "terminated" and not mask_after_termination:
                targets.append(episode.measurements[-1] - episode.measurements[step])
                mask.append(True)
            else:
                targets.append(np.zeros(N_MEASUREMENTS))
                mask.append(False)
        return np.array(targets), np.array(mask)

    def remaining_steps(self, transition_id: int) -> int:
        episode, step = self.transitions[transition_id]
        return len(episode.measurements) - 1 - step


class Feeder:
    """Adds random transitions to a buffer and records them in the reference."""

    def __init__(self, buffer, rng, p_terminate=0.0, p_truncate=0.0, timeout_aware=True):
        self.buffer, self.rng = buffer, rng
        self.p_terminate, self.p_truncate, self.timeout_aware = p_terminate, p_truncate, timeout_aware
        self.n_envs = buffer.n_envs
        self.reference = Reference()
        self.ids_per_env: list[list[int]] = [[] for _ in range(self.n_envs)]
        self.episodes = [self._new_episode() for _ in range(self.n_envs)]
        self.next_id = 0

    def _new_episode(self) -> Episode:
        return Episode(measurements=[self.rng.normal(size=N_MEASUREMENTS)])

    def end_episodes(self, end: str) -> None:
        """The envs are reset while their episodes are open."""
        for i, episode in enumerate(self.episodes):
            if len(episode.measurements) > 1:
                episode.end = end
                self.episodes[i] = self._new_episode()

    def add_steps(self, n_steps: int) -> None:
        n_envs, rng = self.n_envs, self.rng
        for _ in range(n_steps):
            measurements = np.array([episode.measurements[-1] for episode in self.episodes])
            ids = np.arange(self.next_id, self.next_id + n_envs, dtype=np.float32)[:, None]
            next_measurements = rng.normal(size=(n_envs, N_MEASUREMENTS))
            terminated = rng.random(n_envs) < self.p_terminate
            truncated = ~terminated & (rng.random(n_envs) < self.p_truncate)
            dones = terminated | truncated
            goal = np.ones((n_envs, N_MEASUREMENTS))
            self.buffer.add(
                {"measurements": measurements, "goal": goal, "observation": ids},
                {"measurements": next_measurements, "goal": goal, "observation": ids},
                rng.integers(0, 3, size=(n_envs, 1)),
                np.zeros(n_envs),
                dones.astype(np.float32),
                [{"TimeLimit.truncated": bool(truncated[i])} for i in range(n_envs)],
            )
            for i, episode in enumerate(self.episodes):
                self.reference.transitions[self.next_id + i] = (episode, len(episode.measurements) - 1)
                self.ids_per_env[i].append(self.next_id + i)
                episode.measurements.append(next_measurements[i])
                if dones[i]:
                    episode.end = "terminated" if terminated[i] or not self.timeout_aware else "truncated"
                    self.episodes[i] = self._new_episode()
            self.next_id += n_envs

    def stored_ids(self) -> list[int]:
        return [i for ids in self.ids_per_env for i in ids[-self.buffer.buffer_size :]]

    def check_samples(self, mask_after_termination=False, min_horizon=1) -> None:
        samples = self.buffer.sample(256)
        stored = set(self.stored_ids())
        for row in range(256):
            transition_id = int(samples.observations["observation"][row, 0])
            assert transition_id in stored, "an overwritten row was sampled"
            assert self.reference.remaining_steps(transition_id) >= min_horizon
            targets, mask = self.reference.targets(transition_id, self.buffer.future_steps, mask_after_termination)
            np.testing.assert_array_equal(samples.target_mask[row].numpy(), mask)
            np.testing.assert_allclose(samples.targets[row].numpy(), targets, rtol=1e-5, atol=1e-5)


@settings(max_examples=60, deadline=None)
@given(
    n_envs=st.integers(1, 4),
    capacity=st.integers(4, 48),
    n_steps=st.integers(1, 120),
    p_terminate=st.sampled_from([0.0, 0.05, 0.3]),
    p_truncate=st.sampled_from([0.0, 0.05, 0.3]),
    future_steps=st.sampled_from([(1,), (1, 2, 4, 8, 16, 32), (2, 3, 7)]),
    min_horizon=st.integers(1, 3),
    mask_after_termination=st.booleans(),
    event_replay_fraction=st.sampled_from([0.0, 0.5, 1.0]),
    seed=st.integers(0, 2**16),
)
def test_targets_match_reference(
    n_envs,
    capacity,
    n_steps,
    p_terminate,
    p_truncate,
    future_steps,
    min_horizon,
    mask_after_termination,
    event_replay_fraction,
    seed,
):
    rng = np.random.default_rng(seed)
    np.random.seed(seed)
    # (the rows the event replay draws before a change get the same targets as the uniform ones)
    events = dict(event_replay_fraction=event_replay_fraction) if event_replay_fraction > 0 else {}
    buffer = (EventReplayBuffer if events else MultiHorizonReplayBuffer)(
        capacity * n_envs,
        make_space(),
        spaces.Discrete(3),
        device="cpu",
        n_envs=n_envs,
        future_steps=future_steps,
        min_horizon=min_horizon,
        mask_after_termination=mask_after_termination,
        **events,
    )
    feeder = Feeder(buffer, rng, p_terminate, p_truncate)
    feeder.add_steps(n_steps)
    if not any(feeder.reference.remaining_steps(i) >= min_horizon for i in feeder.stored_ids()):
        with pytest.raises(ValueError, match="min_horizon"):
            buffer.sample(8)
        return
    feeder.check_samples(mask_after_termination, min_horizon)


def test_event_replay_draws_the_rows_before_a_rare_change():
    """A measurement that changed once is learned from as often as one that changes every 10 steps."""
    np.random.seed(0)
    buffers = {
        0.0: MultiHorizonReplayBuffer(1000, make_space(), spaces.Discrete(2), device="cpu"),
        0.5: EventReplayBuffer(1000, make_space(), spaces.Discrete(2), device="cpu", event_replay_fraction=0.5),
    }
    goal = np.ones((1, N_MEASUREMENTS))
    for buffer in buffers.values():
        measurements = np.zeros((1, N_MEASUREMENTS))
        for step in range(1500):
            next_measurements = measurements.copy()
            next_measurements[0, 0] += step % 10 == 9
            # The one change of the second measurement, at the 4th step of the episode starting at 1200
            next_measurements[0, 1] += step == 1203
            done = step % 100 == 99
            buffer.add(
                {"measurements": measurements, "goal": goal, "observation": np.full((1, 1), step)},
                {"measurements": next_measurements, "goal": goal, "observation": np.full((1, 1), step)},
                np.zeros((1, 1)),
                np.zeros(1),
                np.array([done], dtype=np.float32),
                [{}],
            )
            measurements = np.zeros((1, N_MEASUREMENTS)) if done else next_measurements
    shares = {}
    for fraction, buffer in buffers.items():
        samples = buffer.sample(4000)
        sees_rare_change = samples.targets[:, -1, 1].numpy() > 0
        shares[fraction] = sees_rare_change.mean()
        steps = samples.observations["observation"][:, 0].numpy()
        # Only the episode's rows up to the change see it, and no overwritten row is drawn
        assert set(steps[sees_rare_change]) <= {1200, 1201, 1202, 1203}
        assert steps.min() >= 500
    # 4 rows of 1000 uniformly; with the event replay, half of the batch split between the two measurements
    assert shares[0.0] < 0.02
    assert 0.22 < shares[0.5] < 0.28


def test_change_index_holds_the_stored_changes_oldest_first():
    """The rings the event replay draws from, checked against the changes written, as rows are overwritten."""
    rng = np.random.default_rng(0)
    n_rows, n_envs = 7, 3
    buffer = EventReplayBuffer(
        n_rows * n_envs, make_space(), spaces.Discrete(2), device="cpu", n_envs=n_envs, event_replay_fraction=0.5
    )
    written = []  # per step, which (measurement, env) changed
    goal = np.ones((n_envs, N_MEASUREMENTS))
    for step in range(30):
        measurements = rng.integers(0, 2, size=(n_envs, N_MEASUREMENTS)).astype(float)
        next_measurements = measurements + rng.integers(0, 2, size=(n_envs, N_MEASUREMENTS))
        written.append(next_measurements != measurements)
        observation = np.zeros((n_envs, 1))
        buffer.add(
            {"measurements": measurements, "goal": goal, "observation": observation},
            {"measurements": next_measurements, "goal": goal, "observation": observation},
            np.zeros((n_envs, 1)),
            np.zeros(n_envs),
            np.zeros(n_envs, dtype=np.float32),
            [{}] * n_envs,
        )
        first_stored = max(0, step + 1 - n_rows)
        for measurement in range(N_MEASUREMENTS):
            expected = [
                (stored_step % n_rows) * n_envs + env
                for stored_step in range(first_stored, step + 1)
                for env in np.flatnonzero(written[stored_step][:, measurement])
            ]
            count = buffer.change_counts[measurement]
            ring = np.arange(buffer.change_starts[measurement], buffer.change_starts[measurement] + count)
            assert buffer.change_positions[measurement, ring % (n_rows * n_envs)].tolist() == expected


def test_timeouts_as_terminations_when_not_handled():
    rng = np.random.default_rng(0)
    buffer = MultiHorizonReplayBuffer(
        64, make_space(), spaces.Discrete(3), device="cpu", n_envs=2, handle_timeout_termination=False
    )
    feeder = Feeder(buffer, rng, p_truncate=0.2, timeout_aware=False)
    feeder.add_steps(32)
    feeder.check_samples()


def test_terminal_reward_shows_in_every_later_offset():
    """The thesis' case: a reward just before the end of an episode is kept at every longer offset."""
    buffer = MultiHorizonReplayBuffer(32, make_space(), spaces.Discrete(2), device="cpu", future_steps=(1, 4, 16))
    goal = np.ones((1, N_MEASUREMENTS))
    for step in range(3):
        done = step == 2
        buffer.add(
            {"measurements": np.full((1, 2), float(step)), "goal": goal, "observation": np.zeros((1, 1))},
            {"measurements": np.full((1, 2), 10.0 if done else step + 1.0), "goal": goal, "observation": np.zeros((1, 1))},
            np.zeros((1, 1)),
            np.zeros(1),
            np.array([done], dtype=np.float32),
            [{}],
        )
    samples = buffer._get_samples(np.array([0]), np.array([0]), *buffer._find_episode_end(np.array([0]), np.array([0])))
    np.testing.assert_array_equal(samples.targets[0, :, 0].numpy(), [1.0, 10.0, 10.0])
    assert samples.target_mask.all()


def test_truncate_last_trajectory_stops_targets():
    buffer = MultiHorizonReplayBuffer(64, make_space(), spaces.Discrete(3), device="cpu", n_envs=2)
    feeder = Feeder(buffer, np.random.default_rng(1))
    feeder.add_steps(10)
    # The envs are reset while their episodes are open: the next rows start new episodes
    buffer.truncate_last_trajectory()
    feeder.end_episodes("truncated")
    feeder.add_steps(10)
    feeder.check_samples()


def test_memory_does_not_grow_with_the_horizons():
    def stored_bytes(buffer) -> int:
        """Every array the buffer holds, wherever it keeps it."""
        total = 0
        for value in vars(buffer).values():
            for array in value.values() if isinstance(value, dict) else [value]:
                total += array.nbytes if isinstance(array, np.ndarray) else 0
        return total

    short = MultiHorizonReplayBuffer(1000, make_space(), spaces.Discrete(2), future_steps=(1,))
    long = MultiHorizonReplayBuffer(1000, make_space(), spaces.Discrete(2), future_steps=tuple(range(1, 65)))
    assert stored_bytes(short) == stored_bytes(long)
    # Only the measurements of the next observations are kept (as float64, as the wrappers give them): less
    # than SB3's own buffer holds for the wrappers' space
    assert set(long.next_observations) == {"measurements"}
    wrappers_space = make_space()
    wrappers_space["measurements"] = spaces.Box(-np.inf, np.inf, shape=(N_MEASUREMENTS,), dtype=np.float64)
    assert stored_bytes(long) < stored_bytes(DictReplayBuffer(1000, wrappers_space, spaces.Discrete(2)))


@pytest.mark.parametrize("model_class", MODEL_LIST)
def test_event_replay_fraction_chooses_the_event_replay_buffer(model_class):
    uniform = small_model(model_class).replay_buffer
    assert type(uniform) is MultiHorizonReplayBuffer
    events = small_model(model_class, event_replay_fraction=0.25).replay_buffer
    assert type(events) is EventReplayBuffer and events.event_replay_fraction == 0.25
    # A given class that agrees with the fraction is used
    given = small_model(model_class, event_replay_fraction=0.5, replay_buffer_class=EventReplayBuffer).replay_buffer
    assert type(given) is EventReplayBuffer and given.event_replay_fraction == 0.5


@pytest.mark.parametrize("model_class", MODEL_LIST)
def test_stored_transitions_are_those_sb3_would_store(model_class):
    # DFP copies only the next measurements; the buffer then holds what SB3's own method stores
    env = DummyVecEnv([lambda: corridor_env(max_steps=5), lambda: corridor_env(max_steps=7)])
    model = small_model(model_class, env=env)
    ours, theirs = (type(model.replay_buffer)(100, env.observation_space, env.action_space, n_envs=2) for _ in range(2))
    obs = env.reset()
    for _ in range(23):
        actions = np.random.randint(3, size=2)
        next_obs, rewards, dones, infos = env.step(actions)
        model._last_obs = obs
        model_class._store_transition(model, ours, actions, next_obs, rewards, dones, infos)
        assert model._last_obs is next_obs
        model._last_obs = obs
        super(DFP, model)._store_transition(theirs, actions, next_obs, rewards, dones, infos)
        obs = next_obs
    assert ours.pos == theirs.pos == 23 and ours.dones.sum() == 4 + 3  # ends of different lengths per env
    for key in ours.observations:
        np.testing.assert_array_equal(ours.observations[key][:23], theirs.observations[key][:23])
    np.testing.assert_array_equal(ours.next_observations["measurements"], theirs.next_observations["measurements"])
    np.testing.assert_array_equal(ours.rows_to_episode_end, theirs.rows_to_episode_end)
