"""
DFP's goal at test time in its own domain: one model per seed trained on ViZDoom's defend_the_center
with goals drawn per episode in [0, 1]^3 over [ammo, health, kills]
(``VizdoomDFP-DefendTheCenter-v1``, the shipped hyperparameters), then tested greedily with fixed
goals: [0, 0, 1] (kill), [0, 1, 0] (survive), [1, 0, 0] (keep ammo) and [0.5, 0.5, 1]. Reported per
goal: the mean of each measurement at episode end (health 0 for a death) and the episode length.
Needs the ``[vizdoom]`` extra::

    python benchmarks/vizdoom_goals.py --seeds 0 1 --out docs/results/vizdoom_goals.jsonl
"""

import argparse
import time
from typing import Any

import numpy as np
import torch as th
from benchmark_utils import (
    add_run_arguments,
    load_entry,
    make_env,
    make_model,
    manifest,
    recorded_overrides,
    report,
    resolved_hyperparameters,
)

from sb3_dfp import evaluate_goals

ENV_ID = "VizdoomDFP-DefendTheCenter-v1"
MEASUREMENTS = ("ammo", "health", "kills")
TEST_GOALS = ([0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.5, 0.5, 1.0])


def run(seed: int, args: argparse.Namespace) -> dict[str, Any]:
    entry = load_entry("dfp", ENV_ID, args.hyperparams)
    model = make_model("dfp", entry, make_env(entry, ENV_ID, seed), seed)
    budget = args.steps or int(entry["n_timesteps"])
    start = time.perf_counter()
    model.learn(budget)
    result: dict[str, Any] = {
        "seed": seed,
        "steps": budget,
        "train_minutes": round((time.perf_counter() - start) / 60, 1),
        **recorded_overrides(args),
    }
    test_seed = seed + 10_000
    evaluations = evaluate_goals(model, make_env(entry, ENV_ID, test_seed), TEST_GOALS, args.eval_episodes, seed=test_seed)
    for goal, evaluation in zip(TEST_GOALS, evaluations, strict=True):
        finals = evaluation.final_measurements.copy()
        finals[:, 1] = np.maximum(finals[:, 1], 0.0)  # a dead player's health is <= 0
        result[str(goal)] = {
            name: round(float(value), 2) for name, value in zip(MEASUREMENTS, finals.mean(axis=0), strict=True)
        }
        result[str(goal)]["episode_length"] = round(float(np.mean(evaluation.episode_lengths)), 1)
    result["manifest"] = manifest([seed], resolved_hyperparameters(model), env=ENV_ID, zoo_entry=entry, steps=budget)
    return result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=None, help="training budget (default: the entry's n_timesteps)")
    parser.add_argument("--eval-episodes", type=int, default=10)
    add_run_arguments(parser, default_seeds=[0, 1])
    args = parser.parse_args()
    th.set_num_threads(1)
    for seed in args.seeds:
        report(run(seed, args), args.out)


if __name__ == "__main__":
    main()
