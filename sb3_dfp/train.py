"""
Train DFP on an env with the project's defaults and report the greedy policy's evaluation.

    python -m sb3_dfp.train --env MountainCar-v0 --n-timesteps 50000
"""

import argparse

import torch as th
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.evaluation import evaluate_policy

from sb3_dfp import DFP
from sb3_dfp.envs.setups import ENV_SETUPS, EnvSetup, make_dfp_env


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

    env, eval_env = (
        make_vec_env(make_dfp_env, n_envs=n_envs, seed=seed, env_kwargs=dict(env_id=args.env))
        for n_envs, seed in ((args.n_envs, args.seed), (1, args.seed + 1000))
    )
    dfp_kwargs = ENV_SETUPS.get(args.env, EnvSetup()).dfp_kwargs or {}
    model = DFP("MlpPolicy", env, seed=args.seed, verbose=args.verbose, **dfp_kwargs)
    model.learn(args.n_timesteps, progress_bar=args.verbose > 0)
    mean_reward, std_reward = evaluate_policy(model, eval_env, n_eval_episodes=args.eval_episodes)
    print(f"{args.env}: mean reward {mean_reward:.1f} +/- {std_reward:.1f} over {args.eval_episodes} greedy episodes")
    if args.save_path:
        model.save(args.save_path)


if __name__ == "__main__":
    main()
