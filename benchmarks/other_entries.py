"""
The section of ``docs/benchmark.md`` on the other shipped entries (the MiniGrid maps and ViZDoom),
read from the result files under ``docs/results/`` that the entries' reports name: nothing here
trains or evaluates. ``zoo_benchmark.py table`` writes the section and fills the pages' blocks
"<!-- benchmark-entries: TABLE -->" (every row of the table) and
"<!-- benchmark-entries: TABLE; ROW; ROW -->" (the rows whose first cell is one of those).
"""

import json
import textwrap
from collections.abc import Collection, Iterable
from dataclasses import dataclass
from typing import Any

import numpy as np
from benchmark_utils import REPOSITORY, read_results
from exploration_table import MIN_TEST_BLUE, MIN_TRAINING_VISITS, targets_met, test_blue, training_blue
from goal_following_table import GOALS, mean_green, seeds_meeting_targets
from minigrid_maps import ENV_IDS as MAP_ENV_IDS
from minigrid_maps import SMALL_MAP_KEPT, SMALL_MAP_OPTIMUM
from vizdoom_goals import ENV_ID as DEFEND_THE_CENTER
from vizdoom_goals import MEASUREMENTS as DEFEND_THE_CENTER_MEASUREMENTS
from vizdoom_goals import TEST_GOALS as DEFEND_THE_CENTER_GOALS
from vizdoom_health import ENV_IDS as HEALTH_ENV_IDS

RESULTS = REPOSITORY / "docs" / "results"
# A results file and the --hyperparams overrides its lines carry (None: none): some runs needed an
# override of the entry of their day to be today's entry
Source = tuple[str, dict[str, Any] | None]


@dataclass
class Table:
    """One table of the section, named for the pages' blocks, with the lines that say how its figures are computed."""

    name: str
    title: str
    description: str
    header: str
    rows: list[str]


def results(sources: Iterable[Source], seeds: Collection[int] | None = None, **fields: Any) -> list[dict[str, Any]]:
    """
    The lines of the sources that have these fields, by seed.

    :param seeds: the seeds to keep (None: all)
    """
    lines = [
        line
        for file, overrides in sources
        for line in read_results(RESULTS / file)
        if line.get("hyperparams", {}) == (overrides or {}) and all(line.get(key) == value for key, value in fields.items())
    ]
    return sorted((line for line in lines if seeds is None or line["seed"] in seeds), key=lambda line: line["seed"])


def files(sources: Iterable[Source]) -> str:
    """The sources' file names, each once, for a table's description."""
    return ", ".join(f"`{name}`" for name in dict.fromkeys(file for file, _ in sources))


def seed_list(seeds: Iterable[int]) -> str:
    """Seeds with three or more consecutive ones as a range: 0-4, 7, 8, 10-14."""
    runs: list[list[int]] = []
    for seed in sorted(set(seeds)):
        if runs and seed == runs[-1][-1] + 1:
            runs[-1].append(seed)
        else:
            runs.append([seed])
    return ", ".join(f"{run[0]}-{run[-1]}" if len(run) > 2 else ", ".join(map(str, run)) for run in runs)


def seeds_of(runs: list[dict[str, Any]]) -> list[int]:
    """The runs' seeds, in their order."""
    return [run["seed"] for run in runs]


def role(seeds: Iterable[int], tuning: Collection[int]) -> str:
    """
    Which of the seeds a choice of the entry's settings rested on (tuning) and which played no part
    (fresh): "tuning 0-4; fresh 5-9", or the one role of them all.
    """
    ordered = sorted(seeds)
    parts = {"tuning": [seed for seed in ordered if seed in tuning], "fresh": [seed for seed in ordered if seed not in tuning]}
    if not all(parts.values()):
        return next(name for name, chosen in parts.items() if chosen)
    return "; ".join(f"{name} {seed_list(chosen)}" for name, chosen in parts.items())


def mean_sd(values: list[float], digits: int) -> str:
    """The mean and the sample sd (n - 1) of per-seed values; the value alone for one seed."""
    mean = f"{np.mean(values):.{digits}f}"
    return f"{mean} ± {np.std(values, ddof=1):.{digits}f}" if len(values) > 1 else mean


