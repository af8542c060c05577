import subprocess
import sys

import gymnasium as gym
import matplotlib.colors
import matplotlib.image
import numpy as np
import pytest
from conftest import NO_PERCEPTION_NET

from sb3_dfp import DFP, EnsembleDFP
from sb3_dfp.envs import make_dfp_env
from sb3_dfp.visualize import (
    ACTION_COLORS,
    FORWARD,
    MOUNTAIN_CAR_COLORS,
    TURN_LEFT,
    PolicyPictureCallback,
    load_model,
    plot_minigrid_policy,
    plot_mountain_car_policy,
    plot_predictions,
)


def pixels_of(path, color: str, tolerance: float = 0.02) -> int:
    image = matplotlib.image.imread(path)[..., :3]
    return int((np.abs(image - np.array(matplotlib.colors.to_rgb(color))).max(axis=2) < tolerance).sum())


def test_minigrid_picture_shows_forward_and_turns_in_their_colours(tmp_path):
    env = gym.make("MiniGridDFP-Medium-v0")
    model = DFP("MlpPolicy", env, policy_kwargs=NO_PERCEPTION_NET)
    # A policy that turns when facing a wall and moves forward otherwise
    model.predict = lambda obs, deterministic=True: (  # type: ignore[method-assign]
        np.where(np.arange(len(obs["goal"])) % 3 == 0, TURN_LEFT, FORWARD),
        None,
    )
    plot_minigrid_policy(model, env, tmp_path / "policy.png", goal=[1.0, 0.0])
    assert (tmp_path / "policy.png").stat().st_size > 10_000
    assert pixels_of(tmp_path / "policy.png", ACTION_COLORS[FORWARD]) > 100
    assert pixels_of(tmp_path / "policy.png", ACTION_COLORS[TURN_LEFT]) > 100


def test_mountain_car_picture_colours_each_action(tmp_path):
    env = make_dfp_env("MountainCar-v0")
    model = DFP("MlpPolicy", env, policy_kwargs=NO_PERCEPTION_NET)
    velocity_sign = lambda obs, deterministic=True: (np.sign(obs["measurements"][:, 1]).astype(int) + 1, None)  # noqa: E731
    model.predict = velocity_sign  # type: ignore[method-assign]
    plot_mountain_car_policy(model, env, tmp_path / "policy.png", resolution=41)
    for color in MOUNTAIN_CAR_COLORS:
        assert pixels_of(tmp_path / "policy.png", color) > 100


def test_prediction_picture(tmp_path):
    model = DFP("MlpPolicy", gym.make("MiniGridDFP-Small-v0"), policy_kwargs=NO_PERCEPTION_NET)
    plot_predictions(model, gym.make("MiniGridDFP-Small-v0"), tmp_path / "predictions.png")
    assert (tmp_path / "predictions.png").stat().st_size > 10_000


def test_callback_saves_pictures_while_training(tmp_path):
    model = EnsembleDFP(
        "MlpPolicy", "MiniGridDFP-Small-v0", learning_starts=50, ensemble_size=2, policy_kwargs=NO_PERCEPTION_NET
    )
    model.learn(200, callback=PolicyPictureCallback("MiniGridDFP-Small-v0", save_freq=100, save_path=str(tmp_path)))
    assert sorted(path.name for path in tmp_path.iterdir()) == ["policy_100.png", "policy_200.png"]


@pytest.mark.parametrize("algorithm", [DFP, EnsembleDFP])
def test_command_line(algorithm, tmp_path):
    model = algorithm("MlpPolicy", make_dfp_env("MountainCar-v0"), policy_kwargs=NO_PERCEPTION_NET)
    model.save(tmp_path / "model")
    assert type(load_model(tmp_path / "model.zip")) is algorithm
    for kind in ("policy", "predictions"):
        out = tmp_path / f"{kind}.png"
        command = [sys.executable, "-m", "sb3_dfp.visualize", str(tmp_path / "model.zip"), "--env", "MountainCar-v0"]
        result = subprocess.run([*command, "--kind", kind, "--out", str(out)], capture_output=True, text=True, timeout=300)
        assert result.returncode == 0, result.stderr
        assert out.stat().st_size > 5_000
