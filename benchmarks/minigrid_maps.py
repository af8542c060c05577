"""
The thesis' MiniGrid experiments with the shipped hyperparameters (``hyperparams/*.yml``):

- ``small``: greedy green goals per 100-step episode every ``--eval-every`` steps (optimum 20),
  the final evaluation, and whether every evaluation after the first optimum stays >= 19;
- ``medium``: one goal-agnostic model per seed (goals drawn per episode, the shipped entry),
  evaluated with the goals [1, 0], [0, 1], [1, 1], [1, -1] and [-1, 1] (green and blue goals per
  episode: does it follow the goal?); ``--train-goal 1 0`` trains with that fixed goal instead,
  the reference of the DFP paper's claim that goal-agnostic training loses little;
- ``large``: whether training ever reaches the blue goal (the hard-exploration test), and the
  green and blue goals per episode of the greedy policy at the end.

A model with weight averaging (``weight_averaging_tau`` < 1) is also tested with its trained
weights acting (``test_goals_trained_weights``): the same run, with and without the average.

Each run prints one JSON line per seed and algorithm, and appends it to ``--out``::

    python benchmarks/minigrid_maps.py large --algo dfp ensemble_dfp --seeds 0 1 2 3 4 --out docs/results/minigrid_large.jsonl
"""

import argparse
from pathlib import Path
from typing import Any

import numpy as np
import torch as th
from benchmark_utils import (
    GOAL_TEST_SEED,
    add_run_arguments,
    load_entry,
    make_env,
    make_model,
    manifest,
    recorded_overrides,
    report,
    resolved_hyperparameters,
)
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback, CallbackList, CheckpointCallback, EvalCallback

from sb3_dfp import evaluate_goals

ENV_IDS = {"small": "MiniGridDFP-Small-v0", "medium": "MiniGridDFP-Medium-v0", "large": "MiniGridDFP-Large-v0"}
# The goals asked for at test time, [green, blue] weights
TEST_GOALS = {
    "medium": [[1.0, 0.0], [0.0, 1.0], [1.0, 1.0], [1.0, -1.0], [-1.0, 1.0]],
    "large": [[0.0, 1.0], [1.0, 1.0]],
}
# The small map's optimum (green goals per 100-step episode), and what counts as keeping it
SMALL_MAP_OPTIMUM, SMALL_MAP_KEPT = 20, 19


def first_optimum_and_kept(green_goals: np.ndarray) -> tuple[int | None, bool]:
    """The index of the first evaluation at the small map's optimum, and whether every later one stays >= 19."""
    optimal = np.flatnonzero(green_goals >= SMALL_MAP_OPTIMUM)
    if not len(optimal):
        return None, False
    return int(optimal[0]), bool((green_goals[optimal[0] :] >= SMALL_MAP_KEPT).all())


class GoalsReachedLog(BaseCallback):
    """Counts the goals of each colour reached during training, and the blue ones per episode that had any."""

    def __init__(self) -> None:
        super().__init__()
        self.goals_reached = np.zeros(2)
        self.blue_episodes: list[tuple[int, int]] = []  # (step of the episode's end, blue goals in it)

    @property
    def first_blue_step(self) -> int | None:
        return self.blue_episodes[0][0] if self.blue_episodes else None

    def _on_step(self) -> bool:
        for info, done in zip(self.locals["infos"], self.locals["dones"], strict=True):
            if done:
                self.goals_reached += info["goals_reached"]
                if info["goals_reached"][1] > 0:
                    self.blue_episodes.append((self.num_timesteps, int(info["goals_reached"][1])))
        return True


