"""
Sample efficiency on MountainCar-v0: env steps until the greedy policy's mean reward over
``--eval-episodes`` episodes reaches -110 (the thesis' "solved"), for several seeds.

Each algorithm runs with its shipped hyperparameters: DFP and EnsembleDFP from this project's
``hyperparams/*.yml``, DQN and QR-DQN from the RL Zoo's tuned files. Evaluations go to
``--log-folder/<algo>/seed_<n>/evaluations.npz`` (SB3's EvalCallback), for the learning curves.

    python benchmarks/sample_efficiency.py --algo dfp --seeds 0 1 2 3 4 --max-steps 60000
"""

import argparse
import importlib
from pathlib import Path
from typing import Any

import numpy as np
import rl_zoo3
import torch as th
import yaml
from stable_baselines3.common.callbacks import EvalCallback, StopTrainingOnRewardThreshold
from stable_baselines3.common.env_util import make_vec_env

from sb3_dfp.zoo import ALGORITHMS, hyperparams_path

ENV_ID = "MountainCar-v0"
SOLVED = -110.0
# Zoo entries that are not constructor arguments
NOT_KWARGS = {"n_timesteps", "env_wrapper", "n_envs", "normalize", "frame_stack", "callback"}


def load_entry(algo: str) -> dict[str, Any]:
    """The algorithm's MountainCar-v0 entry: ours for DFP and EnsembleDFP, the RL Zoo's otherwise."""
    path = hyperparams_path(algo) if algo in ALGORITHMS else Path(rl_zoo3.__file__).parent / "hyperparams" / f"{algo}.yml"
    with open(path) as file:
        return yaml.load(file, Loader=yaml.UnsafeLoader)[ENV_ID]  # the zoo's files use !!float tags


def make_model(algo: str, seed: int) -> tuple[Any, Any]:
    entry = load_entry(algo)
    wrapper = None
    if "env_wrapper" in entry:
        module_name, class_name = entry["env_wrapper"].rsplit(".", 1)
        wrapper = getattr(importlib.import_module(module_name), class_name)
    env, eval_env = (make_vec_env(ENV_ID, n_envs=1, seed=s, wrapper_class=wrapper) for s in (seed, seed + 10_000))
    kwargs = {key: value for key, value in entry.items() if key not in NOT_KWARGS}
    if isinstance(kwargs.get("policy_kwargs"), str):
        kwargs["policy_kwargs"] = eval(kwargs["policy_kwargs"])  # the zoo's files write them as Python
    algorithm = ALGORITHMS[algo] if algo in ALGORITHMS else rl_zoo3.ALGOS[algo]
    return algorithm(env=env, seed=seed, **kwargs), eval_env


def steps_to_solve(algo: str, seed: int, max_steps: int, eval_every: int, eval_episodes: int, log_folder: Path) -> int | None:
    model, eval_env = make_model(algo, seed)
    evaluation = EvalCallback(
        eval_env,
        n_eval_episodes=eval_episodes,
        eval_freq=eval_every,
        log_path=str(log_folder / algo / f"seed_{seed}"),
        callback_on_new_best=StopTrainingOnRewardThreshold(SOLVED, verbose=0),
        verbose=0,
    )
    model.learn(max_steps, callback=evaluation)
    results = np.load(log_folder / algo / f"seed_{seed}" / "evaluations.npz")
    solved = np.flatnonzero(results["results"].mean(axis=1) >= SOLVED)
    return int(results["timesteps"][solved[0]]) if len(solved) else None


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--algo", nargs="+", default=["dfp"], help="dfp, ensemble_dfp, dqn, qrdqn")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    parser.add_argument("--max-steps", type=int, default=120_000, help="the zoo DQN's published budget")
    parser.add_argument("--eval-every", type=int, default=5_000)
    parser.add_argument("--eval-episodes", type=int, default=100)
    parser.add_argument("--log-folder", type=Path, default=Path("benchmark_logs"))
    args = parser.parse_args()
    th.set_num_threads(1)

    for algo in args.algo:
        steps = []
        for seed in args.seeds:
            steps.append(steps_to_solve(algo, seed, args.max_steps, args.eval_every, args.eval_episodes, args.log_folder))
            print(f"{algo} seed {seed}: {'not solved' if steps[-1] is None else f'solved at {steps[-1]} steps'}", flush=True)
        solved = [s for s in steps if s is not None]
        median = f"{np.median([s if s is not None else np.inf for s in steps]):.0f}"
        print(f"{algo}: {len(solved)}/{len(steps)} seeds solve within {args.max_steps} steps, median {median} steps")


if __name__ == "__main__":
    main()