def thousands(steps: float) -> str:
    """Steps as the tables give them: 30k."""
    return f"{steps / 1000:g}k"


def row(*cells: str) -> str:
    """A markdown table row."""
    return "| " + " | ".join(cells) + " |"


def header(*names: str) -> str:
    """A markdown table's header row and its rule."""
    return row(*names) + "\n" + "|---" * len(names) + "|"


# The small map's runs of today's entry: 5-9 and 10-14 ran its counters' input scale as an override
SMALL_INPUT_SCALE = {"measurement_input_scales": [1000.0, 1000.0]}
SMALL_SOURCES: tuple[Source, ...] = (
    ("minigrid_small_input_scale_1000.jsonl", None),
    ("minigrid_small_probes.jsonl", SMALL_INPUT_SCALE),
    ("minigrid_small_fresh_seeds.jsonl", SMALL_INPUT_SCALE),
)
# The seeds that chose the entry's settings (the table's description says which)
SMALL_TUNING = range(10)


def small_map() -> tuple[Table, list[str]]:
    """A row per file of seeds: the runs that reach the optimum and keep it, when they first reach it, the others' finals."""
    rows, every_run = [], []
    for source in SMALL_SOURCES:
        runs = results([source], map="small")
        every_run += runs
        kept = [run for run in runs if run["kept_after_optimum"]]  # (False for a run that never reaches it)
        firsts = sorted(run["first_optimum_step"] for run in runs if run["first_optimum_step"] is not None)
        others = [f"{run['seed']} ({run['final_green_goals']:g})" for run in runs if not run["kept_after_optimum"]]
        rows.append(
            row(
                seed_list(seeds_of(runs)),
                role(seeds_of(runs), SMALL_TUNING),
                f"{len(kept)} of {len(runs)}",
                f"{thousands(firsts[0])}-{thousands(firsts[-1])}" if firsts else "never",
                ", ".join(others) or "-",
            )
        )
    steps = thousands(every_run[0]["steps"])
    table = Table(
        "small",
        f"{MAP_ENV_IDS['small']}: reaching the optimum and keeping it",
        f"DFP's entry, {steps} steps, one greedy episode every {thousands(every_run[0]['eval_steps'][0])} steps (the map "
        f"and the policy are deterministic); the optimum is {SMALL_MAP_OPTIMUM} green goals per episode, and a seed "
        f"counts when it reaches it and every later evaluation is >= {SMALL_MAP_KEPT}. Tuning: 0-4 chose the learning "
        "rate, the coefficients and the final epsilon, 5-9 the counters' input scale "
        f"([report](reports/minigrid_small.md); {files(SMALL_SOURCES)}).",
        header(
            "seeds",
            "seeds' role",
            f"reach {SMALL_MAP_OPTIMUM} and keep >= {SMALL_MAP_KEPT} to the end",
            f"first {SMALL_MAP_OPTIMUM}, steps",
            "the others: seed (final green goals)",
        ),
        rows,
    )
    summary = row(
        MAP_ENV_IDS["small"],
        f"seeds that reach the optimum and keep it to the end, {steps} steps",
        f"{sum(run['kept_after_optimum'] for run in every_run)} of {len(every_run)} (seeds {seed_list(seeds_of(every_run))})",
        "-",
        "-",
    )
    return table, [summary]


# The medium map: DFP's entry (0-4 and 10-14 ran its weight averaging as an override, 5-9 the entry as
# written), EnsembleDFP's (its exploration end, then named uncertainty_exploration_fraction, as an
# override) and the reference, DFP trained for [1, 0] alone
MEDIUM_DFP: tuple[Source, ...] = (
    ("goal_following_weight_averaging.jsonl", {"weight_averaging_tau": 0.001}),
    ("goal_following_weight_averaging.jsonl", None),
)
MEDIUM_ENSEMBLE: tuple[Source, ...] = (("ensemble_medium_exploration_end.jsonl", {"uncertainty_exploration_fraction": 0.8}),)
MEDIUM_REFERENCE: tuple[Source, ...] = (("goal_following_reference_seeds.jsonl", None),)
# The seeds that chose each entry's settings (the table's description says which; DFP's 0-4 also
# adopted its even goal directions)
MEDIUM_TUNING = {"DFP": {0, 1, 2, 3, 4, 7, 10, 11, 12, 13, 14}, "EnsembleDFP": {0, 1, 2, 3, 4}}


