"""The pictures of sb3_dfp.visualize: what each draws, the callback that saves them, the command line."""

import subprocess
import sys

import gymnasium as gym
import matplotlib.colors
import matplotlib.figure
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


@pytest.mark.parametrize("reaches_the_flag", [True, False])
def test_prediction_picture(reaches_the_flag, tmp_path, monkeypatch):
    env_id = "MountainCar-v0"
    model = DFP("MlpPolicy", make_dfp_env(env_id), policy_kwargs=NO_PERCEPTION_NET)

    # Pushing along the velocity reaches the flag (an episode that terminates, with both pushes
    # taken); idling is cut by the time limit, past which the actual changes are unknown
    def push(observation: dict[str, np.ndarray]) -> np.ndarray:
        along_the_velocity = np.where(observation["measurements"][..., 1] >= 0, 2, 0)
        return along_the_velocity if reaches_the_flag else np.ones_like(along_the_velocity)

    model.predict = lambda observation, state=None, episode_start=None, deterministic=False: (push(observation), state)  # type: ignore[method-assign]
    figures = []
    savefig = matplotlib.figure.Figure.savefig

    def kept(figure, *args, **kwargs):
        figures.append(figure)
        return savefig(figure, *args, **kwargs)

    monkeypatch.setattr(matplotlib.figure.Figure, "savefig", kept)
    plot_predictions(model, make_dfp_env(env_id), tmp_path / "predictions.png", seed=0)
    assert (tmp_path / "predictions.png").stat().st_size > 10_000

    # The same episode, played here: its observations, its actions and the model's predictions for them
    env = make_dfp_env(env_id)
    observation, _ = env.reset(seed=0)
    measurements, actions = [observation["measurements"]], []
    terminated = truncated = False
    while not (terminated or truncated):
        actions.append(int(push(observation)))
        observation, _, terminated, truncated, _ = env.step(actions[-1])
        measurements.append(observation["measurements"])
    measurements, actions, n_steps = np.array(measurements), np.array(actions), len(actions)
    assert terminated == reaches_the_flag and len(set(actions)) == (2 if reaches_the_flag else 1)
    goal = np.tile(observation["goal"], (n_steps, 1))
    predicted = model.predict_future({"measurements": measurements[:-1], "goal": goal})[np.arange(n_steps), actions]

    # One panel per measurement and offset: the prediction for the action taken, and what the
    # measurement then did (m[t + k] - m[t]; past the end the last measurement's if the episode
    # terminated, else unknown)
    (figure,) = figures
    future_steps = list(model.future_steps)
    assert len(figure.axes) == 4 * len(future_steps)
    for j in range(4):
        for index, k in enumerate(future_steps):
            axis = figure.axes[j * len(future_steps) + index]
            assert axis.get_title() == f"measurement {j}, offset {k}"
            predicted_line, actual_line = axis.get_lines()
            assert (predicted_line.get_label(), actual_line.get_label()) == ("predicted", "actual")
            np.testing.assert_array_equal(predicted_line.get_xdata(), np.arange(n_steps))
            np.testing.assert_allclose(predicted_line.get_ydata(), predicted[:, index, j], rtol=1e-5, atol=1e-6)
            future = np.arange(n_steps) + k
            actual = measurements[np.minimum(future, n_steps), j] - measurements[:n_steps, j]
            if not reaches_the_flag:
                actual[future > n_steps] = np.nan
            np.testing.assert_allclose(actual_line.get_ydata(), actual, rtol=1e-6, atol=1e-12)
    # (the check can fail: the two lines differ, and the cut episode's last offsets are unknown)
    assert not np.allclose(figure.axes[-1].get_lines()[0].get_ydata(), figure.axes[-1].get_lines()[1].get_ydata())
    assert np.isnan(figure.axes[-1].get_lines()[1].get_ydata()).any() != reaches_the_flag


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