def run(map_name: str, algo: str, seed: int, args: argparse.Namespace) -> dict[str, Any]:
    env_id = ENV_IDS[map_name]
    entry = load_entry(algo, env_id, args.hyperparams)
    train_goal = {} if args.train_goal is None else dict(goal=args.train_goal, goal_space=None)
    model = make_model(algo, entry, make_env(entry, env_id, seed, **train_goal), seed)
    goals_log = GoalsReachedLog()
    log_path = args.log_folder / map_name / algo / f"seed_{seed}"
    callbacks: list[BaseCallback] = [goals_log]
    if map_name == "small":
        # The small map's reward is the green goals reached: SB3's evaluation counts them
        eval_env = make_env(entry, env_id, seed + 10_000)
        callbacks = [EvalCallback(eval_env, n_eval_episodes=1, eval_freq=args.eval_every, log_path=str(log_path), verbose=0)]
    if args.checkpoint_every:
        # Models along the training, e.g. for docs/reports/diagnostics/ensemble_exploration.py
        callbacks.append(CheckpointCallback(args.checkpoint_every, str(log_path / "checkpoints"), name_prefix="model"))
    steps = args.steps or int(entry["n_timesteps"])
    model.learn(steps, callback=CallbackList(callbacks))
    model.save(log_path / "model")  # for pictures and predictions (python -m sb3_dfp.visualize)
    result: dict[str, Any] = {"map": map_name, "algo": algo, "seed": seed, "steps": steps}
    if args.train_goal is not None:
        result["train_goal"] = args.train_goal
    result.update(recorded_overrides(args))
    if map_name == "small":
        evaluations = np.load(log_path / "evaluations.npz")
        green_goals = evaluations["results"].mean(axis=1)
        first_optimum, kept = first_optimum_and_kept(green_goals)
        result["eval_steps"] = evaluations["timesteps"].tolist()
        result["eval_green_goals"] = green_goals.tolist()
        result["first_optimum_step"] = None if first_optimum is None else int(evaluations["timesteps"][first_optimum])
        result["kept_after_optimum"] = kept
        result["final_green_goals"] = float(green_goals[-1])
    else:
        result["training_goals"] = goals_log.goals_reached.tolist()
        result["first_blue_step"] = goals_log.first_blue_step
        result["blue_episodes"] = goals_log.blue_episodes
        result["test_goals"] = test_goals(model, entry, env_id, TEST_GOALS[map_name], args.eval_episodes)
        if model.policy.averaged_network is not None:
            # The same run's trained weights acting, side by side with their average (the policy's
            # averaged_network): without it, the policy acts with its trained network
            trained = type(model).load(log_path / "model")
            trained.policy.averaged_network = None
            result["test_goals_trained_weights"] = test_goals(trained, entry, env_id, TEST_GOALS[map_name], args.eval_episodes)
    result["manifest"] = manifest([seed], resolved_hyperparameters(model), env=env_id, zoo_entry=entry, steps=steps)
    return result


def test_goals(
    model: BaseAlgorithm, entry: dict[str, Any], env_id: str, goals: list[list[float]], n_episodes: int
) -> dict[str, list[float]]:
    """Mean green and blue goals per episode of the greedy policy asked for each goal, keyed by the goal's text."""
    env = make_env(entry, env_id, seed=GOAL_TEST_SEED)
    evaluations = evaluate_goals(model, env, goals, n_eval_episodes=n_episodes, seed=GOAL_TEST_SEED)
    # The measurements are the goals of each colour reached, from 0 at the episode's start
    return {
        str(goal): [round(float(value), 2) for value in evaluation.measurement_changes.mean(axis=0)]
        for goal, evaluation in zip(goals, evaluations, strict=True)
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("map", choices=sorted(ENV_IDS))
    parser.add_argument("--algo", nargs="+", default=["dfp"], help="dfp, ensemble_dfp")
    parser.add_argument("--steps", type=int, default=None, help="training steps (default: the entry's n_timesteps)")
    parser.add_argument("--eval-every", type=int, default=5_000, help="small map: steps between evaluations")
    parser.add_argument("--eval-episodes", type=int, default=20, help="medium and large maps: test episodes per goal")
    parser.add_argument("--train-goal", type=float, nargs="+", default=None, help="train with this fixed goal")
    parser.add_argument("--checkpoint-every", type=int, default=0, help="save the model every N steps (0: only at the end)")
    parser.add_argument("--log-folder", type=Path, default=Path("benchmark_logs"))
    add_run_arguments(parser, default_seeds=[0, 1, 2, 3, 4])
    args = parser.parse_args()
    th.set_num_threads(1)

    for algo in args.algo:
        for seed in args.seeds:
            report(run(args.map, algo, seed, args), args.out)


if __name__ == "__main__":
    main()
