import gymnasium as gym
import numpy as np
from stable_baselines3.common.env_checker import check_env

from sb3_dfp import DFP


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
