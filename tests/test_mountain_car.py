import gymnasium as gym
import numpy as np

from sb3_dfp.envs import MountainCarEnergyMeasurements, MountainCarMeasure


def play_to_the_flag(env: gym.Env) -> list[np.ndarray]:
    """Push along the velocity until the flag: the measurements of every step."""
    obs, _ = env.reset(seed=3)
    measurements = [obs["measurements"]]
    terminated = truncated = False
    while not (terminated or truncated):
        velocity = measurements[-1][1]
        obs, _, terminated, truncated, _ = env.step(2 if velocity >= 0 else 0)
        measurements.append(obs["measurements"])
    assert terminated, "the velocity heuristic reaches the flag within 200 steps"
    return measurements


def test_energy_measurement_is_the_mechanical_energy_until_the_flag():
    measurements = np.array(play_to_the_flag(MountainCarEnergyMeasurements(gym.make("MountainCar-v0"))))
    position, velocity, energy, episode_return = measurements[:-1].T
    np.testing.assert_allclose(energy, 0.0025 * np.sin(3 * position) / 3 + velocity**2 / 2, rtol=1e-5)
    np.testing.assert_allclose(episode_return, -np.arange(len(position)))


def test_reaching_the_flag_is_worth_more_energy_than_any_swing():
    # Otherwise an extra swing (more energy than the car keeps at the flag) beats finishing
    measurements = play_to_the_flag(MountainCarEnergyMeasurements(gym.make("MountainCar-v0")))
    positions, velocities = np.meshgrid(np.linspace(-1.2, 0.5, 300, endpoint=False), np.linspace(-0.07, 0.07, 300))
    every_state = MountainCarMeasure(["energy"]).of_state(positions, velocities, np.zeros_like(positions))
    assert measurements[-1][2] >= every_state.max() > measurements[-2][2]
