"""
Sample efficiency on MountainCar-v0: env steps until the greedy policy's mean reward over
``--eval-episodes`` episodes first reaches -110 (the thesis' "solved"), for several seeds, and
whether it stays solved: every run trains for its whole budget, and reports the final policy's
mean reward and the fraction of the evaluations after the first solve that are still >= -110.
It also times the training up to the first solve (wall-clock, the evaluations' time excluded and
reported apart), so that algorithms compare per problem solved, not only per env step.

Each algorithm runs with its shipped hyperparameters and budget (``n_timesteps``): DFP and
EnsembleDFP from this project's ``hyperparams/*.yml``, DQN and QR-DQN from the RL Zoo's tuned
files (120k steps). Evaluations go to
``--log-folder/<algo>/seed_<n>/evaluations.npz`` (SB3's EvalCallback), for the learning curves.

Steps are counted in env steps, by the training envs' Monitors: with an action repeat (DFP's
MountainCar entry acts every 4 env steps) a model's timestep is several env steps. The budget,
``--max-steps`` and ``--eval-every`` are the model's timesteps, as the zoo's ``n_timesteps``;
the env steps at each evaluation go to ``env_steps.npy`` beside ``evaluations.npz``.

    python benchmarks/sample_efficiency.py --algo dfp ensemble_dfp --seeds 0 1 2 3 4
    python benchmarks/sample_efficiency.py --algo dqn qrdqn --seeds 0 1 2 3 4 --eval-every 10000
"""

import argparse
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch as th
from benchmark_utils import (
    add_run_arguments,
    load_entry,
    make_env,
    make_model,
    manifest,
    monitored_env_steps,
    recorded_overrides,
    report,
    resolved_hyperparameters,
)
from stable_baselines3.common.callbacks import EvalCallback

ENV_ID = "MountainCar-v0"
SOLVED = -110.0


def first_solved(evaluations: Any) -> int | None:
    """Index of the first evaluation whose mean reward reaches -110 in an EvalCallback file, or None."""
    solved = np.flatnonzero(evaluations["results"].mean(axis=1) >= SOLVED)
    return int(solved[0]) if len(solved) else None


def stayed_solved(evaluations: Any) -> float | None:
    """Fraction of the evaluations after the first solve that are still >= -110 (None: no solve, or none after it)."""
    first = first_solved(evaluations)
    later = evaluations["results"].mean(axis=1)[first + 1 :] if first is not None else []
    return round(float(np.mean(np.asarray(later) >= SOLVED)), 3) if len(later) else None


class TimedEvalCallback(EvalCallback):
    """
    SB3's EvalCallback that also records, at each evaluation, the training time so far (its own
    time excluded) and the env steps taken so far (the training envs' Monitors' count).
    """

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.training_seconds: list[float] = []
        self.env_steps: list[int] = []
        self.evaluation_seconds = 0.0

    def _on_training_start(self) -> None:
        super()._on_training_start()
        self.start = time.perf_counter()

    def _on_step(self) -> bool:
        if not (self.eval_freq > 0 and self.n_calls % self.eval_freq == 0):
            return super()._on_step()
        evaluation_start = time.perf_counter()
        self.training_seconds.append(evaluation_start - self.start - self.evaluation_seconds)
        self.env_steps.append(monitored_env_steps(self.training_env))
        continue_training = super()._on_step()
        self.evaluation_seconds += time.perf_counter() - evaluation_start
        return continue_training


def steps_to_solve(algo: str, seed: int, args: argparse.Namespace) -> dict[str, Any]:
    entry = load_entry(algo, ENV_ID, args.hyperparams)
    model = make_model(algo, entry, make_env(entry, ENV_ID, seed), seed)
    eval_env = make_env(entry, ENV_ID, seed + 10_000)
    log_path = args.log_folder / algo / f"seed_{seed}"
    # The entry's budget sets the schedules (exploration, learning-rate decay), as in the zoo
    budget = args.max_steps or int(entry["n_timesteps"])
    evaluation = TimedEvalCallback(
        eval_env,
        n_eval_episodes=args.eval_episodes,
        eval_freq=args.eval_every or budget // 8,
        log_path=str(log_path),
        verbose=0,
    )
    model.learn(budget, callback=evaluation)
    model.save(log_path / "model")  # the final policy, for pictures and diagnoses
    np.save(log_path / "env_steps.npy", evaluation.env_steps)
    results = np.load(log_path / "evaluations.npz")
    solved = first_solved(results)
    return {
        "algo": algo,
        "seed": seed,
        "solved_at": None if solved is None else evaluation.env_steps[solved],
        # (to the millisecond: a short run's evaluation takes less than the 0.05 s that a tenth rounds away)
        "training_seconds_to_solve": None if solved is None else round(evaluation.training_seconds[solved], 3),
        "training_seconds": round(evaluation.training_seconds[-1], 3),
        "evaluation_seconds": round(evaluation.evaluation_seconds, 3),
        "best_mean_reward": round(float(results["results"].mean(axis=1).max()), 1),
        "final_mean_reward": round(float(results["results"][-1].mean()), 1),
        "final_at": evaluation.env_steps[-1],
        "stayed_solved": stayed_solved(results),
        "budget": int(budget),
        **recorded_overrides(args),
        "manifest": manifest([seed], resolved_hyperparameters(model), env=ENV_ID, zoo_entry=entry, budget=int(budget)),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--algo", nargs="+", default=["dfp"], help="dfp, ensemble_dfp, dqn, qrdqn")
    parser.add_argument("--max-steps", type=int, default=None, help="training budget (default: the entry's n_timesteps)")
    parser.add_argument("--eval-every", type=int, default=None, help="timesteps (default: an eighth of the budget)")
    parser.add_argument("--eval-episodes", type=int, default=100)
    parser.add_argument("--log-folder", type=Path, default=Path("benchmark_logs"))
    add_run_arguments(parser, default_seeds=[0, 1, 2, 3, 4])
    args = parser.parse_args()
    th.set_num_threads(1)

    for algo in args.algo:
        steps, seconds, final_solved = [], [], 0
        for seed in args.seeds:
            result = steps_to_solve(algo, seed, args)
            report(result, args.out)
            steps.append(np.inf if result["solved_at"] is None else result["solved_at"])
            seconds.append(np.inf if result["solved_at"] is None else result["training_seconds_to_solve"])
            final_solved += result["final_mean_reward"] >= SOLVED
        print(
            f"{algo}: {np.isfinite(steps).sum()}/{len(steps)} seeds ever solve (median first solve {np.median(steps):.0f} "
            f"env steps, {np.median(seconds):.0f} s of training), {final_solved}/{len(steps)} solved at the end"
        )


if __name__ == "__main__":
    main()
