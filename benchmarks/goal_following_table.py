"""
The goal-following table of the medium map, from the JSON lines of ``minigrid_maps.py medium``
(goal-agnostic models, and the fixed-goal reference trained with ``--train-goal 1 0``), with the
issue's targets checked per seed::

    python benchmarks/goal_following_table.py docs/results/goal_following.jsonl

(the fixed-goal models of every file given are averaged into the reference; a line in two files counts once;
``--trained-weights`` reads the same runs' trained weights where a model has weight averaging).

Targets, per seed: for [1, 0] and [0, 1] the asked colour at least 4x the other; for [1, -1] green
at least 80% of what [1, 0] collects, with blue <= 0.5 per episode; [1, 1] at least as many goals
in total as the better single goal; and, over the seeds, the sampled-goal model with [1, 0]
reaching at least 90% of the fixed-goal model's green count, read both over the seeds (the means)
and per seed.
"""

import argparse
import json
from pathlib import Path
from typing import Any

import numpy as np

GOALS = ["[1.0, 0.0]", "[0.0, 1.0]", "[1.0, 1.0]", "[1.0, -1.0]", "[-1.0, 1.0]"]


def seed_targets(test_goals: dict[str, list[float]]) -> dict[str, bool]:
    """The per-seed targets, from one model's [green, blue] goals per episode for each test goal."""
    green_goal, blue_goal, both, green_not_blue = (test_goals[goal] for goal in GOALS[:4])
    return {
        "[1,0] green >= 4x blue": green_goal[0] >= 4 * green_goal[1],
        "[0,1] blue >= 4x green": blue_goal[1] >= 4 * blue_goal[0],
        "[1,-1] green >= 80% of [1,0], blue <= 0.5": green_not_blue[0] >= 0.8 * green_goal[0] and green_not_blue[1] <= 0.5,
        "[1,1] total >= best single": sum(both) >= max(green_goal[0], blue_goal[1]),
    }


def seeds_meeting_targets(sampled: list[dict[str, Any]]) -> dict[str, int]:
    """How many of the sampled-goal models meet each per-seed target."""
    met = [seed_targets(result["test_goals"]) for result in sampled]
    return {target: sum(targets[target] for targets in met) for target in met[0]}


def mean_green(results: list[dict[str, Any]]) -> float:
    """The green goals per episode asked for [1, 0], averaged over the models."""
    # (numpy's float: a ratio to a reference of 0, a short run's, is inf rather than an error)
    return np.mean([result["test_goals"][GOALS[0]][0] for result in results])


def green_kept_per_seed(sampled: list[dict[str, Any]], fixed: list[dict[str, Any]]) -> list[bool]:
    """
    Per sampled-goal model, whether [1, 0]'s green reaches 90% of the fixed-goal reference's: the
    reference of the same seed where there is one, else the mean of the references.
    """
    green = {result["seed"]: result["test_goals"][GOALS[0]][0] for result in fixed}
    # Over every reference model, as the ratio of means is
    fixed_green = mean_green(fixed)
    return [result["test_goals"][GOALS[0]][0] >= 0.9 * green.get(result["seed"], fixed_green) for result in sampled]


def table(results: list[dict[str, Any]]) -> str:
    sampled = [result for result in results if "train_goal" not in result]
    fixed = [result for result in results if "train_goal" in result]
    lines = [
        "| model | seed | " + " | ".join(f"goal {goal}: green / blue" for goal in GOALS) + " | targets met |",
        "|---" * (len(GOALS) + 3) + "|",
    ]
    for result in sampled + fixed:
        test_goals = result["test_goals"]
        cells = [" / ".join(f"{value:.2f}" for value in test_goals[goal]) if goal in test_goals else "" for goal in GOALS]
        if result in sampled:
            met = seed_targets(test_goals)
            name, met_cell = "sampled goals", f"{sum(met.values())}/{len(met)}"
        else:
            name, met_cell = f"fixed goal {result['train_goal']}", "(reference)"
        lines.append(f"| {name} | {result['seed']} | " + " | ".join(cells) + f" | {met_cell} |")
    lines.append("")
    for target, n_met in seeds_meeting_targets(sampled).items():
        lines.append(f"- {target}: {n_met} of {len(sampled)} seeds")
    if fixed:
        sampled_green, fixed_green = mean_green(sampled), mean_green(fixed)
        lines.append(
            f"- [1,0] green, sampled-goal models {sampled_green:.2f} against fixed-goal {fixed_green:.2f} "
            f"({sampled_green / fixed_green:.0%}; target >= 90%)"
        )
        lines.append(
            f"- [1,0] green >= 90% of the same seed's fixed-goal model (of their mean if it has none): "
            f"{sum(green_kept_per_seed(sampled, fixed))} of {len(sampled)} seeds"
        )
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("results", type=Path, nargs="+", help="JSON lines of minigrid_maps.py medium (one file or more)")
    parser.add_argument(
        "--trained-weights",
        action="store_true",
        help="the models with weight averaging tested with their trained weights acting (the same runs without the average)",
    )
    args = parser.parse_args()
    lines = {}
    for path in args.results:
        with open(path) as file:
            # (a result in two of the files counts once)
            lines.update({line.strip(): None for line in file if line.strip()})
    results = [json.loads(line) for line in lines]
    if args.trained_weights:
        results = [
            {**result, "test_goals": result.get("test_goals_trained_weights", result["test_goals"])} for result in results
        ]
    print(table(results))


if __name__ == "__main__":
    main()