def asked_colour(test_goals: dict[str, list[float]], goal: str) -> float:
    """The goals per episode of the colours ``goal`` weighs positively (both of them for [1, 1])."""
    return sum(count for count, weight in zip(test_goals[goal], json.loads(goal), strict=True) if weight > 0)


def goal_name(goal: str) -> str:
    """The goal and the colour it asks for: [1, 0] green, [1, 1] goals."""
    weights = json.loads(goal)
    colours = [colour for colour, weight in zip(("green", "blue"), weights, strict=True) if weight > 0]
    return f"[{', '.join(f'{weight:g}' for weight in weights)}] {colours[0] if len(colours) == 1 else 'goals'}"


def medium_map() -> tuple[Table, list[str]]:
    """A row per agent and seeds: the asked colour per goal, the criteria met, [1, 0]'s green against the reference."""
    dfp = results(MEDIUM_DFP, map="medium")
    ensemble = results(MEDIUM_ENSEMBLE, map="medium")
    reference = results(MEDIUM_REFERENCE, map="medium", train_goal=[1.0, 0.0])

    def agent_row(name: str, runs: list[dict[str, Any]]) -> str:
        amounts = [mean_sd([asked_colour(run["test_goals"], goal) for run in runs], 2) for goal in GOALS]
        met = ", ".join(map(str, seeds_meeting_targets(runs).values()))
        return row(
            f"{name}, seeds {seed_list(seeds_of(runs))}",
            role(seeds_of(runs), MEDIUM_TUNING[name]),
            *amounts,
            f"{met} of {len(runs)}",
            f"{mean_green(runs) / mean_green(reference):.0%}",
        )

    # The reference was trained for [1, 0] only: its other goals are no part of it
    reference_row = row(
        f"DFP trained for [1, 0] alone, seeds {seed_list(seeds_of(reference))}",
        "reference",
        mean_sd([run["test_goals"][GOALS[0]][0] for run in reference], 2),
        *["-"] * (len(GOALS) + 1),
    )
    beside_ensemble = [run for run in dfp if run["seed"] in seeds_of(ensemble)]
    steps = thousands(dfp[0]["steps"])
    table = Table(
        "medium",
        f"{MAP_ENV_IDS['medium']}: goal following",
        f"One model per seed trained with goals drawn per episode, {steps} steps, then 20 greedy episodes per goal asked: "
        "the asked colour per episode, mean ± sd over the seeds. The criteria, per seed: "
        f"{'; '.join(seeds_meeting_targets(dfp))}. Tuning: DFP's 0-4 and 10-14 adopted its weight averaging (tau set on "
        "seed 7's and seed 14's checkpoints), EnsembleDFP's 0-4 its exploration end "
        "([DFP's report](reports/minigrid_medium_weight_averaging.md), "
        "[EnsembleDFP's](reports/ensemble_medium_map_goal_following.md); "
        f"{files(MEDIUM_DFP + MEDIUM_ENSEMBLE + MEDIUM_REFERENCE)}).",
        header(
            "agent, seeds",
            "seeds' role",
            *(goal_name(goal) for goal in GOALS),
            f"seeds meeting the criteria of {', '.join(target.split()[0] for target in seeds_meeting_targets(dfp))}",
            "[1, 0] green, share of the reference's",
        ),
        [agent_row("DFP", dfp), reference_row, agent_row("EnsembleDFP", ensemble), agent_row("DFP", beside_ensemble)],
    )
    summary = row(
        MAP_ENV_IDS["medium"],
        f"green per episode asked for green, goals drawn per episode, {steps} steps",
        f"{mean_green(dfp):.2f} (seeds {seed_list(seeds_of(dfp))})",
        f"{mean_green(ensemble):.2f} (seeds {seed_list(seeds_of(ensemble))})",
        f"DFP trained for that goal alone: {mean_green(reference):.2f} (seeds {seed_list(seeds_of(reference))})",
    )
    return table, [summary]


