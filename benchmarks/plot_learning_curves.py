"""
Learning curves of ``sample_efficiency.py``'s runs: the greedy mean reward of every seed against
env steps, one colour per algorithm; a run ends where it solved (mean >= -110), marked by a dot.
Also prints the table of steps to solve (Markdown)::

    python benchmarks/plot_learning_curves.py --log-folder benchmark_logs --out docs/images/mountain_car_first_touch_curves.png
"""

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from sample_efficiency import SOLVED, first_solved

# Sub-folders of --log-folder by label: one per algorithm, and the runs before tuning (kept for comparison)
LABELS = {
    "dfp": "DFP",
    "dfp_before_tuning": "DFP, before tuning",
    "ensemble_dfp": "EnsembleDFP",
    "ensemble_dfp_before_tuning": "EnsembleDFP, before tuning",
    "dqn": "DQN (RL Zoo)",
    "qrdqn": "QR-DQN (RL Zoo)",
}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--log-folder", type=Path, default=Path("benchmark_logs"))
    parser.add_argument("--algo", nargs="+", default=list(LABELS))
    parser.add_argument("--out", type=Path, default=Path("mountain_car_first_touch_curves.png"))
    args = parser.parse_args()

    figure, axes = plt.subplots(figsize=(8, 4.5))
    print("| algorithm | seeds solving | median steps to solve | steps to solve per seed (best mean if not solved) |")
    print("|---|---|---|---|")
    for color, algo in zip(plt.rcParams["axes.prop_cycle"].by_key()["color"], args.algo, strict=False):
        runs = sorted((args.log_folder / algo).glob("seed_*/evaluations.npz"))
        solved_at, cells = [], []
        for index, path in enumerate(runs):
            evaluations = np.load(path)
            # Env steps where the run counted them (runs before that took one env step per timestep)
            env_steps = path.with_name("env_steps.npy")
            steps = np.load(env_steps) if env_steps.exists() else evaluations["timesteps"]
            rewards = evaluations["results"].mean(axis=1)
            label = f"{LABELS[algo]} ({len(runs)} seeds)" if index == 0 else None
            axes.plot(steps, rewards, color=color, alpha=0.7, label=label)
            solved = first_solved(evaluations)
            if solved is not None:
                axes.plot(steps[solved], rewards[solved], "o", color=color)
            solved_at.append(np.inf if solved is None else steps[solved])
            cells.append(f"- ({rewards.max():.1f})" if solved is None else f"{steps[solved] // 1000}k")
        if runs:
            median = np.median(solved_at)
            median_cell = f"{median / 1000:g}k" if np.isfinite(median) else "not solved"
            print(f"| {LABELS[algo]} | {np.isfinite(solved_at).sum()}/{len(runs)} | {median_cell} | {', '.join(cells)} |")
    axes.axhline(SOLVED, color="black", linestyle="--", linewidth=1, label="solved (-110)")
    axes.set_xlabel("env steps")
    axes.set_ylabel("greedy mean reward (100 episodes)")
    axes.set_title("MountainCar-v0")
    axes.legend(loc="upper left", bbox_to_anchor=(1.0, 1.0))
    args.out.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(args.out, dpi=100, bbox_inches="tight")


if __name__ == "__main__":
    main()
