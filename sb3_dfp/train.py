"""
Train DFP on an env with the project's defaults and report the greedy policy's evaluation.

    python -m sb3_dfp.train --env MountainCar-v0 --n-timesteps 50000
"""

import argparse
from typing import Any, NamedTuple

import gymnasium as gym
import torch as th
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.evaluation import evaluate_policy

from sb3_dfp import DFP, MeasurementWrapper
from sb3_dfp.envs import MountainCarMeasurements


class EnvSetup(NamedTuple):
    """An env's DFP measurements (a wrapper and its kwargs) and the DFP settings that go with them."""

    wrapper: type[gym.Wrapper] = MeasurementWrapper
    wrapper_kwargs: dict[str, Any] | None = None
    dfp_kwargs: dict[str, Any] | None = None


# Envs with their own measurements; any other env uses its cumulative reward as the one measurement
ENV_SETUPS = {
    "MountainCar-v0": EnvSetup(
        MountainCarMeasurements,
        # The thesis' [position, velocity, return] never sees the flag within 32 steps from the valley;
        # the mechanical energy changes within the horizon while the car swings up
        dict(measurements=("position", "velocity", "energy", "return"), goal=(0.0, 0.0, 1.0, 1.0)),
        dict(measurement_scales=(0.5, 0.05, 0.0005, 10.0), batch_size=128, train_freq=16, gradient_steps=8),
    ),
}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--env", default="MountainCar-v0", help="gymnasium env id")
    parser.add_argument("--n-timesteps", type=int, default=50_000, help="training steps")
    parser.add_argument("--n-envs", type=int, default=1, help="parallel envs")
    parser.add_argument("--eval-episodes", type=int, default=20, help="greedy evaluation episodes")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--save-path", default=None, help="where to save the model (.zip)")
    parser.add_argument("-v", "--verbose", type=int, default=1)
    args = parser.parse_args()
    # Small networks: one thread is faster than several
    th.set_num_threads(1)

    setup = ENV_SETUPS.get(args.env, EnvSetup())
    env, eval_env = (
        make_vec_env(args.env, n_envs=n_envs, seed=seed, wrapper_class=setup.wrapper, wrapper_kwargs=setup.wrapper_kwargs)
        for n_envs, seed in ((args.n_envs, args.seed), (1, args.seed + 1000))
    )
    model = DFP("MlpPolicy", env, seed=args.seed, verbose=args.verbose, **(setup.dfp_kwargs or {}))
    model.learn(args.n_timesteps, progress_bar=args.verbose > 0)
    mean_reward, std_reward = evaluate_policy(model, eval_env, n_eval_episodes=args.eval_episodes)
    print(f"{args.env}: mean reward {mean_reward:.1f} +/- {std_reward:.1f} over {args.eval_episodes} greedy episodes")
    if args.save_path:
        model.save(args.save_path)


if __name__ == "__main__":
    main()