# The large map: EnsembleDFP's entry at 200k steps (1, 2 and 4-7 with the entry's event replay repeated as
# an override; 3 and 8 the budget probe beside the 100k runs, when the entry had the replay) and DFP beside
# it (held random actions: exploration_duration, since renamed exploration_max_duration)
ENSEMBLE_ENTRY: tuple[Source, ...] = (
    ("minigrid_large_200k.jsonl", {"event_replay_fraction": 0.5}),
    ("minigrid_large_event_replay.jsonl", None),
)
HELD_WITH_REPLAY = {"exploration_duration": 30, "event_replay_fraction": 0.5}
SEEDS_1_5 = (1, 2, 3, 4, 5)
# Each row: the agent, its algorithm, budget, seeds and sources
LARGE_ROWS: dict[str, tuple[str, str, int, tuple[int, ...], tuple[Source, ...]]] = {
    "ensemble": ("EnsembleDFP's entry", "ensemble_dfp", 200_000, SEEDS_1_5, ENSEMBLE_ENTRY),
    "ensemble, fresh seeds": ("EnsembleDFP's entry", "ensemble_dfp", 200_000, (6, 7, 8), ENSEMBLE_ENTRY),
    "dfp": ("DFP's entry", "dfp", 100_000, SEEDS_1_5, (("minigrid_large_exploration.jsonl", None),)),
    "held": (
        "DFP, held random actions",
        "dfp",
        100_000,
        SEEDS_1_5,
        (("minigrid_large_temporal_exploration.jsonl", {"exploration_duration": 30}),),
    ),
    "held with replay": (
        "DFP, held random actions and event replay",
        "dfp",
        100_000,
        SEEDS_1_5,
        (("minigrid_large_event_replay.jsonl", HELD_WITH_REPLAY),),
    ),
    "replay, 200k": (
        "DFP's entry with event replay",
        "dfp",
        200_000,
        SEEDS_1_5,
        (("minigrid_large_200k.jsonl", {"event_replay_fraction": 0.5}),),
    ),
    "held with replay, 200k": (
        "DFP, held random actions and event replay",
        "dfp",
        200_000,
        SEEDS_1_5,
        (("minigrid_large_200k.jsonl", HELD_WITH_REPLAY),),
    ),
}
# The seeds of the rows that chose EnsembleDFP's entry; nothing of DFP's rows was chosen on them
LARGE_TUNING = {"ensemble_dfp": set(SEEDS_1_5), "dfp": set()}


def large_map() -> tuple[Table, list[str]]:
    """A row per setting and seeds: blue found in training, and the final greedy policy asked for blue."""
    rows, followed = [], {}
    for key, (name, algo, steps, seeds, sources) in LARGE_ROWS.items():
        runs = results(sources, seeds, map="large", algo=algo, steps=steps)
        found, visited, following = targets_met(runs)
        followed[key] = f"{following} of {len(runs)}"
        rows.append(
            row(
                f"{name}, {thousands(steps)} steps, seeds {seed_list(seeds)}",
                role(seeds, LARGE_TUNING[algo]),
                f"{found} of {len(runs)}",
                ", ".join(str(training_blue(run)) for run in runs),
                f"{visited} of {len(runs)}",
                followed[key],
                mean_sd([test_blue(run) for run in runs], 2),
            )
        )
    table = Table(
        "large",
        f"{MAP_ENV_IDS['large']}: finding the blue goal",
        "Goals drawn per episode; the blue goals reached while training, then 20 greedy episodes of 300 steps asked for "
        "blue ([0, 1]), blue per episode: mean ± sd over the seeds. Held random actions: `exploration_max_duration=30`; "
        "event replay: `event_replay_fraction=0.5`. Tuning: 1-5 adopted EnsembleDFP's event replay (seed 0 chose the rest "
        "of its exploration) "
        "([EnsembleDFP's report](reports/ensemble_large_map_exploration.md), [DFP's](reports/minigrid_large.md); "
        f"{files(source for *_, sources in LARGE_ROWS.values() for source in sources)}).",
        header(
            "agent, budget, seeds",
            "seeds' role",
            "seeds reaching blue in training",
            "blue reached in training, per seed",
            f"seeds reaching it >= {MIN_TRAINING_VISITS} times",
            f"asked for blue: seeds with >= {MIN_TEST_BLUE:g} blue per episode",
            "asked for blue: blue per episode",
        ),
        rows,
    )
    summary = row(
        MAP_ENV_IDS["large"],
        f"asked for blue, seeds 1-5: seeds whose greedy policy gets >= {MIN_TEST_BLUE:g} blue per episode",
        f"{followed['dfp']} (its entry, 100k steps)",
        f"{followed['ensemble']} (its entry, 200k steps, its tuning seeds; "
        f"fresh seeds 6-8: {followed['ensemble, fresh seeds']})",
        f"DFP with held random actions and event replay, 200k steps: {followed['held with replay, 200k']}",
    )
    return table, [summary]


