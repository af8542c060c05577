"""
The benchmark of ``docs/benchmark.md``: DFP, EnsembleDFP, DQN and QR-DQN on the standard discrete
envs, each trained through the RL Zoo (its ``ExperimentManager``, as ``python -m rl_zoo3.train``
does) from its shipped entry (ours for DFP and EnsembleDFP, the zoo's for DQN and QR-DQN), at its
own budget and, where DFP's is smaller, at DFP's; on fresh seeds (no entry was chosen on them).

Every run's final model is evaluated the same way: greedy, ``FINAL_EPISODES`` episodes, episode i
from ``reset(seed=EVALUATION_SEED + i)`` whatever the algorithm, the env's own return (its Monitor,
under any wrapper). During the training, ``CURVE_POINTS`` greedy evaluations of ``CURVE_EPISODES``
episodes (SB3's ``EvalCallback``) give the learning curve and the first time at the threshold, in
env steps and in training seconds (the evaluations' own time excluded).

``train`` runs what the folder does not hold yet (one JSON file per run, with its manifest, beside
the zoo's log folder); ``table`` writes the page and the learning curves from the files, with the
other shipped entries' section read from their own result files (``other_entries.py``):

    python benchmarks/zoo_benchmark.py train --env Acrobot-v1 --algo dfp dqn
    python benchmarks/zoo_benchmark.py table
"""

import argparse
import json
import math
import os
import re
import time
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch as th
from benchmark_utils import REPOSITORY, load_entry, manifest, monitored_env_steps, read_results, resolved_hyperparameters
from other_entries import Table, header, row, section, seed_list, table_lines, tables
from rl_zoo3.exp_manager import ExperimentManager
from rl_zoo3.utils import get_wrapper_class
from sample_efficiency import TimedEvalCallback
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.utils import set_random_seed

from sb3_dfp import MeasurementWrapper
from sb3_dfp.zoo import register

RUNS = REPOSITORY / "docs" / "results" / "benchmark"
PAGE = REPOSITORY / "docs" / "benchmark.md"
PICTURES = REPOSITORY / "docs" / "images"
SEEDS = (200, 201, 202, 203, 204)  # fresh: no entry, ours or the zoo's, was chosen on them
# Rows on other fresh seeds, and why: an entry designed after looking at the runs of the entry before it
# on the benchmark's seeds is not fresh on them (docs/reports/benchmark_standard_envs.md)
ROW_SEEDS = {
    ("CartPole-v1", "dfp"): ((205, 206, 207, 208, 209), "designed after replaying seeds 203 and 204's final models"),
    ("LunarLander-v3", "dfp"): ((205, 206, 207, 208, 209), "designed after counting the crashes on seeds 200-204"),
}
EVALUATION_SEED = 10_000
FINAL_EPISODES = 50
CURVE_POINTS = 20
CURVE_EPISODES = 10
# The algorithms of each env, in the table's order; each baseline also runs at DFP's budget where that is smaller
ENVS = {
    "CartPole-v1": ("dfp", "dqn", "qrdqn"),
    "Acrobot-v1": ("dfp", "dqn", "qrdqn"),
    "MountainCar-v0": ("dfp", "dqn", "qrdqn"),
    "LunarLander-v3": ("dfp", "dqn", "qrdqn"),
}
BASELINES = ("dqn", "qrdqn")
NAMES = {"dfp": "DFP", "ensemble_dfp": "EnsembleDFP", "dqn": "DQN", "qrdqn": "QR-DQN"}


def fresh_seeds(env_id: str, algo: str) -> tuple[int, ...]:
    """The row's fresh seeds: the benchmark's, or the row's own where its entry's choice saw those."""
    return ROW_SEEDS[(env_id, algo)][0] if (env_id, algo) in ROW_SEEDS else SEEDS


def seed_role(env_id: str, algo: str, seed: int) -> str:
    """A run's role by the declaration above (the page reads it there: a row's seeds may be declared after its runs)."""
    return "fresh" if seed in fresh_seeds(env_id, algo) else "not one of the row's fresh seeds"


def action_repeat(entry: dict[str, Any]) -> int:
    """Env steps per model timestep: the ``RepeatAction`` among the entry's ``env_wrapper`` (1 without one)."""
    wrappers = entry.get("env_wrapper") or []
    for wrapper in wrappers if isinstance(wrappers, list) else [wrappers]:
        if isinstance(wrapper, dict) and "gymnasium.wrappers.RepeatAction" in wrapper:
            return int(wrapper["gymnasium.wrappers.RepeatAction"]["num_repeats"])
    return 1


