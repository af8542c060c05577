import gymnasium as gym
import numpy as np

from sb3_dfp.envs import MountainCarEnergyMeasurements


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
    env = gym.make("MountainCar-v0")
    measurements = play_to_the_flag(MountainCarEnergyMeasurements(env))
    # The largest mechanical energy of any state, from gymnasium's own constants (not the measure's)
    car = env.unwrapped
    positions, velocities = np.meshgrid(
        np.linspace(car.min_position, car.max_position, 500), np.linspace(-car.max_speed, car.max_speed, 500)
    )
    largest_swing = (car.gravity * np.sin(3 * positions) / 3 + velocities**2 / 2).max()
    assert measurements[-1][2] >= largest_swing > measurements[-2][2]
