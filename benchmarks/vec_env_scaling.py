"""
How DFP's training scales with the number of envs: env steps per second on the medium map (its
shipped entry) with 1, 2, 4 and 8 envs in SB3's ``SubprocVecEnv`` (one process per env) and, for
reference, ``DummyVecEnv`` (all envs in this process). The gradient steps grow with the number of
envs, so that every configuration replays each transition as often (the replay ratio of the entry:
``gradient_steps * batch_size / (train_freq * n_envs)`` stays the same); the same loop without
gradient steps (collection alone) is timed too. One torch thread in this process.

The configurations run alternately, ``--repeats`` rounds each, so that they share the machine's
load; the medians are reported, and their ratio to one env:

    python benchmarks/vec_env_scaling.py --steps 8000 --repeats 2
"""

import argparse
import time

import numpy as np
import torch as th
from benchmark_utils import load_entry, make_env, make_model
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecEnv

ENV_ID = "MiniGridDFP-Medium-v0"
VEC_ENV_CLASSES: dict[str, type[VecEnv]] = {"SubprocVecEnv": SubprocVecEnv, "DummyVecEnv": DummyVecEnv}


def steps_per_second(vec_env_name: str, n_envs: int, collection_only: bool, steps: int, seed: int) -> tuple[float, int]:
    """Env steps per second of one training run, and the number of gradient steps it made."""
    entry = load_entry("dfp", ENV_ID)
    env = make_env(entry, ENV_ID, seed, n_envs=n_envs, vec_env_cls=VEC_ENV_CLASSES[vec_env_name])
    model = make_model("dfp", entry, env, seed)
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
    parser.add_argument("--steps", type=int, default=8_000, help="env steps per run (all envs together)")
    parser.add_argument("--repeats", type=int, default=2, help="alternating rounds")
    parser.add_argument("--n-envs", type=int, nargs="+", default=[1, 2, 4, 8])
    parser.add_argument("--vec-env", nargs="+", default=list(VEC_ENV_CLASSES), choices=list(VEC_ENV_CLASSES))
    args = parser.parse_args()
    th.set_num_threads(1)

    configurations = [
        (vec_env_name, n_envs, collection_only)
        for collection_only in (False, True)
        for vec_env_name in args.vec_env
        for n_envs in args.n_envs
    ]
    results: dict[tuple[str, int, bool], list[float]] = {configuration: [] for configuration in configurations}
    gradient_steps: dict[tuple[str, int, bool], int] = {}
    for round_index in range(args.repeats):
        for configuration in configurations:
            rate, gradient_steps[configuration] = steps_per_second(*configuration, steps=args.steps, seed=round_index)
            results[configuration].append(rate)
            vec_env_name, n_envs, collection_only = configuration
            loop = "collection only" if collection_only else "training"
            print(f"round {round_index + 1}: {loop}, {vec_env_name}, {n_envs} envs: {rate:.0f} steps/s", flush=True)

    print(f"\n{'loop':<16} {'vec env':<14} {'envs':>4} {'gradient steps':>14} {'steps/s (median)':>17} {'x 1 env':>8}")
    for configuration, values in results.items():
        vec_env_name, n_envs, collection_only = configuration
        one_env = float(np.median(results[(vec_env_name, args.n_envs[0], collection_only)]))
        median = float(np.median(values))
        loop = "collection only" if collection_only else "training"
        updates = gradient_steps[configuration]
        print(f"{loop:<16} {vec_env_name:<14} {n_envs:>4} {updates:>14} {median:>17.0f} {median / one_env:>8.2f}")


if __name__ == "__main__":
    main()
