"""
What pure energy pumping scores on MountainCar-v0: the car always pushes in the direction it moves
(right when at rest), which gains mechanical energy at every step, the most a policy led by the
energy's short-term changes does. Mean and spread of the episode return over ``--episodes`` starts,
with one action per env step and with DFP's entry's action repeat.

    PYTHONPATH=benchmarks python docs/reports/diagnostics/mountain_car_energy_pumping.py --episodes 200
"""

import argparse
from pathlib import Path

import gymnasium as gym
import numpy as np
from benchmark_utils import report
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.evaluation import evaluate_policy

PUSH_LEFT, PUSH_RIGHT = 0, 2


class PushWithTheVelocity:
    """A policy in SB3's ``predict()`` form, for ``evaluate_policy``, on MountainCar's [position, velocity]."""

    def predict(self, observation: np.ndarray, *args, **kwargs) -> tuple[np.ndarray, None]:
        return np.where(observation[:, 1] >= 0.0, PUSH_RIGHT, PUSH_LEFT), None


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--episodes", type=int, default=200)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--action-repeats", type=int, nargs="+", default=[1, 4])
    parser.add_argument("--out", type=Path, default=None)
    args = parser.parse_args()

    for repeat in args.action_repeats:
        # (a repeat of 1 is the plain env)
        env = make_vec_env(
            "MountainCar-v0", seed=args.seed, wrapper_class=gym.wrappers.RepeatAction, wrapper_kwargs=dict(num_repeats=repeat)
        )
        returns, _ = evaluate_policy(PushWithTheVelocity(), env, n_eval_episodes=args.episodes, return_episode_rewards=True)
        report(
            {
                "policy": "push with the velocity",
                "action_repeat": repeat,
                "episodes": args.episodes,
                "mean_reward": round(float(np.mean(returns)), 2),
                "std_reward": round(float(np.std(returns)), 2),
                "best": float(np.max(returns)),
                "worst": float(np.min(returns)),
            },
            args.out,
        )


if __name__ == "__main__":
    main()