# Health gathering: DFP's entries (D1: 60k steps, D2: 200k), and SB3's DQN and PPO at the same budget
# and a random policy (no training) on seed 0, from the files that ran them
HEALTH_DFP: dict[str, tuple[Source, ...]] = {
    "d1": (("vizdoom_health_60k.jsonl", None),),
    "d2": (("vizdoom_health_d2_short_exploration.jsonl", None),),
}
HEALTH_BASELINES: tuple[Source, ...] = (("vizdoom_health_60k.jsonl", None), ("vizdoom_health_200k.jsonl", None))
BASELINE_NAMES = {"dqn": "SB3 DQN", "ppo": "SB3 PPO", "random": "random"}
# D1: the 20k and 200k curves of 0-2 suggested its schedules; D2: seed 0's probe
HEALTH_TUNING = {"d1": {0, 1, 2}, "d2": {0}}


def health_gathering() -> tuple[Table, list[str]]:
    """A row per env for DFP and one for the baselines: the health at episode end and the steps survived, over the seeds."""
    rows, summary = [], []
    for env, env_id in HEALTH_ENV_IDS.items():
        dfp = results(HEALTH_DFP[env], env=env_id, algo="dfp")
        budget = dfp[0]["steps"]
        baselines = [
            results(HEALTH_BASELINES, env=env_id, algo=algo, steps=0 if algo == "random" else budget)
            for algo in BASELINE_NAMES
        ]
        healths = [run["mean_health"] for run in dfp]
        place = f"{env.upper()}, {thousands(budget)} steps"
        rows.append(
            row(
                place,
                "DFP",
                seed_list(seeds_of(dfp)),
                role(seeds_of(dfp), HEALTH_TUNING[env]),
                f"{mean_sd(healths, 1)} ({min(healths):g}-{max(healths):g})",
                mean_sd([run["mean_episode_length"] for run in dfp], 1),
            )
        )
        baseline_healths = " / ".join(mean_sd([run["mean_health"] for run in runs], 1) for runs in baselines)
        baseline_seeds = [seed for runs in baselines for seed in seeds_of(runs)]
        rows.append(
            row(
                place,
                " / ".join(BASELINE_NAMES.values()),
                seed_list(baseline_seeds),
                role(baseline_seeds, tuning=()),  # (untuned: the zoo's Atari settings)
                baseline_healths,
                " / ".join(mean_sd([run["mean_episode_length"] for run in runs], 1) for runs in baselines),
            )
        )
        summary.append(
            row(
                f"{env_id} ({env.upper()})",
                f"health at episode end (0 for a death), {thousands(budget)} steps",
                f"{np.mean(healths):.1f} (seeds {seed_list(seeds_of(dfp))})",
                "-",
                f"{' / '.join(BASELINE_NAMES.values())}, seed {seed_list(baseline_seeds)}, "
                f"untuned (the zoo's Atari settings): {baseline_healths}",
            )
        )
    sources = (*HEALTH_DFP["d1"], *HEALTH_DFP["d2"], *HEALTH_BASELINES)
    table = Table(
        "health",
        "ViZDoom health gathering",
        f"D1: `{HEALTH_ENV_IDS['d1']}`, D2: `{HEALTH_ENV_IDS['d2']}`. Each agent at DFP's entry's budget (random: no "
        "training), then 20 greedy episodes of at most 525 steps: the health at episode end (0 for a death) and the steps "
        "survived, mean ± sd over the seeds (the seeds' range). Tuning: D1's schedules came from seeds 0-2's curves, "
        f"D2's from seed 0's probe ([report](reports/vizdoom_health.md); {files(sources)}).",
        header("env, budget", "agent", "seeds", "seeds' role", "health at episode end", "steps survived"),
        rows,
    )
    return table, summary


