import gymnasium as gym
import numpy as np
import pytest
import vizdoom
from stable_baselines3.common.env_checker import check_env
from stable_baselines3.common.env_util import make_vec_env

from sb3_dfp import DFP

# A game writes _vizdoom.ini and _vizdoom/ into the working folder: these tests, which share one, run on one worker
pytestmark = pytest.mark.xdist_group("vizdoom")


def test_health_gathering_speaks_dfp():
    env = gym.make("VizdoomDFP-HealthGathering-v1", frame_skip=4)
    check_env(env, skip_render_check=True)
    obs, _ = env.reset(seed=0)
    assert obs["observation"].shape == (84, 84, 1) and obs["observation"].dtype == np.uint8
    assert obs["observation"].std() > 0  # a real picture, not a blank screen
    start_health = obs["measurements"][0]
    assert 0 < start_health <= 100
    for _ in range(20):
        obs, *_ = env.step(0)
    # The floor is acid: health falls
    assert obs["measurements"][0] < start_health
    env.close()


def test_dfp_cnn_policy_runs_on_health_gathering_supreme():
    model = DFP(
        "CnnPolicy",
        gym.make("VizdoomDFP-HealthGatheringSupreme-v1", frame_skip=4),
        learning_starts=100,
        buffer_size=1000,
        batch_size=16,
        measurement_scales=(30.0,),
    )
    model.learn(300)
    assert model.replay_buffer.size() == 300
    obs = model.get_env().reset()
    assert model.predict_future(obs).shape == (1, 4, 6, 1)
    # The env's own channel-last screen is transposed as SB3 does (evaluate_policy on a fresh env)
    raw, _ = gym.make("VizdoomDFP-HealthGatheringSupreme-v1", frame_skip=4).reset(seed=0)
    assert raw["observation"].shape == (84, 84, 1)
    assert model.predict(raw, deterministic=True)[0] in range(4)


def play_until_the_end(env: gym.Env, timeout: int) -> tuple[np.ndarray, bool, bool, int]:
    """Do nothing (the first action) until the episode ends: the last measurements, the flags, the steps."""
    env.unwrapped.game.set_episode_timeout(timeout)
    env.reset(seed=0)
    steps = 0
    while True:
        obs, _, terminated, truncated, _ = env.step(0)
        steps += 1
        if terminated or truncated:
            return obs["measurements"], terminated, truncated, steps


def test_a_timeout_is_a_truncation_with_the_health_left():
    env = gym.make("VizdoomDFP-HealthGathering-v1", frame_skip=4)
    measurements, terminated, truncated, steps = play_until_the_end(env, timeout=60)
    assert (terminated, truncated, steps) == (False, True, 15)
    # ViZDoom's own last observation holds zeros: the health is the game's
    assert measurements[0] == env.unwrapped.game.get_game_variable(vizdoom.GameVariable.HEALTH) > 50
    env.close()


def test_a_death_is_a_termination_with_the_dead_players_health():
    env = gym.make("VizdoomDFP-HealthGathering-v1", frame_skip=4)
    measurements, terminated, truncated, _ = play_until_the_end(env, timeout=100_000)
    assert (terminated, truncated) == (True, False)
    assert measurements[0] <= 0
    env.close()


def test_the_replay_buffer_masks_the_future_after_a_timeout():
    def short_episodes() -> gym.Env:
        env = gym.make("VizdoomDFP-HealthGathering-v1", frame_skip=4)
        env.unwrapped.game.set_episode_timeout(60)
        return env

    env = make_vec_env(short_episodes, n_envs=1, seed=0)
    model = DFP("CnnPolicy", env, learning_starts=1000, buffer_size=100, seed=0)
    model.learn(30)  # two episodes of 15 steps, no training
    buffer = model.replay_buffer
    assert buffer.timeouts[[14, 29], 0].tolist() == [1.0, 1.0] and buffer.dones[:30, 0].sum() == 2
    health = buffer.observations["measurements"][:15, 0, 0]
    final_health = buffer.next_observations["measurements"][14, 0, 0]
    # The health left after the last step (alive: a timeout), not ViZDoom's zeros: one step's change
    # from the health before it (the acid floor's damage, or a medkit's gain)
    assert final_health > 50 and abs(final_health - health[-1]) <= 30
    # From the last step: the change to the health left at the timeout, then an unknown future
    # (not health 0 repeated, as a death would be)
    rows, envs = np.array([14, 10]), np.array([0, 0])
    samples = buffer._get_samples(rows, envs, *buffer._find_episode_end(rows, envs))
    assert samples.target_mask.tolist() == [[True] + [False] * 5, [True, True, True, False, False, False]]
    assert samples.targets[0, 0, 0] == pytest.approx(final_health - health[14])


def test_defend_the_center_measures_ammo_health_and_kills():
    env = gym.make("VizdoomDFP-DefendTheCenter-v1", frame_skip=4)
    obs, _ = env.reset(seed=0)
    assert obs["measurements"].tolist() == [26.0, 100.0, 0.0]
    # Goals drawn per episode in [0, 1]^3
    goals = np.array([env.reset()[0]["goal"] for _ in range(3)])
    assert goals.shape == (3, 3) and 0 <= goals.min() and goals.max() <= 1 and len(np.unique(goals)) == 9
    ammo_left = []
    for action in range(env.action_space.n):
        env.reset(seed=0)
        for _ in range(8):
            obs, *_ = env.step(action)
        ammo_left.append(obs["measurements"][0])
    # One action shoots
    assert min(ammo_left) < 26 and max(ammo_left) == 26
    env.close()
