"""
ViZDoom health gathering (the DFP paper's D1): mean health at episode end of the greedy policy,
and the mean episode length (how long it survives), after ``--steps`` env steps, for DFP
(``CnnPolicy``, the shipped hyperparameters), SB3's DQN at the same budget, and a random policy.
The paper's DFP reaches 97.7 after 50M+ steps. Needs the ``[vizdoom]`` extra::

    python benchmarks/vizdoom_health.py --algo random dfp dqn --steps 20000 --out docs/results/vizdoom_health.jsonl
"""

import argparse
from typing import Any

import numpy as np
import torch as th
from benchmark_utils import add_run_arguments, load_entry, make_env, make_model, report
from stable_baselines3 import DQN
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.vec_env import VecEnv

from sb3_dfp.common.contract import MEASUREMENTS_KEY

ENV_ID = "VizdoomDFP-HealthGathering-v1"
# SB3's DQN with the RL Zoo's Atari settings, learning from 1k steps on (the zoo: 100k) for the budget
DQN_KWARGS = dict(
    policy="MultiInputPolicy",
    buffer_size=100_000,
    learning_rate=1e-4,
    batch_size=32,
    learning_starts=1_000,
    target_update_interval=1_000,
    train_freq=4,
    gradient_steps=1,
    exploration_fraction=0.1,
    exploration_final_eps=0.01,
    optimize_memory_usage=False,
)


class RandomAgent:
    """Uniformly random actions, with SB3's ``predict`` signature for ``evaluate_policy``."""

    def __init__(self, env: VecEnv) -> None:
        self.env = env

    def predict(self, observation: Any, state: Any = None, episode_start: Any = None, deterministic: bool = False) -> Any:
        return np.array([self.env.action_space.sample() for _ in range(self.env.num_envs)]), None


def health_at_episode_end(agent: BaseAlgorithm | RandomAgent, env: VecEnv, n_episodes: int) -> tuple[list[float], list[int]]:
    """The health at each episode's end (0 for a death), and the episode lengths (survival)."""
    healths = []

    def record(local_vars: dict[str, Any], global_vars: dict[str, Any]) -> None:
        # The last observation (sb3_dfp.envs.vizdoom.GameEpisodeEnd reads the game's own health)
        if local_vars["done"]:
            final_health = float(local_vars["info"]["terminal_observation"][MEASUREMENTS_KEY][0])
            healths.append(max(final_health, 0.0))

    _, lengths = evaluate_policy(
        agent,  # type: ignore[arg-type]
        env,
        n_eval_episodes=n_episodes,
        deterministic=True,
        callback=record,
        return_episode_rewards=True,
    )
    return healths, list(lengths)  # type: ignore[arg-type]


def run(algo: str, seed: int, args: argparse.Namespace) -> dict[str, Any]:
    entry = load_entry("dfp", ENV_ID, args.hyperparams if algo == "dfp" else None)
    env = make_env(entry, ENV_ID, seed)
    agent: BaseAlgorithm | RandomAgent
    if algo == "random":
        agent = RandomAgent(env)
    elif algo == "dfp":
        agent = make_model("dfp", entry, env, seed)
    else:
        agent = DQN(env=env, seed=seed, **DQN_KWARGS)  # type: ignore[arg-type]
    if algo != "random":
        agent.learn(args.steps)
    healths, lengths = health_at_episode_end(agent, make_env(entry, ENV_ID, seed + 10_000), args.eval_episodes)
    return {
        "algo": algo,
        "seed": seed,
        "steps": 0 if algo == "random" else args.steps,
        "mean_health": round(float(np.mean(healths)), 2),
        "mean_episode_length": round(float(np.mean(lengths)), 1),
        "healths": healths,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--algo", nargs="+", default=["random", "dfp", "dqn"], choices=["random", "dfp", "dqn"])
    parser.add_argument("--steps", type=int, default=20_000, help="env steps (each repeats the action frame_skip times)")
    parser.add_argument("--eval-episodes", type=int, default=20)
    add_run_arguments(parser, default_seeds=[0])
    args = parser.parse_args()
    th.set_num_threads(1)

    for algo in args.algo:
        for seed in args.seeds:
            report(run(algo, seed, args), args.out)


if __name__ == "__main__":
    main()
