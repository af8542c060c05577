"""
Training throughput (env steps per second) of DFP and EnsembleDFP against SB3's DQN and
sb3-contrib's QR-DQN on MountainCar-v0, at matched settings: batch 128, train_freq 16,
gradient_steps 8, learning_starts 1000, one torch thread; plus the collection-only speed of the
same loop (no gradient step: the ceiling), and the time to sample a batch from the
MultiHorizonReplayBuffer against SB3's DictReplayBuffer (and the EventReplayBuffer of
``event_replay_fraction=0.5``).
DFP also runs as shipped (its MountainCar entry: wider layers, batch 256, an action every 4 env
steps and 16 gradient steps per 16 actions, so 4 per 16 env steps), against the zoo's DQN whose
shipped entry is the matched settings, and with weight averaging (the policy's
``averaged_network``, moved towards the trained weights by ``polyak_update`` after every
gradient step).

The algorithms run alternately, ``--repeats`` rounds each, in this one process, so that they share
the machine's load; the ratio of the medians is the figure to report.

    python benchmarks/throughput.py --steps 20000 --repeats 3
"""

import argparse
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch as th
from benchmark_utils import load_entry, make_env, make_model, manifest, monitored_env_steps, report
from sb3_contrib import QRDQN
from stable_baselines3 import DQN
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.buffers import DictReplayBuffer

from sb3_dfp import DFP, EnsembleDFP, EventReplayBuffer
from sb3_dfp.envs import MountainCarMeasurements

ENV_ID = "MountainCar-v0"
MATCHED = dict(batch_size=128, train_freq=16, gradient_steps=8, learning_starts=1000, buffer_size=10_000)
# DFP's layer sizes at DQN's capacity ([256, 256] hidden units): modules of 64, streams of 256
DFP_SMALL_NET = dict(measurement_arch=[64, 64], goal_arch=[64, 64], stream_arch=[256])


def make_dqn(seed: int, algorithm: type[DQN] | type[QRDQN] = DQN) -> BaseAlgorithm:
    # The RL Zoo's tuned DQN (and QR-DQN) for MountainCar-v0, with the matched settings
    return algorithm(
        "MlpPolicy",
        gym.make(ENV_ID),
        learning_rate=4e-3,
        gamma=0.98,
        target_update_interval=600,
        exploration_fraction=0.2,
        exploration_final_eps=0.07,
        # The zoo's QR-DQN has 25 quantiles
        policy_kwargs=dict(net_arch=[256, 256], **({"n_quantiles": 25} if algorithm is QRDQN else {})),
        seed=seed,
        **MATCHED,
    )


def make_dfp(seed: int, policy_kwargs: dict | None = None, algorithm: type[DFP] = DFP, **kwargs: Any) -> BaseAlgorithm:
    return algorithm(
        "MlpPolicy",
        MountainCarMeasurements(gym.make(ENV_ID)),
        # The same exploration schedule as the DQN it is compared with
        exploration_fraction=0.2,
        exploration_final_eps=0.07,
        policy_kwargs=policy_kwargs,
        seed=seed,
        **MATCHED,
        **kwargs,
    )


def shipped_dfp(seed: int) -> BaseAlgorithm:
    """DFP with its MountainCar-v0 entry in ``hyperparams/dfp.yml``."""
    entry = load_entry("dfp", ENV_ID)
    return make_model("dfp", entry, make_env(entry, ENV_ID, seed), seed)


def steps_per_second(make_contender: Callable[[int], BaseAlgorithm], steps: int, seed: int) -> float:
    """Env steps per second over ``steps`` timesteps (more env steps than timesteps with an action repeat)."""
    model = make_contender(seed)
    start = time.perf_counter()
    model.learn(steps)
    seconds = time.perf_counter() - start
    assert model.env is not None
    return monitored_env_steps(model.env) / seconds


def collection_only(make_contender: Callable[[int], BaseAlgorithm]) -> Callable[[int], BaseAlgorithm]:
    """The contender's loop without gradient steps: acting, stepping and storing only."""

    def make(seed: int) -> BaseAlgorithm:
        model = make_contender(seed)
        model.gradient_steps = 0  # type: ignore[attr-defined]
        return model

    return make


