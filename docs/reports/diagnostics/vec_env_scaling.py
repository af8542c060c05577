r"""
How DFP's training scales with the number of envs: env steps per second on an env (the medium map
by default; ``--env`` any env with an entry in ``hyperparams/dfp.yml``, e.g. ViZDoom's), with its
shipped entry, with 1, 2, 4 and 8 envs in SB3's ``SubprocVecEnv`` (one process per env) and, for
reference, ``DummyVecEnv`` (all envs in this process). ``--algo dfp dqn`` runs SB3's DQN
(``MultiInputPolicy``) beside DFP with DFP's batch size, buffer, train_freq, gradient steps and
learning start. The gradient steps grow with the number of
envs, so that every configuration replays each transition as often (the replay ratio of the entry:
``gradient_steps * batch_size / (train_freq * n_envs)`` stays the same); the same loop without
gradient steps (collection alone) is timed too. One torch thread in this process.

The configurations run alternately, ``--repeats`` rounds each, so that they share the machine's
load; the medians are reported, and their ratio to one env:

    PYTHONPATH=benchmarks python docs/reports/diagnostics/vec_env_scaling.py --steps 8000 --repeats 2
    PYTHONPATH=benchmarks python docs/reports/diagnostics/vec_env_scaling.py \
        --env VizdoomDFP-HealthGathering-v1 --algo dfp dqn \
        --n-envs 1 2 4 --vec-env SubprocVecEnv --steps 3000
"""

import argparse
import time

import numpy as np
import torch as th
from benchmark_utils import load_entry, make_env, make_model
from stable_baselines3 import DQN
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecEnv

from sb3_dfp import DFP

VEC_ENV_CLASSES: dict[str, type[VecEnv]] = {"SubprocVecEnv": SubprocVecEnv, "DummyVecEnv": DummyVecEnv}
# DFP's settings that DQN takes over, so that both make the same gradient steps on the same batches
MATCHED_SETTINGS = ("batch_size", "buffer_size", "train_freq", "gradient_steps", "learning_starts")


def make_contender(algo: str, entry: dict, env: VecEnv, seed: int) -> BaseAlgorithm:
    """DFP with its entry, or DQN with DFP's replay and update settings."""
    dfp = make_model("dfp", entry, env, seed)
    assert isinstance(dfp, DFP)
    if algo == "dfp":
        return dfp
    return DQN("MultiInputPolicy", env, seed=seed, **{name: getattr(dfp, name) for name in MATCHED_SETTINGS})


def steps_per_second(
    env_id: str, algo: str, vec_env_name: str, n_envs: int, collection_only: bool, steps: int, seed: int
) -> tuple[float, int]:
    """Env steps per second of one training run, and the number of gradient steps it made."""
    entry = load_entry("dfp", env_id)
    env = make_env(entry, env_id, seed, n_envs=n_envs, vec_env_cls=VEC_ENV_CLASSES[vec_env_name])
    model = make_contender(algo, entry, env, seed)
    # Each rollout collects train_freq steps in every env: as many more gradient steps keep the replay ratio
    model.gradient_steps = 0 if collection_only else model.gradient_steps * n_envs
    try:
        start = time.perf_counter()
        model.learn(steps)
        return steps / (time.perf_counter() - start), model._n_updates
    finally:
        env.close()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--env", default="MiniGridDFP-Medium-v0", help="an env with an entry in hyperparams/dfp.yml")
    parser.add_argument("--algo", nargs="+", default=["dfp"], choices=["dfp", "dqn"])
    parser.add_argument("--steps", type=int, default=8_000, help="env steps per run (all envs together)")
    parser.add_argument("--repeats", type=int, default=2, help="alternating rounds")
    parser.add_argument("--n-envs", type=int, nargs="+", default=[1, 2, 4, 8])
    parser.add_argument("--vec-env", nargs="+", default=list(VEC_ENV_CLASSES), choices=list(VEC_ENV_CLASSES))
    args = parser.parse_args()
    th.set_num_threads(1)

    configurations = [
        (algo, vec_env_name, n_envs, collection_only)
        for collection_only in (False, True)
        for vec_env_name in args.vec_env
        for n_envs in args.n_envs
        for algo in args.algo
    ]
    results: dict[tuple[str, str, int, bool], list[float]] = {configuration: [] for configuration in configurations}
    gradient_steps: dict[tuple[str, str, int, bool], int] = {}
    for round_index in range(args.repeats):
        for configuration in configurations:
            rate, gradient_steps[configuration] = steps_per_second(
                args.env, *configuration, steps=args.steps, seed=round_index
            )
            results[configuration].append(rate)
            algo, vec_env_name, n_envs, collection_only = configuration
            loop = "collection only" if collection_only else "training"
            print(f"round {round_index + 1}: {algo}, {loop}, {vec_env_name}, {n_envs} envs: {rate:.0f} steps/s", flush=True)

    print(f"\n{args.env}")
    print(
        f"{'algo':<5} {'loop':<16} {'vec env':<14} {'envs':>4} {'gradient steps':>14} {'steps/s (median)':>17} "
        f"{'x 1 env':>8} {'x DFP':>6}"
    )
    for configuration, values in results.items():
        algo, vec_env_name, n_envs, collection_only = configuration
        one_env = float(np.median(results[(algo, vec_env_name, args.n_envs[0], collection_only)]))
        median = float(np.median(values))
        dfp = results.get(("dfp", vec_env_name, n_envs, collection_only))
        versus_dfp = f"{median / float(np.median(dfp)):>6.2f}" if dfp else ""
        loop = "collection only" if collection_only else "training"
        updates = gradient_steps[configuration]
        print(
            f"{algo:<5} {loop:<16} {vec_env_name:<14} {n_envs:>4} {updates:>14} {median:>17.0f} {median / one_env:>8.2f} "
            f"{versus_dfp}"
        )


if __name__ == "__main__":
    main()
