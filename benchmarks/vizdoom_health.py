r"""
ViZDoom health gathering, the DFP paper's D1 (``--env d1``) and D2 (``--env d2``, the "supreme"
map with poison vials): mean health at episode end of the greedy policy, and the mean episode
length (how long it survives), after ``--steps`` env steps (default: the DFP entry's
``n_timesteps``, for every agent), for DFP (``CnnPolicy``, the shipped
hyperparameters), SB3's DQN and PPO at the same budget, and a random policy; with the training's
wall-clock time. With ``--eval-every N`` the greedy policy is also tested every N steps while it
trains (whether what it learned early is kept; the tests' time is not counted as training time).
The paper's DFP reaches 97.7 (D1) and 84.1 (D2) after 50M+ steps. Needs the ``[vizdoom]`` extra::

    python benchmarks/vizdoom_health.py --env d1 --algo random dfp dqn ppo --eval-every 10000 \
        --out docs/results/vizdoom_health_60k.jsonl
"""

import argparse
import time
from typing import Any

import numpy as np
import torch as th
from benchmark_utils import add_run_arguments, load_entry, make_env, make_model, manifest, report, resolved_hyperparameters
from stable_baselines3 import DQN, PPO
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.vec_env import VecEnv

from sb3_dfp import evaluate_goals

ENV_IDS = {"d1": "VizdoomDFP-HealthGathering-v1", "d2": "VizdoomDFP-HealthGatheringSupreme-v1"}
# The envs' own goal: the health, their one measurement
HEALTH_GOAL = [1.0]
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
# SB3's PPO with the RL Zoo's Atari settings, for one env (the zoo: 8 envs of 128 steps)
PPO_KWARGS = dict(
    policy="MultiInputPolicy",
    n_steps=1024,
    n_epochs=4,
    batch_size=256,
    learning_rate=2.5e-4,
    clip_range=0.1,
    ent_coef=0.01,
    vf_coef=0.5,
)


class RandomAgent:
    """Uniformly random actions, with SB3's ``predict`` signature for ``evaluate_policy``."""

    def __init__(self, env: VecEnv) -> None:
        self.env = env

    def predict(self, observation: Any, state: Any = None, episode_start: Any = None, deterministic: bool = False) -> Any:
        return np.array([self.env.action_space.sample() for _ in range(self.env.num_envs)]), None


def health_at_episode_end(agent: BaseAlgorithm | RandomAgent, env: VecEnv, n_episodes: int) -> tuple[list[float], list[int]]:
    """The health at each episode's end (0 for a death), and the episode lengths (survival)."""
    # (The last measurements: sb3_dfp.envs.vizdoom.GameEpisodeEnd reads the game's own health)
    (evaluation,) = evaluate_goals(agent, env, [HEALTH_GOAL], n_eval_episodes=n_episodes)
    return np.maximum(evaluation.final_measurements[:, 0], 0.0).tolist(), evaluation.episode_lengths.tolist()


class HealthCurve(BaseCallback):
    """
    Tests the greedy policy every ``every`` steps while it trains (``health_at_episode_end`` on its
    own env), and keeps the time the tests take apart from the training's.
    """

    def __init__(self, env: VecEnv, every: int, n_episodes: int) -> None:
        super().__init__()
        self.env, self.every, self.n_episodes = env, every, n_episodes
        self.evaluations: list[dict[str, float]] = []
        self.seconds = 0.0

    def _on_step(self) -> bool:
        if self.n_calls % self.every == 0:
            start = time.perf_counter()
            healths, lengths = health_at_episode_end(self.model, self.env, self.n_episodes)
            self.evaluations.append(
                {
                    "steps": self.num_timesteps,
                    "mean_health": round(float(np.mean(healths)), 2),
                    "mean_episode_length": round(float(np.mean(lengths)), 1),
                }
            )
            self.seconds += time.perf_counter() - start
        return True


def run(algo: str, seed: int, args: argparse.Namespace) -> dict[str, Any]:
    env_id = ENV_IDS[args.env]
    entry = load_entry("dfp", env_id, args.hyperparams if algo == "dfp" else None)
    steps = args.steps or int(entry["n_timesteps"])
    env = make_env(entry, env_id, seed)
    agent: BaseAlgorithm | RandomAgent
    if algo == "random":
        agent = RandomAgent(env)
    elif algo == "dfp":
        agent = make_model("dfp", entry, env, seed)
    else:
        baseline, kwargs = (DQN, DQN_KWARGS) if algo == "dqn" else (PPO, PPO_KWARGS)
        agent = baseline(env=env, seed=seed, **kwargs)  # type: ignore[arg-type]
    curve = None
    start = time.perf_counter()
    if algo != "random":
        if args.eval_every:
            curve = HealthCurve(make_env(entry, env_id, seed + 10_000), args.eval_every, args.eval_episodes)
        agent.learn(steps, callback=curve)
    train_seconds = time.perf_counter() - start - (curve.seconds if curve else 0.0)
    healths, lengths = health_at_episode_end(agent, make_env(entry, env_id, seed + 10_000), args.eval_episodes)
    result = {
        "env": env_id,
        "algo": algo,
        "seed": seed,
        "steps": 0 if algo == "random" else steps,
        "train_seconds": round(train_seconds),
        "mean_health": round(float(np.mean(healths)), 2),
        "mean_episode_length": round(float(np.mean(lengths)), 1),
        "healths": healths,
    }
    if curve is not None:
        result["evaluations"] = curve.evaluations
    hyperparameters = {} if isinstance(agent, RandomAgent) else resolved_hyperparameters(agent)
    result["manifest"] = manifest([seed], hyperparameters, env=env_id, steps=result["steps"])
    return result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--env", choices=sorted(ENV_IDS), default="d1", help="D1 (health gathering) or D2 (supreme)")
    parser.add_argument("--algo", nargs="+", default=["random", "dfp", "dqn"], choices=["random", "dfp", "dqn", "ppo"])
    parser.add_argument(
        "--steps", type=int, default=None, help="env steps, each repeats the action frame_skip times (default: the entry's)"
    )
    parser.add_argument("--eval-episodes", type=int, default=20)
    parser.add_argument(
        "--eval-every", type=int, default=0, help="also test every N steps while training (0: at the end only)"
    )
    add_run_arguments(parser, default_seeds=[0])
    args = parser.parse_args()
    th.set_num_threads(1)

    for algo in args.algo:
        for seed in args.seeds:
            report(run(algo, seed, args), args.out)


if __name__ == "__main__":
    main()
