"""
Where the benchmark's CartPole-v1 episodes end: for each saved final model of a run of
``benchmarks/zoo_benchmark.py`` (its zoo log folder), the greedy episodes from the benchmark's
starts (episode i from ``reset(seed=10000 + i)``), and for each the length, the cart's position
and the pole's angle at the end. An episode that ends short of 500 steps with the cart near the
track's edge (|x| close to 2.4) had drifted there.

One JSON line per model::

    PYTHONPATH=benchmarks python docs/reports/diagnostics/cartpole_episode_ends.py \\
        docs/results/cartpole_entry/return_only_fresh/CartPole-v1/dfp_50000/seed_20[34] \\
        --out docs/reports/data/cartpole_episode_ends.jsonl
"""

import argparse
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch as th
from benchmark_utils import report
from rl_zoo3 import ALGOS
from zoo_benchmark import EVALUATION_SEED

from sb3_dfp import MeasurementWrapper
from sb3_dfp.envs import CartPoleMeasurements
from sb3_dfp.zoo import register

ENV_ID = "CartPole-v1"


def episode_ends(run_folder: Path, episodes: int) -> dict:
    """The greedy episodes of the run's final model: length, cart position and pole angle at the end."""
    (model_path,) = run_folder.glob(f"*/{ENV_ID}_*/{ENV_ID}.zip")
    algo = model_path.parts[-3]
    model = ALGOS[algo].load(model_path)
    env = gym.make(ENV_ID)
    if algo == "dfp":  # the entry's measurements: the return alone (before 1.0's entry), or the edge distance too
        one_measurement = model.observation_space["measurements"].shape == (1,)
        env = MeasurementWrapper(env) if one_measurement else CartPoleMeasurements(env)
    ends = []
    for episode in range(episodes):
        observation, _ = env.reset(seed=EVALUATION_SEED + episode)
        length, done = 0, False
        while not done:
            action, _ = model.predict(observation, deterministic=True)
            observation, _, terminated, truncated, _ = env.step(action)
            length, done = length + 1, terminated or truncated
        position, _, angle, _ = env.unwrapped.state
        ends.append({"length": length, "cart_position": round(float(position), 3), "pole_angle": round(float(angle), 3)})
    short = [end for end in ends if end["length"] < 500]
    return {
        "run": run_folder.as_posix(),
        "algo": algo,
        "seed": int(run_folder.name.removeprefix("seed_")),
        "episodes": ends,
        "short_of_500": len(short),
        "short_with_the_cart_beyond_2": sum(abs(end["cart_position"]) > 2.0 for end in short),
        "mean_length": float(np.mean([end["length"] for end in ends])),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument(
        "runs", type=Path, nargs="+", help="the runs' folders (docs/results/benchmark/CartPole-v1/ALGO_BUDGET/seed_S)"
    )
    parser.add_argument("--episodes", type=int, default=20)
    parser.add_argument("--out", type=Path, default=None)
    args = parser.parse_args()
    register()
    th.set_num_threads(1)
    for run_folder in args.runs:
        report(episode_ends(run_folder, args.episodes), args.out)


if __name__ == "__main__":
    main()