def dfp_measurements(env_id: str) -> str:
    """What DFP's entry measures on the env and the goal it weighs them by, as the page names them."""
    entry = load_entry("dfp", env_id)
    wrapped = get_wrapper_class(entry)(gym.make(env_id))
    env = wrapped
    while not isinstance(env, MeasurementWrapper):
        env = env.env
    wrapped.close()
    return f"{env_id} [{', '.join(env.measure.names)}], goal [{', '.join(f'{weight:g}' for weight in env.goal)}]"


def own_budget(algo: str, env_id: str) -> int:
    """The entry's budget in env steps (its ``n_timesteps`` times its action repeat)."""
    entry = load_entry(algo, env_id)
    return int(entry["n_timesteps"]) * action_repeat(entry)


def planned_runs(env_ids: list[str], algos: list[str], seeds: list[int] | None) -> list[tuple[str, str, int, int]]:
    """
    (env, algo, budget in env steps, seed) of every run of the benchmark among ``env_ids`` and ``algos``.

    :param seeds: the seeds of every row (None: each row's fresh seeds)
    """
    runs = []
    for env_id in env_ids:
        dfp_budget = own_budget("dfp", env_id)
        for algo in ENVS[env_id]:
            if algo not in algos:
                continue
            budgets = [own_budget(algo, env_id)]
            if algo in BASELINES and dfp_budget < budgets[0]:
                budgets.append(dfp_budget)
            row_seeds = fresh_seeds(env_id, algo) if seeds is None else seeds
            runs += [(env_id, algo, budget, seed) for budget in budgets for seed in row_seeds]
    return runs


def run_path(folder: Path, env_id: str, algo: str, budget: int, seed: int) -> Path:
    """Where a run's log folder (the zoo's) and its result file (``result.json``) go."""
    return folder / env_id / f"{algo}_{budget}" / f"seed_{seed}"


def missing_runs(
    folder: Path, env_ids: list[str], algos: list[str], seeds: list[int] | None
) -> list[tuple[str, str, int, int]]:
    """The planned runs whose result the folder does not hold yet (``seeds``: as for :func:`planned_runs`)."""
    planned = planned_runs(env_ids, algos, seeds)
    return [run for run in planned if not (run_path(folder, *run) / "result.json").exists()]


def final_evaluation(model: Any, env: Any, episodes: int) -> dict[str, Any]:
    """The final policy's greedy episodes, episode i from ``reset(seed=EVALUATION_SEED + i)``: returns and env steps."""
    returns, lengths = [], []
    for episode in range(episodes):
        env.seed(EVALUATION_SEED + episode)
        episode_returns, episode_lengths = evaluate_policy(model, env, 1, deterministic=True, return_episode_rewards=True)
        returns += episode_returns
        lengths += episode_lengths
    return {
        "episodes": episodes,
        "mean": round(float(np.mean(returns)), 2),
        "sd": round(float(np.std(returns, ddof=1)), 2),
        "returns": [round(float(value), 2) for value in returns],
        "lengths": [int(value) for value in lengths],
    }


