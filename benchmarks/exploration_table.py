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


def training_blue(run: dict[str, Any]) -> int:
    """The blue goals a run reached while training."""
    return int(run["training_goals"][1])


def test_blue(run: dict[str, Any]) -> float:
    """The blue goals per episode of a run's final greedy policy asked for [0, 1]."""
    return run["test_goals"]["[0.0, 1.0]"][1]


def targets_met(runs: list[dict[str, Any]]) -> tuple[int, int, int]:
    """
    How many runs reach blue while training, how many reach it at least ``MIN_TRAINING_VISITS``
    times, and how many greedy policies asked for [0, 1] reach at least ``MIN_TEST_BLUE`` per episode.
    """
    visits = [training_blue(run) for run in runs]
    return (
        sum(visit > 0 for visit in visits),
        sum(visit >= MIN_TRAINING_VISITS for visit in visits),
        sum(test_blue(run) >= MIN_TEST_BLUE for run in runs),
    )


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
                f"| {name} | {run['seed']} | {training_blue(run)}{first} | "
                f"{' / '.join(map(str, test['[0.0, 1.0]']))} | {' / '.join(map(str, test['[1.0, 1.0]']))} |"
            )
        found, visited, followed = targets_met(runs)
        summaries.append(
            f"- {name}, {len(runs)} seeds: blue found in {found}, >= {MIN_TRAINING_VISITS} visits in {visited} "
            f"(visits {sorted(training_blue(run) for run in runs)}); asked for [0, 1], >= {MIN_TEST_BLUE} blue per "
            f"episode in {followed} (target: every seed, and {MIN_TEST_SEEDS} of 5)"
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
