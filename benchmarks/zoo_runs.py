"""
MountainCar-v0 runs of the README's main job, read back from the RL Zoo's log folders: for each
run, the first evaluation at -110 or better, the final one, and the fraction of the evaluations
after the first solve still >= -110 (as ``sample_efficiency.py`` reports them).

The zoo counts the model's timesteps; with an action repeat of ``--action-repeat`` env steps, the
env steps at each evaluation are computed from the training Monitor's episode lengths (each
finished episode of ``l`` env steps took ``ceil(l / repeat)`` timesteps, every timestep of the
open one ``repeat`` env steps).

    python -m rl_zoo3.train --algo dfp --env MountainCar-v0 --num-threads 1 --seed 49 \\
        --eval-freq 1250 --eval-episodes 100 --log-folder logs_49
    python benchmarks/zoo_runs.py logs_49 logs_50 --action-repeat 4 --out results.jsonl
"""

import argparse
from pathlib import Path

import numpy as np
import yaml
from benchmark_utils import report
from sample_efficiency import SOLVED, first_solved, stayed_solved
from stable_baselines3.common.monitor import load_results


def env_steps_at(timesteps: np.ndarray, episode_lengths: np.ndarray, action_repeat: int) -> np.ndarray:
    """Env steps taken when the model had taken each of ``timesteps``, from the finished episodes' lengths."""
    episode_timesteps = np.cumsum(np.ceil(episode_lengths / action_repeat).astype(int))
    episode_env_steps = np.cumsum(episode_lengths)
    finished = np.searchsorted(episode_timesteps, timesteps, side="right")
    done_timesteps = np.concatenate([[0], episode_timesteps])[finished]
    done_env_steps = np.concatenate([[0], episode_env_steps])[finished]
    return done_env_steps + action_repeat * (timesteps - done_timesteps)


def action_repeat_of(config_path: Path) -> int:
    """The env steps per action of a run, from the ``RepeatAction`` of the env_wrapper the zoo saved (1 without one)."""
    with open(config_path) as file:
        wrappers = dict(yaml.unsafe_load(file)).get("env_wrapper") or []
    for wrapper in wrappers if isinstance(wrappers, list) else [wrappers]:
        if isinstance(wrapper, dict) and "gymnasium.wrappers.RepeatAction" in wrapper:
            return int(wrapper["gymnasium.wrappers.RepeatAction"]["num_repeats"])
    return 1


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("log_folders", type=Path, nargs="+", help="the zoo's --log-folder of each run")
    parser.add_argument("--algo", default="dfp")
    parser.add_argument("--env", default="MountainCar-v0")
    parser.add_argument(
        "--action-repeat", type=int, default=None, help="env steps per model timestep (default: the run's RepeatAction, or 1)"
    )
    parser.add_argument("--out", type=Path, default=None, help="JSON lines file to append the results to")
    args = parser.parse_args()

    for log_folder in args.log_folders:
        for run in sorted((log_folder / args.algo).glob(f"{args.env}_*")):
            # The zoo saves its arguments as an OrderedDict, our own file: a trusted load
            with open(run / args.env / "args.yml") as file:
                seed = dict(yaml.unsafe_load(file))["seed"]
            evaluations = np.load(run / "evaluations.npz")
            action_repeat = args.action_repeat or action_repeat_of(run / args.env / "config.yml")
            env_steps = env_steps_at(evaluations["timesteps"], load_results(str(run))["l"].to_numpy(), action_repeat)
            means = evaluations["results"].mean(axis=1)
            solved = first_solved(evaluations)
            report(
                {
                    "algo": args.algo,
                    "seed": seed,
                    "run": str(run),
                    "solved_at": None if solved is None else int(env_steps[solved]),
                    "best_mean_reward": round(float(means.max()), 1),
                    "final_mean_reward": round(float(means[-1]), 1),
                    "final_at": int(env_steps[-1]),
                    "final_solved": bool(means[-1] >= SOLVED),
                    "stayed_solved": stayed_solved(evaluations),
                    "eval_episodes": evaluations["results"].shape[1],
                },
                args.out,
            )


if __name__ == "__main__":
    main()