def train(env_id: str, algo: str, budget: int, seed: int, folder: Path, max_timesteps: int | None) -> dict[str, Any]:
    """One run through the zoo's ExperimentManager, its curve, its final evaluation; the result file written."""
    register()
    set_random_seed(seed)
    th.set_num_threads(1)
    entry = load_entry(algo, env_id)
    timesteps = budget // action_repeat(entry)
    if max_timesteps is not None:  # a smoke test's run
        timesteps = min(timesteps, max_timesteps)
    path = run_path(folder, env_id, algo, budget, seed)
    arguments = dict(algo=algo, env=env_id, seed=seed, n_timesteps=timesteps, num_threads=1, log_folder=str(path))
    manager = ExperimentManager(
        argparse.Namespace(**arguments), algo, env_id, str(path), n_timesteps=timesteps, eval_freq=-1, seed=seed, verbose=0
    )
    manager.log_interval = -1
    model, saved_hyperparams = manager.setup_experiment()
    evaluation = TimedEvalCallback(
        manager.create_envs(1, eval_env=True),
        n_eval_episodes=CURVE_EPISODES,
        eval_freq=max(1, timesteps // CURVE_POINTS),
        log_path=manager.save_path,
        verbose=0,
    )
    manager.callbacks.append(evaluation)
    start = time.perf_counter()
    manager.learn(model)
    wall_clock = time.perf_counter() - start
    manager.save_trained_model(model)
    env_steps = monitored_env_steps(model.get_env())
    test_env = manager.create_envs(1, eval_env=True, no_log=True)
    final = final_evaluation(model, test_env, FINAL_EPISODES)
    curves = np.load(Path(manager.save_path) / "evaluations.npz")
    result = {
        "env": env_id,
        "algo": algo,
        "budget": budget,
        "seed": seed,
        "role": seed_role(env_id, algo, seed),
        "env_steps": env_steps,
        "model_timesteps": int(model.num_timesteps),
        "training_seconds": round(evaluation.training_seconds[-1] if evaluation.training_seconds else wall_clock, 3),
        "wall_clock_seconds": round(wall_clock, 3),
        "final": final,
        "curve": {
            "episodes": CURVE_EPISODES,
            "env_steps": evaluation.env_steps,
            "training_seconds": [round(value, 3) for value in evaluation.training_seconds],
            "means": [round(float(value), 2) for value in curves["results"].mean(axis=1)],
        },
        "manifest": manifest(
            [seed],
            resolved_hyperparameters(model),
            env=env_id,
            zoo_entry=saved_hyperparams,
            budget_env_steps=budget,
            model_timesteps=timesteps,
            evaluation=f"final policy, greedy, {FINAL_EPISODES} episodes from reset(seed={EVALUATION_SEED} + i)",
        ),
    }
    (path / "result.json").write_text(json.dumps(result) + "\n")
    return result


def read_runs(folder: Path) -> list[dict[str, Any]]:
    """Every run's result, in the order of the benchmark's envs and algorithms, then budget (largest first) and seed."""
    runs = [json.loads(path.read_text()) for path in folder.glob("*/*/seed_*/result.json")]
    order = {(env_id, algo): index for index, (env_id, algo) in enumerate((e, a) for e in ENVS for a in ENVS[e])}
    return sorted(runs, key=lambda run: (order.get((run["env"], run["algo"]), len(order)), -run["budget"], run["seed"]))


def threshold(env_id: str) -> float:
    """The env's own "solved" return (gymnasium's ``reward_threshold``)."""
    return float(gym.spec(env_id).reward_threshold)


def first_at_threshold(run: dict[str, Any]) -> tuple[float, float]:
    """Env steps and training seconds at the first curve evaluation at the threshold (inf, inf: never)."""
    reached = [index for index, mean in enumerate(run["curve"]["means"]) if mean >= threshold(run["env"])]
    if not reached:
        return math.inf, math.inf
    return run["curve"]["env_steps"][reached[0]], run["curve"]["training_seconds"][reached[0]]


def steps(value: float) -> str:
    """Env steps as the table shows them: 12.5k, or "never" (inf)."""
    return "never" if math.isinf(value) else f"{value / 1000:.1f}k"


def seconds(value: float) -> str:
    return "never" if math.isinf(value) else f"{value:.0f}"


def median_steps(firsts: list[float]) -> str:
    """The median env steps to the threshold; a median of never says how many seeds did get there."""
    median = float(np.median(firsts))
    reached = sum(not math.isinf(first) for first in firsts)
    return f"never ({reached} of {len(firsts)} got there)" if math.isinf(median) and reached else steps(median)


def groups(runs: list[dict[str, Any]]) -> dict[tuple[str, str, int], list[dict[str, Any]]]:
    """The runs by (env, algo, budget), in the order read."""
    grouped: dict[tuple[str, str, int], list[dict[str, Any]]] = {}
    for run in runs:
        grouped.setdefault((run["env"], run["algo"], run["budget"]), []).append(run)
    return grouped


def mean_return(runs: list[dict[str, Any]]) -> float:
    """A row's mean return: over all the episodes of all its seeds."""
    return float(np.mean(np.concatenate([run["final"]["returns"] for run in runs])))


def solved_seeds(env_id: str, runs: list[dict[str, Any]]) -> int:
    """How many of a row's seeds end with a final mean at the threshold."""
    return sum(run["final"]["mean"] >= threshold(env_id) for run in runs)


def seeds_spread(runs: list[dict[str, Any]]) -> float:
    """The sample sd of a row's seed means (nan for one seed)."""
    return float(np.std([run["final"]["mean"] for run in runs], ddof=1)) if len(runs) > 1 else math.nan


def weighed_gap(dfp: list[dict[str, Any]], baseline: list[dict[str, Any]]) -> tuple[str, str]:
    """The verdict's word for DFP's gap to a baseline (level, ahead or short by the larger seed-mean sd) and its figures."""
    gap = mean_return(dfp) - mean_return(baseline)
    spread = max(seeds_spread(dfp), seeds_spread(baseline))
    if math.isnan(spread):
        return ("above" if gap >= 0 else "below"), f"{gap:+.1f}; one seed, no spread to weigh it by"
    if abs(gap) <= spread:
        return "level", f"{gap:+.1f}, within {spread:.1f}"
    return ("ahead" if gap > 0 else "short"), f"{gap:+.1f}, beyond {spread:.1f}"


def against(env_id: str, algo: str, baseline: list[dict[str, Any]], gap: tuple[str, str]) -> str:
    """DFP's gap to a baseline (``weighed_gap``) in words, with the baseline's solved seeds and how many are in."""
    planned = len(fresh_seeds(env_id, algo))
    seeds = f"{solved_seeds(env_id, baseline)} of {len(baseline)} solved"
    if len(baseline) < planned:
        seeds += f", {len(baseline)} of its {planned} seeds in"
    word, figures = gap
    return f"{NAMES[algo]} {mean_return(baseline):.1f} ({seeds}): {word} ({figures})"


def verdict(grouped: dict[tuple[str, str, int], list[dict[str, Any]]]) -> tuple[dict[str, str], str]:
    """Per env, DFP against each baseline at the baseline's own budget; and the target's count (DFP at least DQN)."""
    lines, met, short = {}, [], []
    by_rule: dict[str, list[str]] = {}  # the rule's word against DQN: the envs it names
    for env_id in ENVS:
        dfp = grouped.get((env_id, "dfp", own_budget("dfp", env_id)))
        baselines = [
            (algo, grouped[key]) for algo in BASELINES if (key := (env_id, algo, own_budget(algo, env_id))) in grouped
        ]
        if dfp is None or not baselines:
            continue
        gaps = {algo: weighed_gap(dfp, runs) for algo, runs in baselines}
        comparisons = "; ".join(against(env_id, algo, runs, gaps[algo]) for algo, runs in baselines)
        solved = f"{solved_seeds(env_id, dfp)} of {len(dfp)} solved"
        lines[env_id] = f"- **{env_id}**: DFP {mean_return(dfp):.1f} ({solved}) against {comparisons}."
        dqn = dict(baselines).get("dqn")
        if dqn is not None:
            (met if mean_return(dfp) >= mean_return(dqn) else short).append(env_id)
            by_rule.setdefault(gaps["dqn"][0], []).append(env_id)
    target = "The target, DFP's mean return at least DQN's at DQN's own budget"
    if not met + short:
        return lines, f"{target}, has no DQN row to count by yet."
    target += f" (the last column: the means alone), is met on {len(met)} of {len(met) + len(short)} envs"
    target += f", short on {', '.join(short)}" if short else ""
    words = ", ".join(f"{word} on {' and '.join(envs)}" for word, envs in by_rule.items())
    return lines, f"{target}; by the rule above, DFP against DQN is {words}."


VERDICT_RULE = (
    "DFP against each baseline at the baseline's own budget, by one rule: a gap in mean return within the larger"
    " of the two rows' sd of seed means counts as level, beyond it as ahead or short:"
)


def against_dqn(algo: str, mean: float, dqn_mean: float | None) -> str:
    """The mean return less DQN's at its own budget; for DFP, whether that meets the target (at least DQN's)."""
    if dqn_mean is None:
        return "-"
    difference = f"{mean - dqn_mean:+.1f}"
    return f"{'met' if mean >= dqn_mean else 'short'}, {difference}" if algo == "dfp" else difference


def summary_row(env_id: str, algo: str, budget: int, runs: list[dict[str, Any]], dqn_mean: float | None = None) -> str:
    """
    One line of the results table.

    :param dqn_mean: DQN's mean return at its own budget on the env (None: not run), the target's reference
    """
    returns = np.concatenate([run["final"]["returns"] for run in runs])
    mean, spread = mean_return(runs), seeds_spread(runs)
    solved = solved_seeds(env_id, runs)
    firsts = [first_at_threshold(run) for run in runs]
    own = "own" if budget == own_budget(algo, env_id) else "DFP's"
    rates = [run["env_steps"] / run["training_seconds"] for run in runs]
    roles = "+".join(sorted({seed_role(run["env"], run["algo"], run["seed"]) for run in runs}))
    return (
        f"| {NAMES[algo]} | {env_id} | {budget / 1000:g}k ({own}) | {mean:.1f} | {np.std(returns, ddof=1):.1f} "
        f"| {'-' if math.isnan(spread) else f'{spread:.1f}'} | {len(returns)} | {solved} of {len(runs)} "
        f"| {median_steps([first[0] for first in firsts])} "
        f"| {seconds(float(np.median([first[1] for first in firsts])))} "
        f"| {np.median(rates):.0f} ({min(rates):.0f}-{max(rates):.0f}) | {len(runs)} {roles} "
        f"| {'-' if algo == 'dqn' and own == 'own' else against_dqn(algo, mean, dqn_mean)} |"
    )


SUMMARY_HEADER = (
    "| algo | env | budget (env steps) | mean return | sd (episodes) | sd (seed means) | episodes | seeds solved "
    "| median env steps to a first evaluation at threshold | median training s to it | env steps / s, median (range) | seeds "
    "| mean return - DQN's (own budget) |\n|---|---|---|---|---|---|---|---|---|---|---|---|---|"
)


RUN_HEADER = (
    "| algo | env | budget | seed | role | final mean | sd (episodes) | env steps to a first evaluation at threshold "
    "| training s to it | training s | commit |\n|---|---|---|---|---|---|---|---|---|---|---|"
)


def run_rows(runs: list[dict[str, Any]]) -> list[str]:
    """One line per run: its seed, role, final return, first time at the threshold, wall-clock."""
    rows = []
    for run in runs:
        first_steps, first_seconds = first_at_threshold(run)
        uncommitted = run["manifest"].get("uncommitted_changes")  # a scratch tree's run: its diff's hash is in the manifest
        role = seed_role(run["env"], run["algo"], run["seed"])
        rows.append(
            f"| {NAMES[run['algo']]} | {run['env']} | {run['budget'] / 1000:g}k | {run['seed']} | {role} "
            f"| {run['final']['mean']:.1f} | {run['final']['sd']:.1f} | {steps(first_steps)} | {seconds(first_seconds)} "
            f"| {run['training_seconds']:.0f} | {run['manifest']['commit'][:7]}{' + diff' if uncommitted else ''} |"
        )
    return rows


# The MountainCar entries' earlier runs through the README's main job (zoo evaluations of 100 greedy
# episodes every 1,250 actions): their folders, and the seeds that chose the entry (the rest are fresh)
RESULTS = REPOSITORY / "docs" / "results"
EARLIER_MOUNTAIN_CAR = {
    # docs/reports/mountain_car_entry.md: 62-64 and 67 (the failures) and 69-73 chose the goal
    "dfp": (["mountain_car_zoo/return_goal_4"], (62, 63, 64, 67, 69, 70, 71, 72, 73)),
    # docs/reports/ensemble_mountain_car.md: 69-72 chose goal_directed_probability
    "ensemble_dfp": (["mountain_car_ensemble_zoo/goal_directed", "mountain_car_ensemble_zoo/entry"], (69, 70, 71, 72)),
}


def earlier_mountain_car_rows(results: Path = RESULTS) -> list[str]:
    """The earlier runs by algorithm and role: seeds solved at the end, final means over seeds (their last evaluation)."""
    rows = []
    for algo, (folders, tuning_seeds) in EARLIER_MOUNTAIN_CAR.items():
        finals: dict[str, dict[int, float]] = {"tuning": {}, "fresh": {}}
        for folder in folders:
            for path in (results / folder).glob(f"seed_*/{algo}/MountainCar-v0_1/evaluations.npz"):
                seed = int(path.parts[-4].removeprefix("seed_"))
                finals["tuning" if seed in tuning_seeds else "fresh"][seed] = float(np.load(path)["results"][-1].mean())
        for role, by_seed in finals.items():
            means = [by_seed[seed] for seed in sorted(by_seed)]
            solved = sum(mean >= threshold("MountainCar-v0") for mean in means)
            unsolved = [
                f"{seed} ({by_seed[seed]:.1f})" for seed in sorted(by_seed) if by_seed[seed] < threshold("MountainCar-v0")
            ]
            rows.append(
                f"| {NAMES[algo]} | {role} | {len(means)} ({', '.join(map(str, sorted(by_seed)))}) | {solved} of {len(means)} "
                f"| {np.mean(means):.1f} | {np.std(means, ddof=1):.1f} | {', '.join(unsolved) or '-'} |"
            )
    return rows


EARLIER_HEADER = (
    "| algo | seeds' role | runs (seeds) | seeds solved at the end | final mean return | sd (seed means) "
    "| unsolved (final) |\n"
    "|---|---|---|---|---|---|---|"
)


# The pages that quote the tables: a block opened by "<!-- benchmark: ENV ... -->" (the results table's rows
# of those envs), "<!-- benchmark-earlier: ALGO ... -->" (the earlier runs' rows of those algorithms,
# by their names) or "<!-- benchmark-entries: TABLE[; ROW; ...] -->" (an other entries' table, or its rows
# of those first cells) and closed by "<!-- /benchmark -->"
def under_the_results(not_in_yet: str, verdict_lines: tuple[dict[str, str], str], env_ids: list[str]) -> list[str]:
    """The lines under the results table wherever it stands: the runs not in yet, then the verdict on ``env_ids``."""
    by_env, target = verdict_lines
    return ["", not_in_yet, "", VERDICT_RULE, "", *[by_env[env_id] for env_id in env_ids if env_id in by_env], "", target]


QUOTING_PAGES = (REPOSITORY / "README.md", REPOSITORY / "docs" / "dfp.md", REPOSITORY / "docs" / "ensemble_dfp.md")
BLOCK = re.compile(r"(<!-- (benchmark|benchmark-earlier|benchmark-entries): ([^>]*?) -->\n)(.*?)(<!-- /benchmark -->)", re.S)


def cells(row: str) -> list[str]:
    """A markdown table row's cells."""
    return [cell.strip() for cell in row.strip().strip("|").split("|")]


def quote_in_pages(
    summary: list[str],
    earlier: list[str],
    entries: dict[str, Table],
    not_in_yet: str,
    verdict_lines: tuple[dict[str, str], str],
    pages: tuple[Path, ...] = QUOTING_PAGES,
) -> None:
    """
    Fill every page's blocks with a table's header and its rows of the block's envs (algorithms, first cells).

    :param not_in_yet: the page's line on the runs not in yet, which follows the results table wherever it is quoted
    :param verdict_lines: the verdict's line of each env and the target's count, which follow that line
    """
    by_column = {"benchmark": (SUMMARY_HEADER, summary, 1), "benchmark-earlier": (EARLIER_HEADER, earlier, 0)}
    for page in pages:

        def block(match: re.Match[str], page: Path = page) -> str:
            if match.group(2) == "benchmark-entries":
                name, *firsts = [part.strip() for part in match.group(3).split(";")]
                header, rows = entries[name].header, entries[name].rows
                chosen = [row for row in rows if not firsts or cells(row)[0] in firsts]
                # A first cell no row has would leave the page short of a row without a word
                missing = set(firsts) - {cells(row)[0] for row in chosen}
                if missing:
                    raise ValueError(f"{page.name}: the benchmark's table {name!r} has no row {sorted(missing)}")
            else:
                header, rows, column = by_column[match.group(2)]
                envs = match.group(3).split()
                chosen = [row for row in rows if cells(row)[column] in envs]
                if match.group(2) == "benchmark":
                    chosen += under_the_results(not_in_yet, verdict_lines, envs)
            return match.group(1) + "\n".join([header, *chosen]) + "\n" + match.group(5)

        page.write_text(BLOCK.sub(block, page.read_text()))


def plot_curves(env_id: str, grouped: dict[tuple[str, str, int], list[dict[str, Any]]], picture: Path) -> None:
    """The greedy evaluations along the training, every seed thin, the median over seeds bold, one colour per row."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, axis = plt.subplots(figsize=(7, 4))
    rows = [(algo, budget, runs) for (group_env, algo, budget), runs in grouped.items() if group_env == env_id]
    for index, (algo, budget, runs) in enumerate(rows):
        color = f"C{index}"
        grid = np.linspace(0, budget, CURVE_POINTS + 1)[1:]
        for run in runs:
            axis.plot(run["curve"]["env_steps"], run["curve"]["means"], color=color, alpha=0.25, linewidth=1)
        median = np.median([np.interp(grid, run["curve"]["env_steps"], run["curve"]["means"]) for run in runs], axis=0)
        label = f"{NAMES[algo]}, {budget / 1000:g}k ({len(runs)} seeds, median)"
        axis.plot(grid, median, color=color, linewidth=2.5, label=label)
    axis.axhline(threshold(env_id), color="grey", linestyle="--", linewidth=1)
    axis.set_xlabel("env steps")
    axis.set_ylabel(f"mean return ({CURVE_EPISODES} greedy episodes)")
    axis.set_title(env_id)
    axis.legend(loc="lower right", fontsize=8)
    figure.tight_layout()
    picture.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(picture, dpi=100)
    plt.close(figure)


def picture_name(env_id: str) -> str:
    return f"benchmark_{env_id.split('-')[0].lower()}.png"


# The named run of benchmarks/throughput.py that the pages' speed figures come from
SPEED_RUN = RESULTS / "throughput_1_0.jsonl"
# Its contenders the table shows (the collection-only ceilings stay in the throughput report), and the
# DFP each ensemble or option is compared with (the same network)
SPEED_CONTENDERS = {
    "DQN (zoo, [256, 256])": None,
    "QR-DQN (zoo's DQN settings)": None,
    "DFP (thesis network)": None,
    "DFP (DQN-sized network)": None,
    "DFP (shipped entry)": None,
    "DFP, weight averaging": "DFP (thesis network)",
    "EnsembleDFP (thesis network)": "DFP (thesis network)",
    "EnsembleDFP (DQN-sized)": "DFP (DQN-sized network)",
}


def speed_table(run_file: Path = SPEED_RUN) -> Table:
    """Each contender's speed in the named throughput run: the median over its rounds, their range, the medians' ratios."""
    (run,) = read_results(run_file)
    rounds, medians = run["steps_per_second"], run["medians"]
    dqn = medians["DQN (zoo, [256, 256])"]
    rows = []
    for name, same_network in SPEED_CONTENDERS.items():
        versus_dfp = f"{medians[name] / medians[same_network]:.2f}x" if same_network else "-"
        speed = f"{medians[name]:.0f} ({min(rounds[name]):.0f}-{max(rounds[name]):.0f})"
        rows.append(row(name, speed, f"{medians[name] / dqn:.2f}x", versus_dfp))
    run_manifest = run["manifest"]
    return Table(
        "speed",
        "Training speed",
        f"`benchmarks/throughput.py --steps {run_manifest['steps']} --repeats {run_manifest['repeats']}` "
        f"(`{run_file.relative_to(REPOSITORY).as_posix()}`, commit {run_manifest['commit'][:7]}, "
        f"{run_manifest['date'][:10]}): "
        "MountainCar-v0 at matched settings (batch 128, 8 gradient steps per 16 env steps after 1,000 env steps of "
        "warm-up, one torch thread), but for DFP's shipped entry, which runs its own (batch 256, an action every 4 "
        "env steps, 4 gradient steps per 16 env steps); the contenders alternating in one process, "
        f"{run_manifest['repeats']} rounds each: env steps per second, the median over the rounds and their range, and "
        "the ratios of the medians (x DFP: against DFP with the row's network). Two benchmark runs shared the "
        "machine's 2 cores: the absolute speeds are below an idle machine's, the ratios are the figures to read "
        "([report](reports/throughput.md)).",
        header("contender", "env steps / s, median (range over rounds)", "x DQN", "x DFP, same network"),
        rows,
    )


def not_yet_run(folder: Path) -> str:
    """The planned runs the folder lacks, by row, so that a row's absence or few seeds says why."""
    missing: dict[tuple[str, str, int], list[int]] = {}
    for env_id, algo, budget, seed in missing_runs(folder, list(ENVS), list(NAMES), None):
        missing.setdefault((env_id, algo, budget), []).append(seed)
    if not missing:
        return "Every planned run is in."
    rows = [
        f"{NAMES[algo]} on {env_id} at {budget / 1000:g}k (seed{'s' if len(seeds) > 1 else ''} {seed_list(seeds)})"
        for (env_id, algo, budget), seeds in missing.items()
    ]
    return f"Not run yet (`make benchmark` trains them): {'; '.join(rows)}."


def write_page(
    folder: Path, page: Path, pictures: Path
) -> tuple[list[str], list[str], dict[str, Table], str, tuple[dict[str, str], str]]:
    """``docs/benchmark.md`` from the runs' files and the other entries' result files, and a learning-curve picture per env."""
    runs = read_runs(folder)
    grouped = groups(runs)
    dqn_means = {
        env_id: mean_return(group)
        for (env_id, algo, budget), group in grouped.items()
        if algo == "dqn" and budget == own_budget("dqn", env_id)
    }
    summary = [
        summary_row(env_id, algo, budget, group, dqn_means.get(env_id)) for (env_id, algo, budget), group in grouped.items()
    ]
    earlier = earlier_mountain_car_rows()
    entries = tables()
    speed = speed_table()
    env_ids = [env_id for env_id in ENVS if any(run["env"] == env_id for run in runs)]
    curves = []
    for env_id in env_ids:
        plot_curves(env_id, grouped, pictures / picture_name(env_id))
        relative = os.path.relpath(pictures / picture_name(env_id), page.parent)
        curves.append(f"![{env_id}]({Path(relative).as_posix()})")
    thresholds = ", ".join(f"{env_id} {threshold(env_id):g}" for env_id in env_ids)
    not_in_yet = not_yet_run(folder)
    verdict_lines = verdict(grouped)
    text = "\n".join(
        [
            "# Benchmark",
            "",
            "Generated by `make benchmark` (`benchmarks/zoo_benchmark.py`) from the runs in",
            "`docs/results/benchmark/` (each run's `result.json` holds its manifest) and, for the other shipped",
            "entries, from their result files; do not edit by hand.",
            "",
            "- **Entries**: each algorithm trains through the RL Zoo from its shipped entry (DFP and EnsembleDFP:",
            "  `hyperparams/`; DQN and QR-DQN: the zoo's own), unchanged.",
            "- **Budgets**: each at its own (the entry's `n_timesteps` times its action repeat, in env steps) and,",
            "  where DFP's is smaller, at DFP's. A run's env steps differ a little from its budget (SB3 ends on a",
            "  whole rollout; a repeated action is cut short by an episode's end: about 1% fewer with a repeat",
            "  of 4): each run's file has its count.",
            f"- **Seeds**: {seed_list(SEEDS)}, fresh for every entry (none was chosen on them), except where an",
            "  entry was designed after looking at the runs of the entry before it on them (its runs there are",
            "  in the report):",
            *[
                f"  {NAMES[algo]} on {env_id}, {seed_list(seeds)} ({why})."
                for (env_id, algo), (seeds, why) in ROW_SEEDS.items()
            ],
            "- **What each learns from**: DQN and QR-DQN the reward; DFP the measurements its entry chooses",
            f"  (`sb3_dfp.envs`): {'; '.join(dfp_measurements(env_id) for env_id in env_ids)}.",
            f"- **Final evaluation, the same for all**: the final model, greedy, {FINAL_EPISODES} episodes a seed,",
            f"  episode i from `reset(seed={EVALUATION_SEED} + i)`, the env's own return. Mean return: over all",
            "  episodes of all seeds. sd: the sample sd (n - 1), over the episodes (the zoo's column) and over",
            f"  the seeds' means. A seed is solved when its final mean reaches the threshold ({thresholds}).",
            f"- **Time to the threshold**: the first of {CURVE_POINTS} evaluations along the training",
            f"  ({CURVE_EPISODES} greedy episodes each) at the threshold. Its median counts a seed that never got",
            "  there as never (a median of never: half the seeds or more never did; the cell says how many",
            "  did); the two medians are taken apart (they can be different seeds').",
            "- **Speed**: training seconds exclude the evaluations. The runs went two (at times three) at a time",
            "  on a 2-core machine, one torch thread each, over several sessions, so their env steps per second",
            "  compare rows roughly; the side-by-side speed is [Training speed](#training-speed).",
            "- **Target** (the last column): DFP's mean return at least DQN's at DQN's own budget, with DFP's",
            "  budget no larger (the other rows: their difference to it); each row's mean is over its own seeds.",
            "",
            SUMMARY_HEADER,
            *summary,
            *under_the_results(not_in_yet, verdict_lines, list(ENVS)),
            "",
            "## MountainCar-v0: the entry's earlier runs",
            "",
            "The MountainCar entries through the README's main job on earlier seeds (read from their zoo log",
            "folders under `docs/results/`, not rerun): the final policy's last zoo evaluation, 100 greedy",
            "episodes (the zoo's evaluation env, not the starts above). Tuning: the seeds that chose the",
            "entry (`docs/reports/mountain_car_entry.md`, `docs/reports/ensemble_mountain_car.md`).",
            "",
            EARLIER_HEADER,
            *earlier,
            "",
            *section(entries),
            *table_lines(speed, level="##"),
            "## Learning curves",
            "",
            *curves,
            "",
            "## Every run",
            "",
            "Commit: the one each run trained on; + diff: from a scratch tree with an uncommitted change (its hash",
            "in the run's manifest, the change in the report that chose the entry). Role: by the row's seeds declared",
            "in `zoo_benchmark.py` (`ROW_SEEDS`); a result file's `role` field is what the script wrote when it ran.",
            "",
            RUN_HEADER,
            *run_rows(runs),
            "",
        ]
    )
    page.write_text(text)
    return summary, earlier, {**entries, speed.name: speed}, not_in_yet, verdict_lines


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("command", choices=("train", "table"))
    parser.add_argument("--env", nargs="+", default=list(ENVS), choices=list(ENVS))
    parser.add_argument("--algo", nargs="+", default=list(NAMES), choices=list(NAMES))
    parser.add_argument("--seeds", type=int, nargs="+", default=None, help="(default: each row's fresh seeds)")
    parser.add_argument("--folder", type=Path, default=RUNS, help="the runs' folder")
    parser.add_argument("--page", type=Path, default=None, help="(default: docs/benchmark.md, or in --folder if given)")
    parser.add_argument("--pictures", type=Path, default=None, help="(default: docs/images, or --folder if given)")
    parser.add_argument("--max-timesteps", type=int, default=None, help="cap every run (a smoke test of the script)")
    args = parser.parse_args()
    # A folder of one's own gets its own page and pictures: the shipped ones are the shipped runs'
    shipped = args.folder.resolve() == RUNS.resolve()
    args.page = args.page or (PAGE if shipped else args.folder / "benchmark.md")
    args.pictures = args.pictures or (PICTURES if shipped else args.folder)
    if args.command == "table":
        summary, earlier, entries, not_in_yet, verdict_lines = write_page(args.folder, args.page, args.pictures)
        if shipped:  # the pages quote them
            quote_in_pages(summary, earlier, entries, not_in_yet, verdict_lines)
        print(f"wrote {args.page}")
        return
    for env_id, algo, budget, seed in missing_runs(args.folder, args.env, args.algo, args.seeds):
        result = train(env_id, algo, budget, seed, args.folder, args.max_timesteps)
        print(
            json.dumps({key: result[key] for key in ("env", "algo", "budget", "seed", "training_seconds")}),
            result["final"]["mean"],
        )


if __name__ == "__main__":
    main()