def sampling_microseconds(batch_sizes: tuple[int, ...], n_samples: int = 2000) -> dict[int, dict[str, float]]:
    """Time to sample a batch of each size from a full buffer of 10000 MountainCar transitions."""

    def collected(event_replay_fraction: float) -> Any:
        # Collected without gradient steps: the timing depends on the buffer's shape, not on what the policy
        # learned. The same seed collects the same transitions into both buffers (the EventReplayBuffer of
        # event_replay_fraction > 0 records the measurement changes too)
        model = collection_only(lambda seed: make_dfp(seed, event_replay_fraction=event_replay_fraction))(0)
        model.learn(10_000)
        return model.replay_buffer

    ours, with_event_replay = collected(0.0), collected(0.5)
    assert isinstance(with_event_replay, EventReplayBuffer) and not isinstance(ours, EventReplayBuffer)
    theirs = DictReplayBuffer(10_000, ours.observation_space, ours.action_space, device="cpu")
    for key in ours.observations:
        theirs.observations[key][:] = ours.observations[key]
        theirs.next_observations[key][:] = ours.observations[key]
    theirs.full = True
    buffers = {
        "MultiHorizonReplayBuffer": ours,
        "DictReplayBuffer (SB3)": theirs,
        # MountainCar's measurements change at every step: the event draws' worst case
        "EventReplayBuffer, 0.5": with_event_replay,
    }
    timings: dict[int, dict[str, float]] = {}
    for batch_size in batch_sizes:
        seconds = dict.fromkeys(buffers, 0.0)
        # In alternating chunks, so that both see the same load on a shared machine
        for _ in range(n_samples // 100):
            for name, buffer in buffers.items():
                start = time.perf_counter()
                for _ in range(100):
                    buffer.sample(batch_size)
                seconds[name] += time.perf_counter() - start
        timings[batch_size] = {name: total / (n_samples // 100 * 100) * 1e6 for name, total in seconds.items()}
    return timings


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=20_000, help="timesteps per run (env steps, but for an action repeat)")
    parser.add_argument("--repeats", type=int, default=3, help="alternating rounds")
    parser.add_argument("--out", type=Path, default=None, help="JSON lines file to append the rounds and medians to")
    args = parser.parse_args()
    th.set_num_threads(1)

    contenders: dict[str, Callable[[int], BaseAlgorithm]] = {
        "DQN (zoo, [256, 256])": make_dqn,
        "DFP (thesis network)": make_dfp,
        "DFP (DQN-sized network)": lambda seed: make_dfp(seed, DFP_SMALL_NET),
        "DFP (shipped entry)": shipped_dfp,
        "DFP, weight averaging": lambda seed: make_dfp(seed, weight_averaging_tau=0.001),
        "EnsembleDFP (thesis network)": lambda seed: make_dfp(seed, algorithm=EnsembleDFP),
        "EnsembleDFP (DQN-sized)": lambda seed: make_dfp(seed, DFP_SMALL_NET, algorithm=EnsembleDFP),
        "QR-DQN (zoo's DQN settings)": lambda seed: make_dqn(seed, QRDQN),
        "DFP collection only (ceiling)": collection_only(make_dfp),
        "DFP collection only, DQN-sized": collection_only(lambda seed: make_dfp(seed, DFP_SMALL_NET)),
        "DQN collection only": collection_only(make_dqn),
    }
    results: dict[str, list[float]] = {name: [] for name in contenders}
    for round_index in range(args.repeats):
        for name, make_contender in contenders.items():
            results[name].append(steps_per_second(make_contender, args.steps, seed=round_index))
            print(f"round {round_index + 1}: {name}: {results[name][-1]:.0f} steps/s", flush=True)

    medians = {name: float(np.median(values)) for name, values in results.items()}
    baseline = medians["DQN (zoo, [256, 256])"]
    print(f"\n{'algorithm':<30} {'steps/s (median)':>17} {'x DQN':>7} {'x DFP':>7}")
    for name, median in medians.items():
        dfp_name = "DFP (DQN-sized network)" if "DQN-sized" in name else "DFP (thesis network)"
        versus_dfp = f"{median / medians[dfp_name]:>7.2f}" if name.startswith(("EnsembleDFP", "DFP, weight averaging")) else ""
        if name.startswith("DFP collection only"):
            versus_dfp = f"{median / medians['DQN collection only']:>7.2f} x DQN's collection"
        print(f"{name:<30} {median:>17.0f} {median / baseline:>7.2f} {versus_dfp}")
    print()
    sampling = sampling_microseconds((128, 256))
    for batch_size, timings in sampling.items():
        for name, microseconds in timings.items():
            print(f"sample({batch_size}), {name:<26} {microseconds:>7.0f} us")
        print(f"sample({batch_size}), ratio {timings['MultiHorizonReplayBuffer'] / timings['DictReplayBuffer (SB3)']:>22.2f}")
    if args.out is not None:
        result = {
            "steps_per_second": results,
            "medians": medians,
            "x_dqn": {name: round(median / baseline, 3) for name, median in medians.items()},
            "sample_microseconds": sampling,
        }
        seeds = list(range(args.repeats))  # round i trains every contender with seed i
        result["manifest"] = manifest(seeds, {"matched": MATCHED}, env=ENV_ID, steps=args.steps, repeats=args.repeats)
        report(result, args.out)


if __name__ == "__main__":
    main()