DEFEND_THE_CENTER_SOURCES: tuple[Source, ...] = (("vizdoom_goals.jsonl", None),)


def defend_the_center() -> tuple[Table, list[str]]:
    """A row per goal asked: each measurement at episode end and the episode length, seed by seed."""
    runs = results(DEFEND_THE_CENTER_SOURCES)
    rows = []
    for goal in DEFEND_THE_CENTER_GOALS:
        per_seed = [run[str(goal)] for run in runs]
        rows.append(
            row(
                f"[{', '.join(f'{weight:g}' for weight in goal)}]",
                *(" / ".join(f"{values[name]:.1f}" for values in per_seed) for name in DEFEND_THE_CENTER_MEASUREMENTS),
                " / ".join(f"{values['episode_length']:.0f}" for values in per_seed),
            )
        )
    seeds = " / ".join(f"seed {seed}" for seed in seeds_of(runs))
    table = Table(
        "defend-the-center",
        f"{DEFEND_THE_CENTER}: one model, goals switched at test time",
        f"One model per seed trained with goals drawn per episode in [0, 1]^3, {thousands(runs[0]['steps'])} steps, then "
        f"10 greedy episodes per goal asked: the measurements at episode end (health 0 for a death). Tuning: "
        f"{seed_list(seeds_of(runs))} (a probe of longer offsets was rejected on them) "
        f"([report](reports/vizdoom_defend_the_center.md); {files(DEFEND_THE_CENTER_SOURCES)}).",
        header(
            f"goal asked ([{', '.join(DEFEND_THE_CENTER_MEASUREMENTS)}]); each cell: {seeds}",
            *DEFEND_THE_CENTER_MEASUREMENTS,
            "episode length (steps)",
        ),
        rows,
    )
    return table, []


INTRO = (
    "Read from the result files under `docs/results/` that each entry's report names (not rerun here). Greedy test "
    "episodes, at the end of training unless a table says otherwise; mean ± sd: over the seeds' means, the sample sd "
    "(n - 1). Tuning: the seeds a choice of the entry's settings rested on; fresh: the seeds that played no part in any. "
    "The maps' and ViZDoom's runs were made before the 1.0 API changes, with the entries as they are now; on the 1.0 "
    "code the small map's seed 0 keeps its verdict ([rerun](reports/rerun_1_0.md))."
)
SUMMARY_HEADER = header("entry", "metric", "DFP", "EnsembleDFP", "baseline")


def tables() -> dict[str, Table]:
    """Every table of the section by name, the summary of the entries' headline figures first."""
    sections = [small_map(), medium_map(), large_map(), health_gathering(), defend_the_center()]
    summary = Table(
        "summary",
        "At a glance",
        "Each entry's headline figure, from its table below (where its seeds' roles are).",
        SUMMARY_HEADER,
        [line for _, summary_rows in sections for line in summary_rows],
    )
    return {table.name: table for table in (summary, *(table for table, _ in sections))}


def table_lines(table: Table, level: str = "###") -> list[str]:
    """
    A table's lines on the page: its title, its description, its header and rows.

    :param level: the title's heading level
    """
    return [f"{level} {table.title}", "", *wrapped(table.description), "", table.header, *table.rows, ""]


def section(entries: dict[str, Table]) -> list[str]:
    """The page's lines of the section: its introduction, then each table under its title and description."""
    return [
        "## The other shipped entries",
        "",
        *wrapped(INTRO),
        "",
        *(line for table in entries.values() for line in table_lines(table)),
    ]


def wrapped(text: str) -> list[str]:
    """A paragraph in the page's line length."""
    return textwrap.wrap(text, 110, break_long_words=False, break_on_hyphens=False)
