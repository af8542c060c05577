"""
Training throughput of two source trees of sb3-dfp side by side (a change before and after): each
setting trains in a fresh process of one tree, then of the other, ``--repeats`` rounds, so that both
share the machine's load; the ratio of the medians is the figure to report.

    git worktree add /tmp/before HEAD~1
    python benchmarks/commit_throughput.py /tmp/before . --steps 10000 --repeats 3
"""

import argparse
import json
import os
import statistics
import subprocess
import sys
from pathlib import Path

from benchmark_utils import manifest, report

# Settings by name: the env and the keyword arguments, in the public API both trees share
SETTINGS = {
    "DFP, MountainCar (matched settings)": ("DFP", "mountain_car", {}),
    "EnsembleDFP, MountainCar (matched settings)": ("EnsembleDFP", "mountain_car", {}),
    "DFP, weight averaging": ("DFP", "mountain_car", {"weight_averaging_tau": 0.001}),
    "DFP, event replay, large map": ("DFP", "large_map", {"event_replay_fraction": 0.5}),
}
MATCHED = dict(batch_size=128, train_freq=16, gradient_steps=8, learning_starts=1000, buffer_size=10_000)

# Run in the tree's process: prints the env steps per second of one training run
TIMED_RUN = """
import json, sys, time
import gymnasium as gym
import torch as th
import sb3_dfp
from sb3_dfp.envs import MountainCarMeasurements
th.set_num_threads(1)
algorithm, env_name, kwargs, steps, seed = json.loads(sys.argv[1])
env = MountainCarMeasurements(gym.make("MountainCar-v0")) if env_name == "mountain_car" else gym.make("MiniGridDFP-Large-v0")
model = getattr(sb3_dfp, algorithm)("MlpPolicy", env, seed=seed, **kwargs)
start = time.perf_counter()
model.learn(steps)
print(json.dumps({"steps_per_second": steps / (time.perf_counter() - start), "package": sb3_dfp.__file__}))
"""


def timed_run(tree: Path, setting: str, steps: int, seed: int) -> float:
    algorithm, env_name, kwargs = SETTINGS[setting]
    arguments = json.dumps([algorithm, env_name, {**MATCHED, **kwargs}, steps, seed])
    environment = {**os.environ, "PYTHONPATH": str(tree.resolve())}
    output = subprocess.run(
        [sys.executable, "-c", TIMED_RUN, arguments], env=environment, cwd=tree, check=True, capture_output=True, text=True
    )
    result = json.loads(output.stdout.strip().splitlines()[-1])
    if not Path(result["package"]).resolve().is_relative_to(tree.resolve()):
        raise RuntimeError(f"{tree} ran the sb3_dfp of {result['package']}")
    return result["steps_per_second"]


def _git_head(tree: Path) -> str:
    """The commit a source tree is at."""
    return subprocess.run(["git", "rev-parse", "HEAD"], cwd=tree, capture_output=True, text=True).stdout.strip()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("before", type=Path, help="source tree of the change's parent")
    parser.add_argument("after", type=Path, help="source tree of the change")
    parser.add_argument("--steps", type=int, default=10_000)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--settings", nargs="+", default=list(SETTINGS), choices=list(SETTINGS))
    parser.add_argument("--out", type=Path, help="append each setting's line, with its manifest, to this JSON-lines file")
    args = parser.parse_args()
    for setting in args.settings:
        speeds: dict[str, list[float]] = {"before": [], "after": []}
        for seed in range(args.repeats):
            for name, tree in (("before", args.before), ("after", args.after)):
                speeds[name].append(timed_run(tree, setting, args.steps, seed))
        before, after = statistics.median(speeds["before"]), statistics.median(speeds["after"])
        trees = {name: _git_head(tree) for name, tree in (("before", args.before), ("after", args.after))}
        result = {"setting": setting, "steps": args.steps, "trees": trees, "before": speeds["before"],
                  "after": speeds["after"], "ratio_of_medians": after / before}  # fmt: skip
        hyperparameters = {**MATCHED, **SETTINGS[setting][2]}
        report({**result, "manifest": manifest(list(range(args.repeats)), hyperparameters, setting=setting)}, args.out)


if __name__ == "__main__":
    main()
