"""
Learning curves of RL Zoo runs against env steps: the greedy evaluations the zoo saved
(``evaluations.npz``, one per run) of every seed, one colour per group of runs, the group's median
in bold. The zoo counts actions: a group whose agent acts every k env steps gives ``:k``.

    python benchmarks/plot_zoo_curves.py --out docs/images/mountain_car_learning_curves.png --threshold -110 \\
        "DFP, its entry:4=docs/results/mountain_car_zoo/return_goal_4/seed_{69,70,71}" \\
        "DQN, the zoo's settings=/tmp/dqn_mc/logs/dqn"
"""

import argparse
import glob
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np


def curves(folder_patterns: list[str], action_repeat: int) -> list[tuple[np.ndarray, np.ndarray]]:
    """(env steps, mean evaluation return) of every run found under the folders."""
    runs = []
    for pattern in folder_patterns:
        for path in sorted(glob.glob(f"{pattern}/**/evaluations.npz", recursive=True)):
            evaluations = np.load(path)
            runs.append((evaluations["timesteps"] * action_repeat, evaluations["results"].mean(axis=1)))
    return runs


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("groups", nargs="+", help='"label[:action repeat]=folder[,folder...]" (folders may be globs)')
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--threshold", type=float, default=None, help="a horizontal line (the solved threshold)")
    parser.add_argument("--title", default="MountainCar-v0: greedy mean return over 100 episodes")
    args = parser.parse_args()
    figure, axis = plt.subplots(figsize=(7, 4))
    for index, group in enumerate(args.groups):
        name, folders = group.split("=", 1)
        label, _, repeat = name.partition(":")
        runs = curves(folders.split(","), int(repeat or 1))
        color = f"C{index}"
        for steps, returns in runs:
            axis.plot(steps, returns, color=color, alpha=0.25, linewidth=1)
        common = min(len(steps) for steps, _ in runs)
        median = np.median([returns[:common] for _, returns in runs], axis=0)
        axis.plot(runs[0][0][:common], median, color=color, linewidth=2.5, label=f"{label} ({len(runs)} seeds, median)")
    if args.threshold is not None:
        axis.axhline(args.threshold, color="grey", linestyle="--", linewidth=1)
    axis.set_xlabel("env steps")
    axis.set_ylabel("mean return")
    axis.set_title(args.title)
    axis.legend(loc="lower right")
    figure.tight_layout()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(args.out, dpi=100)
    print(f"saved {args.out}")


if __name__ == "__main__":
    main()
