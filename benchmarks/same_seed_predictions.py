"""
Same seed, same numbers: train every shipped hyperparameter entry briefly through the RL Zoo on a
fixed seed and record what the model predicts on fixed observations, so that two commits (a
refactor before and after) can be compared prediction for prediction.

    python benchmarks/same_seed_predictions.py record --out before.npz
    python benchmarks/same_seed_predictions.py compare before.npz after.npz
"""

import argparse
import copy
import subprocess
import sys
import tempfile
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch as th
from benchmark_utils import read_entries

from sb3_dfp.zoo import ALGORITHMS

# Observations drawn from the model's observation space, the same for both commits
N_OBSERVATIONS = 16


def train(algo: str, env_id: str, n_timesteps: int, seed: int, folder: Path) -> Path:
    """The model the zoo trains for the entry in ``n_timesteps`` steps on ``seed``."""
    command = [
        sys.executable, "-m", "rl_zoo3.train", "--algo", algo, "--env", env_id, "-n", str(n_timesteps),
        "--seed", str(seed), "--num-threads", "1", "-f", str(folder), "--eval-freq", "-1", "--log-interval", "-1",
    ]  # fmt: skip
    subprocess.run(command, check=True, stdout=subprocess.DEVNULL)
    return folder / algo / f"{env_id}_1" / f"{env_id}.zip"


def fixed_observations(space: gym.spaces.Dict) -> dict[str, np.ndarray]:
    """
    ``N_OBSERVATIONS`` draws of each entry of the space, each from its own copy seeded by its place, float
    Boxes as float32 ones: the draws depend neither on the measurements' dtype nor on entries sharing a Box.
    """
    observation = {}
    for index, (key, entry) in enumerate(space.spaces.items()):
        floats = isinstance(entry, gym.spaces.Box) and np.issubdtype(entry.dtype, np.floating)
        draws = gym.spaces.Box(entry.low, entry.high, entry.shape, np.float32) if floats else copy.deepcopy(entry)
        draws.seed(index)
        observation[key] = np.stack([draws.sample() for _ in range(N_OBSERVATIONS)]).astype(entry.dtype)
    return observation


def predictions(algo: str, path: Path) -> dict[str, np.ndarray]:
    """The trained and the acting weights' predictions, and the greedy actions, on the fixed observations."""
    model = ALGORITHMS[algo].load(path, device="cpu")
    observation = fixed_observations(model.observation_space)
    obs_tensor, _ = model.policy.obs_to_tensor(observation)
    with th.no_grad():
        trained = model.policy(obs_tensor).numpy()
    result = {
        "trained": trained,
        "acting": model.predict_future(observation),
        "actions": model.predict(observation, deterministic=True)[0],
    }
    if hasattr(model, "predict_member_futures"):
        result["members"] = model.predict_member_futures(observation)
    return result


def record(args: argparse.Namespace) -> None:
    arrays = {}
    for algo in args.algo:
        for env_id in read_entries(algo):
            if args.env and env_id not in args.env:
                continue
            with tempfile.TemporaryDirectory() as folder:
                path = train(algo, env_id, args.n_timesteps, args.seed, Path(folder))
                for name, value in predictions(algo, path).items():
                    arrays[f"{algo}/{env_id}/{name}"] = value
            print(f"{algo} {env_id}: recorded", flush=True)
    np.savez(args.out, **arrays)


def compare(args: argparse.Namespace) -> None:
    before, after = np.load(args.before), np.load(args.after)
    for key in sorted(set(before) | set(after)):
        if key not in before or key not in after:
            print(f"{key}: only in {'before' if key in before else 'after'}")
            continue
        old, new = before[key], after[key]
        if old.shape != new.shape:
            print(f"{key}: shapes differ, {old.shape} against {new.shape}")
        elif np.array_equal(old, new):
            print(f"{key}: identical")
        else:
            scale = max(float(np.abs(old).max()), 1e-12)
            print(f"{key}: max |difference| {np.abs(old - new).max():.3g} (relative to the largest value: "
                  f"{np.abs(old - new).max() / scale:.3g})")  # fmt: skip


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    commands = parser.add_subparsers(dest="command", required=True)
    record_parser = commands.add_parser("record", help="train every entry briefly and record its predictions")
    record_parser.add_argument("--algo", nargs="+", default=list(ALGORITHMS), choices=list(ALGORITHMS))
    record_parser.add_argument("--env", nargs="*", default=[], help="only these env ids (default: every entry)")
    record_parser.add_argument("--n-timesteps", type=int, default=2000)
    record_parser.add_argument("--seed", type=int, default=0)
    record_parser.add_argument("--out", type=Path, required=True)
    compare_parser = commands.add_parser("compare", help="compare two recordings")
    compare_parser.add_argument("before", type=Path)
    compare_parser.add_argument("after", type=Path)
    parsed = parser.parse_args()
    record(parsed) if parsed.command == "record" else compare(parsed)
