"""
The large map's exploration table, from the JSON lines of ``minigrid_maps.py large``: per setting
(algorithm and hyperparameter overrides) and seed, the blue goals reached while training, the
step of the first one, and the greedy policy's green / blue goals per episode at the end; then
the issue's targets per setting::

    python benchmarks/exploration_table.py docs/results/minigrid_large_exploration.jsonl

Targets: blue reached while training in every seed, at least 20 times each; asked for [0, 1], the
final greedy policy reaches blue at least once per episode on average in at least 3 of 5 seeds.
"""

import argparse
import json
from collections import defaultdict
from pathlib import Path
from typing import Any

MIN_TRAINING_VISITS, MIN_TEST_BLUE, MIN_TEST_SEEDS = 20, 1.0, 3


def setting_name(result: dict[str, Any]) -> str:
    overrides = ", ".join(f"{key}={value}" for key, value in result.get("hyperparams", {}).items())
    return f"{result['algo']} ({overrides or 'shipped entry'}), {result['steps'] // 1000}k steps"


def table(results: list[dict[str, Any]]) -> str:
    settings: dict[str, list[dict[str, Any]]] = defaultdict(list)
    for result in results:
        settings[setting_name(result)].append(result)
    lines = [
        "| setting | seed | blue in training (first at step) | test [0, 1]: green / blue | test [1, 1]: green / blue |",
        "|---|---|---|---|---|",
    ]
    summaries = []
    for name, runs in settings.items():
        for run in sorted(runs, key=lambda run: run["seed"]):
            first = f" ({run['first_blue_step']})" if run["first_blue_step"] is not None else ""
            test = run["test_goals"]
            lines.append(
                f"| {name} | {run['seed']} | {int(run['training_goals'][1])}{first} | "
                f"{' / '.join(map(str, test['[0.0, 1.0]']))} | {' / '.join(map(str, test['[1.0, 1.0]']))} |"
            )
        visits = [int(run["training_goals"][1]) for run in runs]
        test_blue = [run["test_goals"]["[0.0, 1.0]"][1] for run in runs]
        summaries.append(
            f"- {name}, {len(runs)} seeds: blue found in {sum(v > 0 for v in visits)}, "
            f">= {MIN_TRAINING_VISITS} visits in {sum(v >= MIN_TRAINING_VISITS for v in visits)} "
            f"(visits {sorted(visits)}); asked for [0, 1], >= {MIN_TEST_BLUE} blue per episode in "
            f"{sum(b >= MIN_TEST_BLUE for b in test_blue)} (target: every seed, and {MIN_TEST_SEEDS} of 5)"
        )
    return "\n".join([*lines, "", *summaries])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("results", type=Path, nargs="+", help="JSON lines of minigrid_maps.py large")
    args = parser.parse_args()
    results = [json.loads(line) for path in args.results for line in path.read_text().splitlines() if line.strip()]
    print(table([result for result in results if result["map"] == "large"]))


if __name__ == "__main__":
    main()
