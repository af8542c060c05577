"""
Sidecar manifests for the result files of ``docs/results/`` that have none, reconstructed from git:
``<file>.manifest.json`` next to each file, with the commit that added the file and its date, the
later commits that changed it (lines appended by other runs), the command that produced it (as its
report gives it), the seeds (read from the file's lines where they record them), the hyperparameter
entry at that commit and at the commit before it (the runs usually ran against the entry before
the commit that recorded them, which may also change the entry), the overrides the lines record,
and ``"reconstructed_from_git": true``. An existing manifest is left alone. Run once, from the
repository's root::

    PYTHONPATH=benchmarks python docs/reports/diagnostics/reconstruct_manifests.py            # writes the missing manifests
    PYTHONPATH=benchmarks python docs/reports/diagnostics/reconstruct_manifests.py --check    # lists what it would write
"""

import argparse
import json
import subprocess
from pathlib import Path
from typing import Any

import yaml

RESULTS = Path("docs/results")
DFP = "hyperparams/dfp.yml"
ENSEMBLE = "hyperparams/ensemble_dfp.yml"

MOUNTAIN_CAR = [(DFP, "MountainCar-v0")]
SMALL = [(DFP, "MiniGridDFP-Small-v0")]
MEDIUM = [(DFP, "MiniGridDFP-Medium-v0")]
LARGE = [(DFP, "MiniGridDFP-Large-v0"), (ENSEMBLE, "MiniGridDFP-Large-v0")]
D1 = [(DFP, "VizdoomDFP-HealthGathering-v1")]
D2 = [(DFP, "VizdoomDFP-HealthGatheringSupreme-v1")]
D1_D2 = D1 + D2
DEFEND = [(DFP, "VizdoomDFP-DefendTheCenter-v1")]
NO_ENTRY: list[tuple[str, str]] = []

SAMPLE = "python benchmarks/sample_efficiency.py"
ZOO = "python -m rl_zoo3.train --algo dfp --env MountainCar-v0 --num-threads 1 --seed N --eval-freq 1250 --eval-episodes 100"
MEDIUM_RUN = "python benchmarks/minigrid_maps.py medium"
SMALL_RUN = "python benchmarks/minigrid_maps.py small"
LARGE_RUN = "python benchmarks/minigrid_maps.py large --algo dfp"
HEALTH = "python benchmarks/vizdoom_health.py"
THROUGHPUT = "python benchmarks/throughput.py --steps 5000 --repeats 2"
REPEAT = "env_wrapper: [{gymnasium.wrappers.RepeatAction: {num_repeats: 4}}, sb3_dfp.envs.MountainCarEnergyMeasurements]"
GOAL_2 = (
    "env_wrapper: [{gymnasium.wrappers.RepeatAction: {num_repeats: 4}}, "
    "{sb3_dfp.envs.MountainCarEnergyMeasurements: {goal: [0.0, 0.0, 1.0, 2.0]}}]"
)

# EnsembleDFP's entries and commands
ENSEMBLE_MOUNTAIN_CAR = [(ENSEMBLE, "MountainCar-v0")]
ENSEMBLE_MEDIUM = [(ENSEMBLE, "MiniGridDFP-Medium-v0")]
ENSEMBLE_LARGE = [(ENSEMBLE, "MiniGridDFP-Large-v0")]
DFP_LARGE = [(DFP, "MiniGridDFP-Large-v0")]
ENSEMBLE_SAMPLE = f"{SAMPLE} --algo ensemble_dfp"
ENSEMBLE_ZOO = (
    "python -m rl_zoo3.train --algo ensemble_dfp --env MountainCar-v0 --num-threads 1 --seed N --eval-freq 1250 "
    "--eval-episodes 100"
)
ENSEMBLE_MEDIUM_RUN = f"{MEDIUM_RUN} --algo ensemble_dfp"
ENSEMBLE_LARGE_RUN = "python benchmarks/minigrid_maps.py large --algo ensemble_dfp"
GOAL_LOOPS = "PYTHONPATH=benchmarks python docs/reports/diagnostics/goal_loops.py"
CORRIDOR = "PYTHONPATH=benchmarks python docs/reports/diagnostics/ensemble_exploration.py"
# DFP's MountainCar entry as the zoo's overrides (the report's $DFP_ENTRY)
DFP_ENTRY = (
    "env_wrapper:[{'gymnasium.wrappers.RepeatAction':{'num_repeats':4}},"
    "{'sb3_dfp.envs.MountainCarEnergyMeasurements':{'goal':[0.0,0.0,1.0,4.0]}}] n_timesteps:20000 gradient_steps:16 "
    "learning_starts:250 exploration_fraction:0.1505 lr_decay_fraction:0.25"
)
# DFP's action-repeat schedules of the time, beside REPEAT or GOAL_2
REPEAT_SCHEDULES = (
    "n_timesteps: 20000, gradient_steps: 16, learning_starts: 250, exploration_fraction: 0.1505, lr_decay_fraction: 0.25"
)
RULE_MEDIUM = "(the decision rule, written before the runs of ensemble_medium_map_goal_following.md)"
RULE_LARGE = "(the decision rule, written before the runs of ensemble_large_map_exploration.md)"

# file: (report, hyperparameter entries, commands as the report gives them, curves or logs, notes)
FILES: dict[str, tuple[str, list[tuple[str, str]], list[str], str | None, str | None]] = {
    # MountainCar
    "mountain_car_table.md": (
        "mountain_car_tuning.md",
        MOUNTAIN_CAR,
        [
            f"{SAMPLE} --algo dfp ensemble_dfp --seeds 0 1 2 3 4 --log-folder docs/results/mountain_car",
            f"{SAMPLE} --algo dqn qrdqn --seeds 0 1 2 3 4 --eval-every 10000 --log-folder docs/results/mountain_car",
            "python benchmarks/plot_learning_curves.py --log-folder docs/results/mountain_car "
            "--out docs/images/mountain_car_first_touch_curves.png",
        ],
        "docs/results/mountain_car/",
        "sample_efficiency.py then stopped each run at its first evaluation >= -110 (first touch); the table is the "
        "printed one",
    ),
    "optuna_mountain_car.md": (
        "mountain_car_tuning.md",
        MOUNTAIN_CAR,
        [
            "python -m rl_zoo3.train --algo dfp --env MountainCar-v0 -optimize --n-trials 40 --num-threads 1 -n 40000 "
            "--n-evaluations 4 --eval-episodes 20 --n-startup-trials 8 --seed 1 --storage $S --study-name dfp-mountaincar-40k"
        ],
        "docs/results/mountain_car_confirmation/",
        "two workers (seeds 1 and 2) on one PostgreSQL study",
    ),
    "optuna_mountain_car.csv": (
        "mountain_car_tuning.md",
        MOUNTAIN_CAR,
        ["(the trials of the study in optuna_mountain_car.md)"],
        None,
        None,
    ),
    "mountain_car_final.jsonl": (
        "mountain_car_40k_entry.md",
        MOUNTAIN_CAR,
        [
            f"{SAMPLE} --seeds 10 11 12 13 14 --log-folder mountain_car_final --out docs/results/mountain_car_final.jsonl",
            f"{SAMPLE} --seeds 20 21 22 --log-folder docs/results/mountain_car_final "
            "--out docs/results/mountain_car_final.jsonl",
        ],
        "docs/results/mountain_car_final/",
        "seeds 30-39 ran with the 40k entry as an override, recorded in their lines",
    ),
    "mountain_car_timed.jsonl": (
        "mountain_car_40k_entry.md",
        MOUNTAIN_CAR,
        [f"{SAMPLE} --algo dfp --seeds 15 16 17 18 19", f"{SAMPLE} --algo dqn qrdqn --seeds 0 1 2 3 4 --eval-every 10000"],
        "docs/results/mountain_car_final/seed_15..19/",
        "one seed per command, two at a time",
    ),
    "mountain_car_horizon_64.jsonl": (
        "mountain_car_40k_probes.md",
        MOUNTAIN_CAR,
        [f'{SAMPLE} --seeds N --hyperparams "{{future_steps: [1, 2, 4, 8, 16, 32, 64]}}"'],
        "docs/results/mountain_car_horizon_64/",
        "the lines of seeds 10, 12, 14 and 17 do not record the override",
    ),
    "mountain_car_probes.jsonl": (
        "mountain_car_40k_probes.md",
        MOUNTAIN_CAR,
        [
            f'{SAMPLE} --seeds 10 14 --hyperparams "{{exploration_final_eps: 0.0}}"  '
            "(and lr_decay_factor: 1.0, buffer_size: 20000)"
        ],
        "docs/results/mountain_car_probes/",
        None,
    ),
    "mountain_car_action_values.jsonl": (
        "mountain_car_40k_probes.md",
        MOUNTAIN_CAR,
        ["python benchmarks/mountain_car_action_values.py probes/eps0/dfp/seed_10/model.zip --episodes 5"],
        None,
        "the models of mountain_car_probes.jsonl and mountain_car_horizon_64.jsonl (seed 16)",
    ),
    "mountain_car_exploration_duration.jsonl": (
        "mountain_car_40k_probes.md",
        MOUNTAIN_CAR,
        [f'{SAMPLE} --seeds N --hyperparams "{{exploration_duration: 10}}"  (and 100)'],
        "docs/results/mountain_car_exploration_duration/",
        "exploration_duration was renamed exploration_max_duration in 1.0",
    ),
    "mountain_car_bootstrapped_targets.jsonl": (
        "mountain_car_40k_probes.md",
        MOUNTAIN_CAR,
        [f'{SAMPLE} --seeds N --hyperparams "{{bootstrapped_target_weight: 0.5}}"  (and 1.0, log folder .../w10)'],
        "docs/results/mountain_car_bootstrapped_targets/",
        "bootstrapped_target_weight was removed in 1.0",
    ),
    "mountain_car_action_repeat.jsonl": (
        "mountain_car_action_repeat.md",
        MOUNTAIN_CAR,
        [
            f'{SAMPLE} --seeds N --eval-every 1250 --hyperparams "{{{REPEAT}, n_timesteps: 10000, gradient_steps: 16, '
            'learning_starts: 250}"'
        ],
        "docs/results/mountain_car_action_repeat/",
        "solved_at in decisions (4 env steps each)",
    ),
    "mountain_car_action_repeat_80k.jsonl": (
        "mountain_car_action_repeat.md",
        MOUNTAIN_CAR,
        [
            f'{SAMPLE} --seeds N --eval-every 1250 --hyperparams "{{{REPEAT}, n_timesteps: 20000, gradient_steps: 16, '
            'learning_starts: 250, exploration_fraction: 0.1505, lr_decay_fraction: 0.25}"',
            f"{SAMPLE} --seeds N --eval-every 1250  (seeds 30-44, the repeat entry then shipped)",
        ],
        "docs/results/mountain_car_action_repeat/80k/",
        "solved_at in decisions up to seed 29, in env steps from seed 30",
    ),
    "mountain_car_return_goal.jsonl": (
        "mountain_car_return_goal_2.md",
        MOUNTAIN_CAR,
        [f'{SAMPLE} --seeds N --eval-every 1250 --hyperparams "{{{GOAL_2}}}"'],
        "docs/results/mountain_car_return_goal/",
        "seeds 45-48 ran after the adoption, with the entry as written",
    ),
    "mountain_car_lr_decay.jsonl": (
        "mountain_car_lr_decay.md",
        MOUNTAIN_CAR,
        [f'{SAMPLE} --seeds N --eval-every 1250 --hyperparams "{{lr_decay_fraction: 0.5}}"  (and lr_decay_factor: 1.0)'],
        "docs/results/mountain_car_lr_decay/",
        "the lines record the probe's key only; the entry then had the goal [0, 0, 1, 2]",
    ),
    "mountain_car_zoo_constant_rate.jsonl": (
        "mountain_car_lr_decay.md",
        MOUNTAIN_CAR,
        [
            f"{ZOO} --log-folder docs/results/mountain_car_zoo/constant_rate/seed_N",
            "python benchmarks/zoo_runs.py docs/results/mountain_car_zoo/constant_rate/seed_* --action-repeat 4",
        ],
        "docs/results/mountain_car_zoo/constant_rate/",
        "the zoo then trained DFP at a constant learning rate",
    ),
    "mountain_car_zoo_entry.jsonl": (
        "mountain_car_return_goal_2.md",
        MOUNTAIN_CAR,
        [
            f"{ZOO} --log-folder docs/results/mountain_car_zoo/entry/seed_N",
            "python benchmarks/zoo_runs.py docs/results/mountain_car_zoo/entry/seed_* --action-repeat 4",
        ],
        "docs/results/mountain_car_zoo/entry/",
        "the goal-[0, 0, 1, 2] entry; seeds 69-78 with it as an override",
    ),
    "mountain_car_zoo_budget_120k.jsonl": (
        "mountain_car_entry.md",
        MOUNTAIN_CAR,
        [
            f"{ZOO} --hyperparams n_timesteps:30000 exploration_fraction:0.10033333333333333 "
            "lr_decay_fraction:0.16666666666666666 "
            "--log-folder docs/results/mountain_car_zoo/budget_120k/seed_N"
        ],
        "docs/results/mountain_car_zoo/budget_120k/",
        "on the goal-[0, 0, 1, 2] entry",
    ),
    "mountain_car_energy_pumping.jsonl": (
        "mountain_car_entry.md",
        NO_ENTRY,
        ["python benchmarks/mountain_car_energy_pumping.py --episodes 200"],
        None,
        "a scripted policy, no training",
    ),
    "mountain_car_zoo_return_goal_4.jsonl": (
        "mountain_car_entry.md",
        MOUNTAIN_CAR,
        [
            f"{ZOO} --hyperparams \"env_wrapper:[{{'gymnasium.wrappers.RepeatAction':{{'num_repeats':4}}}},"
            "{'sb3_dfp.envs.MountainCarEnergyMeasurements':{'goal':[0.0,0.0,1.0,4.0]}}]\" "
            "--log-folder docs/results/mountain_car_zoo/return_goal_4/seed_N",
            f"{ZOO} --log-folder ...  (seeds 84-90, the entry as written)",
            "python benchmarks/zoo_runs.py docs/results/mountain_car_zoo/return_goal_4/seed_* --action-repeat 4",
        ],
        "docs/results/mountain_car_zoo/return_goal_4/",
        None,
    ),
    "mountain_car_timed_return_goal_4.jsonl": (
        "mountain_car_entry.md",
        MOUNTAIN_CAR,
        [
            f"{SAMPLE} --seeds N --eval-every 1250 --log-folder docs/results/mountain_car_timed_return_goal_4",
            f"{SAMPLE} --algo dqn --seeds N --eval-every 10000 --log-folder docs/results/mountain_car_timed_return_goal_4",
        ],
        "docs/results/mountain_car_timed_return_goal_4/",
        "a chain of DFP's seeds 79-83 beside one of DQN's 0-4",
    ),
    # Goal following: the corridor and the one-step delay
    "goal_following_diagnosis.jsonl": (
        "goal_following.md",
        NO_ENTRY,
        ["python benchmarks/goal_following_diagnosis.py --seeds 0 1"],
        None,
        "the corridor of sb3_dfp.envs.corridor, DFP's defaults (no zoo entry)",
    ),
    "goal_following_probes.md": ("goal_following.md", MEDIUM, ["(single probe runs, commands in the file)"], None, None),
    "goal_following_temporal.jsonl": (
        "one_step_delay.md",
        NO_ENTRY,
        [
            'python benchmarks/goal_following_diagnosis.py --settings "default input scale" --seeds 0 1 2 '
            '[--hyperparams "{temporal_coefficients: uniform}"]'
        ],
        None,
        "the corridor, DFP's defaults (no zoo entry)",
    ),
    # MiniGrid small
    "minigrid_small.jsonl": (
        "minigrid_small.md",
        SMALL,
        [f"{SMALL_RUN} --seeds 0 1 2 3 4"],
        None,
        "rewritten at e596ac8 (the / 100 entry); the first version holds the runs before the input scales",
    ),
    "minigrid_small_confirmation.jsonl": ("minigrid_small.md", SMALL, [f"{SMALL_RUN} --seeds 5 6 7 8 9"], None, None),
    "minigrid_small_thesis_settings.jsonl": (
        "minigrid_small.md",
        SMALL,
        [f"{SMALL_RUN} --seeds 0 1 2 3 4"],
        None,
        "the entry before e596ac8: the thesis' learning rate and coefficients",
    ),
    "minigrid_small_probes.jsonl": (
        "minigrid_small.md",
        SMALL,
        [f'{SMALL_RUN} --seeds 5 6 7 8 9 --hyperparams "{{measurement_input_scales: [1000.0, 1000.0]}}"'],
        None,
        "also buffer_size: 50000 and handle_timeout_termination: false",
    ),
    "minigrid_small_fresh_seeds.jsonl": (
        "minigrid_small.md",
        SMALL,
        [f"{SMALL_RUN} --seeds 10 11 12 13 14"],
        None,
        "with and without the / 1000 override",
    ),
    "minigrid_small_input_scale_1000.jsonl": ("minigrid_small.md", SMALL, [f"{SMALL_RUN} --seeds 0 1 2 3 4"], None, None),
    # MiniGrid medium
    "minigrid_medium.jsonl": (
        "minigrid_medium_goal_following.md",
        MEDIUM,
        [f"{MEDIUM_RUN} --seeds 0"],
        None,
        "before the input-scale fix",
    ),
    "goal_following.jsonl": (
        "minigrid_medium_goal_following.md",
        MEDIUM,
        [f"{MEDIUM_RUN} --seeds 0 1 2 3 4", f"{MEDIUM_RUN} --seeds 0 --train-goal 1 0"],
        None,
        None,
    ),
    "goal_following_200k.jsonl": (
        "minigrid_medium_goal_following.md",
        MEDIUM,
        [f"{MEDIUM_RUN} --steps 200000 --seeds 0 1 2 3 4  (and --train-goal 1 0 --seeds 0)"],
        None,
        None,
    ),
    "goal_following_errors.jsonl": (
        "minigrid_medium_goal_following.md",
        MEDIUM,
        ['python benchmarks/prediction_errors.py MODEL --goals "[[1, 0], [0.97, 0.26]]" --episodes 10'],
        None,
        "models retrained with the entry, seeds 1 and 4",
    ),
    "goal_following_probes_2.jsonl": (
        "minigrid_medium_goal_following.md",
        MEDIUM,
        [f'{MEDIUM_RUN} --seeds 1 4 --hyperparams "{{...}}"'],
        None,
        "4x the gradient steps, batch 256, final epsilon 0",
    ),
    "goal_following_direction.jsonl": (
        "minigrid_medium_goal_following.md",
        MEDIUM,
        [f"{MEDIUM_RUN} --seeds 0 1 2 3 4", f"{MEDIUM_RUN} --seeds 0 --train-goal 1 0"],
        None,
        None,
    ),
    "goal_following_direction_confirmation.jsonl": (
        "minigrid_medium_goal_following.md",
        MEDIUM,
        [f"{MEDIUM_RUN} --seeds 5 6 7 8 9"],
        None,
        None,
    ),
    "goal_following_reference_seeds.jsonl": (
        "minigrid_medium_goal_following.md",
        MEDIUM,
        [f"{MEDIUM_RUN} --seeds 1 2 3 4 --train-goal 1 0"],
        None,
        "also holds seed 0's line of goal_following_direction.jsonl",
    ),
    "goal_following_bootstrapped_targets.jsonl": (
        "minigrid_medium_goal_following.md",
        MEDIUM,
        [f'{MEDIUM_RUN} --seeds 2 4 --hyperparams "{{bootstrapped_target_weight: 1.0}}"'],
        None,
        "bootstrapped_target_weight was removed in 1.0",
    ),
    "goal_following_direction_200k.jsonl": (
        "minigrid_medium_goal_following.md",
        MEDIUM,
        [f"{MEDIUM_RUN} --seeds 0 1 2 3 4 --steps 200000"],
        None,
        None,
    ),
    "goal_following_direction_200k_errors.jsonl": (
        "minigrid_medium_goal_following.md",
        MEDIUM,
        [
            "python benchmarks/prediction_errors.py benchmark_logs/medium/dfp/seed_1/model.zip "
            'benchmark_logs/medium/dfp/seed_2/model.zip --goals "[[1, 0]]" --episodes 10'
        ],
        None,
        None,
    ),
    "goal_following_short_exploration.jsonl": (
        "minigrid_medium_goal_following.md",
        MEDIUM,
        [f'{MEDIUM_RUN} --seeds 1 4 --hyperparams "{{exploration_fraction: 0.2}}"'],
        None,
        None,
    ),
    "goal_following_input_scale_1000.jsonl": (
        "minigrid_medium_goal_following.md",
        MEDIUM,
        [
            f'{MEDIUM_RUN} --seeds 0 1 2 3 4 --hyperparams "{{measurement_input_scales: [1000.0, 1000.0]}}"  '
            "(and --train-goal 1 0)"
        ],
        None,
        None,
    ),
    "goal_following_sphere.jsonl": (
        "minigrid_medium_even_directions.md",
        MEDIUM,
        [f'{MEDIUM_RUN} --seeds N --hyperparams "{{env_kwargs: {{goal_space: pos-neg-sphere}}}}"'],
        None,
        None,
    ),
    "goal_following_sphere_confirmation.jsonl": (
        "minigrid_medium_even_directions.md",
        MEDIUM,
        [f'{MEDIUM_RUN} --seeds N --hyperparams "{{env_kwargs: {{goal_space: pos-neg-sphere}}}}"'],
        None,
        None,
    ),
    "goal_following_sphere_seeds_10_14.jsonl": (
        "minigrid_medium_even_directions.md",
        MEDIUM,
        [f"{MEDIUM_RUN} --seeds 10 11 12 13 14"],
        None,
        None,
    ),
    "goal_following_direction_seeds_10_14.jsonl": (
        "minigrid_medium_even_directions.md",
        MEDIUM,
        [f'{MEDIUM_RUN} --seeds 10 11 12 13 14 --hyperparams "{{env_kwargs: {{goal_space: pos-neg}}}}"'],
        None,
        None,
    ),
    "goal_following_sphere_errors.jsonl": (
        "minigrid_medium_even_directions.md",
        MEDIUM,
        [
            "python benchmarks/prediction_errors.py benchmark_logs/medium/dfp/seed_7/model.zip "
            '--goals "[[1, 0], [0.97, 0.26], [0.97, -0.26]]" --episodes 10'
        ],
        None,
        None,
    ),
    "goal_following_weight_averaging.jsonl": (
        "minigrid_medium_weight_averaging.md",
        MEDIUM,
        [
            f'{MEDIUM_RUN} --seeds 10 11 12 13 14 0 1 2 3 4 --hyperparams "{{weight_averaging_tau: 0.001}}"',
            f"{MEDIUM_RUN} --seeds 5 6 7 8 9",
        ],
        None,
        "each line also holds the same run's trained weights' test",
    ),
    "goal_following_weight_averaging_rule.txt": (
        "minigrid_medium_weight_averaging.md",
        MEDIUM,
        ["(the rule, written before the runs)"],
        None,
        None,
    ),
    # MiniGrid large (DFP's rows)
    "minigrid_large.jsonl": (
        "minigrid_large.md",
        LARGE,
        ["python benchmarks/minigrid_maps.py large --algo ensemble_dfp dfp --seeds 0 1 2 3 4"],
        None,
        "counters read at / 5, before the measurement input scales",
    ),
    "minigrid_large_exploration.jsonl": (
        "minigrid_large.md",
        LARGE,
        [f"{LARGE_RUN} --seeds 1 2 3 4 5"],
        None,
        "DFP's rows; EnsembleDFP's are on its page",
    ),
    "minigrid_large_temporal_exploration.jsonl": (
        "minigrid_large.md",
        LARGE,
        [f'{LARGE_RUN} --seeds N --hyperparams "{{exploration_duration: 30}}"'],
        None,
        "exploration_duration was renamed exploration_max_duration in 1.0",
    ),
    "minigrid_large_event_replay.jsonl": (
        "minigrid_large.md",
        LARGE,
        [f'{LARGE_RUN} --seeds N --hyperparams "{{exploration_duration: 30, event_replay_fraction: 0.5}}"'],
        None,
        "DFP's rows; EnsembleDFP's are on its page",
    ),
    "minigrid_large_200k.jsonl": (
        "minigrid_large.md",
        LARGE,
        [f'{LARGE_RUN} --seeds N --steps 200000 --hyperparams "{{exploration_duration: 30, event_replay_fraction: 0.5}}"'],
        None,
        "DFP's rows; EnsembleDFP's are on its page",
    ),
    # ViZDoom
    "vizdoom_health.jsonl": (
        "vizdoom_health.md",
        D1,
        [f"{HEALTH} --algo random dfp dqn --steps 20000"],
        None,
        "before the episode-end fix: not comparable",
    ),
    "vizdoom_health_200k.jsonl": (
        "vizdoom_health.md",
        D1_D2,
        [f"{HEALTH} --env d1 --algo dfp ppo --steps 200000", f"{HEALTH} --env d2 --algo random dfp --steps 200000"],
        "docs/results/vizdoom_200k/",
        "also the 20k runs and the D2 baselines",
    ),
    "vizdoom_d1_episode_end_bisect.jsonl": (
        "vizdoom_health.md",
        D1,
        [f"{HEALTH} --env d1 --algo dfp --steps 20000 --seeds N"],
        None,
        "the lines record the commit each ran at",
    ),
    "vizdoom_health_60k.jsonl": (
        "vizdoom_health.md",
        D1,
        [f"{HEALTH} --env d1 --algo dfp --seeds N --eval-every 10000", f"{HEALTH} --env d1 --algo dqn ppo --seeds 0"],
        "docs/results/vizdoom_60k/",
        None,
    ),
    "vizdoom_health_100k.jsonl": (
        "vizdoom_health.md",
        D1,
        [
            f"{HEALTH} --env d1 --algo dfp --seeds N --steps 100000 --eval-every 20000 "
            '--hyperparams "{exploration_fraction: 0.1, lr_decay_fraction: 0.1}"'
        ],
        None,
        None,
    ),
    "vizdoom_health_d1_uniform.jsonl": (
        "vizdoom_health.md",
        D1,
        [f'{HEALTH} --env d1 --algo dfp --seeds N --hyperparams "{{temporal_coefficients: uniform}}"'],
        None,
        None,
    ),
    "vizdoom_health_d2_60k.jsonl": (
        "vizdoom_health.md",
        D2,
        [
            f"{HEALTH} --env d2 --algo dfp --seeds N --steps 60000 --eval-every 10000 "
            '--hyperparams "{exploration_fraction: 0.16667, lr_decay_fraction: 0.16667}"'
        ],
        None,
        None,
    ),
    "vizdoom_health_d2_short_exploration.jsonl": (
        "vizdoom_health.md",
        D2,
        [
            f"{HEALTH} --env d2 --algo dfp --seeds N --eval-every 50000 "
            '--hyperparams "{exploration_fraction: 0.05, lr_decay_fraction: 0.05}"'
        ],
        None,
        "seed 1 ran later with the entry as written",
    ),
    "vec_env_scaling_vizdoom.txt": (
        "vizdoom_health.md",
        D1,
        [
            "python benchmarks/vec_env_scaling.py --env VizdoomDFP-HealthGathering-v1 --algo dfp dqn "
            "--n-envs 1 2 4 --vec-env SubprocVecEnv --steps 3000 --repeats 1"
        ],
        None,
        None,
    ),
    "vizdoom_goals.jsonl": (
        "vizdoom_defend_the_center.md",
        DEFEND,
        ["python benchmarks/vizdoom_goals.py --seeds 0 1"],
        None,
        None,
    ),
    "vizdoom_goals_long_offsets.jsonl": (
        "vizdoom_defend_the_center.md",
        DEFEND,
        [
            'python benchmarks/vizdoom_goals.py --seeds N --hyperparams "{future_steps: [1, 2, 4, 8, 16, 32, 64, 128], '
            'temporal_coefficients: [0, 0, 0, 0.5, 0.5, 1, 1, 1]}"'
        ],
        None,
        None,
    ),
    # Throughput
    "throughput.txt": (
        "throughput.md",
        MOUNTAIN_CAR,
        ["python benchmarks/throughput.py --steps 10000 --repeats 2"],
        None,
        None,
    ),
    "throughput_partial.txt": ("throughput.md", MOUNTAIN_CAR, ["python benchmarks/throughput.py"], None, "under heavy load"),
    "throughput_input_scales.txt": ("throughput.md", MOUNTAIN_CAR, [THROUGHPUT], None, None),
    "throughput_final.txt": ("throughput.md", MOUNTAIN_CAR, [THROUGHPUT], None, None),
    "throughput_collection.txt": ("throughput.md", MOUNTAIN_CAR, [THROUGHPUT], None, None),
    "throughput_exploration_duration.txt": ("throughput.md", MOUNTAIN_CAR, [THROUGHPUT], None, None),
    "throughput_bootstrapped_targets.txt": ("throughput.md", MOUNTAIN_CAR, [THROUGHPUT], None, None),
    "throughput_action_stream.txt": ("throughput.md", MOUNTAIN_CAR, [THROUGHPUT], None, None),
    "throughput_inference_mode.txt": ("throughput.md", MOUNTAIN_CAR, [THROUGHPUT], None, None),
    "throughput_even_goals.txt": ("minigrid_medium_even_directions.md", MOUNTAIN_CAR, [THROUGHPUT], None, None),
    "throughput_weight_averaging.txt": ("minigrid_medium_weight_averaging.md", MOUNTAIN_CAR, [THROUGHPUT], None, None),
    "update_efficiency_collection.txt": (
        "throughput.md",
        MOUNTAIN_CAR,
        ["python benchmarks/update_efficiency.py --steps 300"],
        None,
        None,
    ),
    "vec_env_scaling.txt": (
        "throughput.md",
        MEDIUM,
        ["python benchmarks/vec_env_scaling.py --steps 6000 --repeats 2"],
        None,
        None,
    ),
    # EnsembleDFP: MountainCar
    "mountain_car_ensemble_zoo_dfp_entry.jsonl": (
        "ensemble_mountain_car.md",
        ENSEMBLE_MOUNTAIN_CAR + MOUNTAIN_CAR,
        [
            f'DFP_ENTRY="{DFP_ENTRY}"',
            f"{ENSEMBLE_ZOO} --log-folder docs/results/mountain_car_ensemble_zoo/seed_N --hyperparams $DFP_ENTRY  "
            "(seeds 69 and 70)",
            "python benchmarks/zoo_runs.py docs/results/mountain_car_ensemble_zoo/dfp_entry/seed_* --algo ensemble_dfp "
            "--action-repeat 4 --out docs/results/mountain_car_ensemble_zoo_dfp_entry.jsonl",
        ],
        "docs/results/mountain_car_ensemble_zoo/dfp_entry/",
        "DFP's entry as the zoo's overrides, every episode exploring by uncertainty (the thesis); stopped after two "
        "seeds by the rule; the folders were moved from mountain_car_ensemble_zoo/seed_N to .../dfp_entry/seed_N; the "
        "report gives the read-back for goal_directed only ('the same read-back for each folder')",
    ),
    "mountain_car_ensemble_zoo_goal_directed.jsonl": (
        "ensemble_mountain_car.md",
        ENSEMBLE_MOUNTAIN_CAR + MOUNTAIN_CAR,
        [
            f'DFP_ENTRY="{DFP_ENTRY}"',
            f"{ENSEMBLE_ZOO} --log-folder docs/results/mountain_car_ensemble_zoo/goal_directed/seed_N "
            "--hyperparams $DFP_ENTRY goal_directed_episodes:0.5  (seeds 69-72)",
            "python benchmarks/zoo_runs.py docs/results/mountain_car_ensemble_zoo/goal_directed/seed_* --algo ensemble_dfp "
            "--action-repeat 4 --out docs/results/mountain_car_ensemble_zoo_goal_directed.jsonl",
        ],
        "docs/results/mountain_car_ensemble_zoo/goal_directed/",
        "goal_directed_episodes was renamed goal_directed_probability in 1.0; the setting became the entry",
    ),
    "mountain_car_ensemble_zoo_entry.jsonl": (
        "ensemble_mountain_car.md",
        ENSEMBLE_MOUNTAIN_CAR,
        [
            f"{ENSEMBLE_ZOO} --log-folder docs/results/mountain_car_ensemble_zoo/entry/seed_N  (seeds 73-78)",
            "python benchmarks/zoo_runs.py docs/results/mountain_car_ensemble_zoo/entry/seed_* --algo ensemble_dfp "
            "--action-repeat 4 --out docs/results/mountain_car_ensemble_zoo_entry.jsonl",
        ],
        "docs/results/mountain_car_ensemble_zoo/entry/",
        "the entry as written, no overrides; the report gives the read-back for goal_directed only ('the same "
        "read-back for each folder')",
    ),
    "mountain_car_ensemble_final.jsonl": (
        "ensemble_mountain_car.md",
        ENSEMBLE_MOUNTAIN_CAR,
        [
            f"{ENSEMBLE_SAMPLE} --seeds 15 16 17 18 --log-folder ens_final "
            "--out docs/results/mountain_car_ensemble_final.jsonl  "
            "(then --seeds 19, --seeds 10 11 and --seeds 12 13 14 the same way)"
        ],
        "docs/results/mountain_car_ensemble_final/",
        "the 40k entry of the day, no override (today's entry needs the report's ENTRY_40K); curves of seeds 10-14 and "
        "19 only",
    ),
    "mountain_car_ensemble_action_repeat.jsonl": (
        "ensemble_mountain_car.md",
        ENSEMBLE_MOUNTAIN_CAR,
        [
            f'{ENSEMBLE_SAMPLE} --seeds 10 --eval-every 1250 --hyperparams "{{{REPEAT}, {REPEAT_SCHEDULES}}}" '
            "--log-folder docs/results/mountain_car_ensemble_action_repeat "
            "--out docs/results/mountain_car_ensemble_action_repeat.jsonl  (and seed 11, side by side)"
        ],
        "docs/results/mountain_car_ensemble_action_repeat/",
        "overrides over the 40k entry of the day (today they also take goal_directed_probability: 0.0); solved_at in "
        "env steps; the curves moved from .../ensemble_dfp/seed_N",
    ),
    "mountain_car_ensemble_return_goal.jsonl": (
        "ensemble_mountain_car.md",
        ENSEMBLE_MOUNTAIN_CAR,
        [
            f'{ENSEMBLE_SAMPLE} --seeds 36 --eval-every 1250 --hyperparams "{{{GOAL_2}, {REPEAT_SCHEDULES}}}" '
            "--log-folder docs/results/mountain_car_ensemble_return_goal "
            "--out docs/results/mountain_car_ensemble_return_goal.jsonl  (and seed 62, side by side)"
        ],
        "docs/results/mountain_car_ensemble_return_goal/",
        "overrides over the 40k entry of the day (today they also take goal_directed_probability: 0.0); decided before "
        "the runs to change no entry; the curves moved from .../ensemble_dfp/seed_N",
    ),
    "mountain_car_ensemble_goal_directed.jsonl": (
        "ensemble_mountain_car.md",
        ENSEMBLE_MOUNTAIN_CAR,
        [
            f'{ENSEMBLE_SAMPLE} --seeds 16 --hyperparams "{{goal_directed_episodes: 0.5}}" '
            "--out docs/results/mountain_car_ensemble_goal_directed.jsonl  (and seed 18, side by side)"
        ],
        "docs/results/mountain_car_ensemble_goal_directed/",
        "an override of the 40k entry of the day; goal_directed_episodes was renamed goal_directed_probability in 1.0; "
        "the curves moved from .../ensemble_dfp/seed_N",
    ),
    # EnsembleDFP: the medium map
    "ensemble_medium.jsonl": (
        "ensemble_medium_map_goal_following.md",
        ENSEMBLE_MEDIUM,
        [
            f'{ENSEMBLE_MEDIUM_RUN} --seeds 0 1 --hyperparams "{{goal_directed_episodes: 0.5}}" '
            "--out docs/results/ensemble_medium.jsonl",
            f"{ENSEMBLE_MEDIUM_RUN} --seeds 2 3 4 5 6 7 --out docs/results/ensemble_medium.jsonl",
        ],
        None,
        "seeds 0 and 1 before goal-directed episodes were in the entry; goal_directed_episodes was renamed "
        "goal_directed_probability in 1.0; today: {uncertainty_exploration_end: 1.0, weight_averaging_tau: 1.0}",
    ),
    "ensemble_medium_thesis.jsonl": (
        "ensemble_medium_map_goal_following.md",
        ENSEMBLE_MEDIUM,
        [f"{ENSEMBLE_MEDIUM_RUN} --seeds 0 1 --out docs/results/ensemble_medium_thesis.jsonl"],
        None,
        "goal_directed_probability 0 was the entry's value of the day (no override); today: {goal_directed_probability: "
        "0.0, uncertainty_exploration_end: 1.0, weight_averaging_tau: 1.0}",
    ),
    "ensemble_medium_sphere.jsonl": (
        "ensemble_medium_map_goal_following.md",
        ENSEMBLE_MEDIUM,
        [
            f'{ENSEMBLE_MEDIUM_RUN} --seeds 0 1 --hyperparams "{{env_kwargs: {{goal_space: pos-neg-sphere}}}}" '
            "--out docs/results/ensemble_medium_sphere.jsonl"
        ],
        None,
        "stopped after seeds 0 and 1 by its rule (written before the runs, in the report only)",
    ),
    "ensemble_medium_goal_directed.jsonl": (
        "ensemble_medium_map_goal_following.md",
        ENSEMBLE_MEDIUM,
        [
            f'{ENSEMBLE_MEDIUM_RUN} --seeds 0 1 2 3 4 --hyperparams "{{goal_directed_episodes: 0.75}}" '
            "--out docs/results/ensemble_medium_goal_directed.jsonl"
        ],
        None,
        "goal_directed_episodes was renamed goal_directed_probability in 1.0",
    ),
    "ensemble_medium_goal_directed_rule.txt": (
        "ensemble_medium_map_goal_following.md",
        ENSEMBLE_MEDIUM,
        [RULE_MEDIUM],
        None,
        "section 4's rule, written 2026-12-18 ~10:20 UTC",
    ),
    "ensemble_medium_rerun.jsonl": (
        "ensemble_medium_map_goal_following.md",
        ENSEMBLE_MEDIUM,
        [f"{ENSEMBLE_MEDIUM_RUN} --seeds 0 1 4 7 --out docs/results/ensemble_medium_rerun.jsonl"],
        None,
        "the first entry's seeds retrained on 2026-12-18's libraries; they do not give ensemble_medium.jsonl's lines",
    ),
    "ensemble_medium_old_commit.jsonl": (
        "ensemble_medium_map_goal_following.md",
        ENSEMBLE_MEDIUM,
        [
            "git worktree add /tmp/f0efac1 f0efac1 && cd /tmp/f0efac1 && PYTHONPATH=. python benchmarks/minigrid_maps.py "
            "medium --algo ensemble_dfp --seeds 0"
        ],
        None,
        "ran at f0efac1 (the commit that recorded ensemble_medium.jsonl), so its entry is f0efac1's, on 2026-12-18's "
        "libraries (recorded in the line); the report's command gives no --out",
    ),
    "ensemble_medium_weight_averaging.jsonl": (
        "ensemble_medium_map_goal_following.md",
        ENSEMBLE_MEDIUM,
        [
            f'{ENSEMBLE_MEDIUM_RUN} --seeds 0 1 2 3 4 --hyperparams "{{weight_averaging_tau: 0.001}}" '
            "--out docs/results/ensemble_medium_weight_averaging.jsonl",
            f"{ENSEMBLE_MEDIUM_RUN} --seeds 5 6 7 8 9 --log-folder benchmark_logs/entry "
            "--out docs/results/ensemble_medium_weight_averaging.jsonl",
        ],
        None,
        "seeds 5-9 ran the entry as written, after the adoption; each line also holds the same run's trained weights' "
        "test (test_goals_trained_weights); today: {uncertainty_exploration_end: 1.0}",
    ),
    "ensemble_medium_weight_averaging_rule.txt": (
        "ensemble_medium_map_goal_following.md",
        ENSEMBLE_MEDIUM,
        [RULE_MEDIUM],
        None,
        "section 6's rule, written 2026-12-18",
    ),
    "ensemble_medium_averaged_sphere.jsonl": (
        "ensemble_medium_map_goal_following.md",
        ENSEMBLE_MEDIUM,
        [
            f'{ENSEMBLE_MEDIUM_RUN} --seeds 0 1 --hyperparams "{{env_kwargs: {{goal_space: pos-neg-sphere}}}}" '
            "--log-folder benchmark_logs/sphere --out docs/results/ensemble_medium_averaged_sphere.jsonl"
        ],
        None,
        "stopped after seed 1 by the rule of ensemble_medium_averaged_probes_rule.txt",
    ),
    "ensemble_medium_averaged_goal_directed.jsonl": (
        "ensemble_medium_map_goal_following.md",
        ENSEMBLE_MEDIUM,
        [
            f'{ENSEMBLE_MEDIUM_RUN} --seeds 0 1 2 3 4 5 --hyperparams "{{goal_directed_episodes: 0.75}}" '
            "--log-folder benchmark_logs/goal_directed --out docs/results/ensemble_medium_averaged_goal_directed.jsonl"
        ],
        None,
        "goal_directed_episodes was renamed goal_directed_probability in 1.0; seed 5 ran beside seed 4",
    ),
    "ensemble_medium_averaged_probes_rule.txt": (
        "ensemble_medium_map_goal_following.md",
        ENSEMBLE_MEDIUM,
        [RULE_MEDIUM],
        None,
        "section 7's rule, written 2026-12-18 ~16:20 UTC",
    ),
    "ensemble_medium_exploration_end.jsonl": (
        "ensemble_medium_map_goal_following.md",
        ENSEMBLE_MEDIUM,
        [
            f'{ENSEMBLE_MEDIUM_RUN} --seeds N --hyperparams "{{uncertainty_exploration_fraction: 0.8}}" '
            "--log-folder benchmark_logs/exploration_end --out docs/results/ensemble_medium_exploration_end.jsonl"
        ],
        None,
        "seeds 0-9 in two queues (0 2 4 6 8 and 1 3 5 7 9), one seed per command; uncertainty_exploration_fraction was "
        "renamed uncertainty_exploration_end in 1.0; the entry as shipped needs no override",
    ),
    "ensemble_medium_exploration_end_rule.txt": (
        "ensemble_medium_map_goal_following.md",
        ENSEMBLE_MEDIUM,
        [RULE_MEDIUM],
        None,
        "section 8's rule, written 2026-12-18 ~18:55 UTC",
    ),
    "goal_following_test_epsilon.jsonl": (
        "ensemble_medium_map_goal_following.md",
        ENSEMBLE_MEDIUM + MEDIUM,
        [
            f"{MEDIUM_RUN} --algo dfp --seeds N --log-folder benchmark_logs/dfp_entry  (DFP's entry retrained)",
            f"{GOAL_LOOPS} benchmark_logs/exploration_end/medium/ensemble_dfp/seed_N/model.zip --goal G1 G2 "
            "--epsilon 0.05 --out docs/results/goal_following_test_epsilon.jsonl",
            f"{GOAL_LOOPS} benchmark_logs/dfp_entry/medium/dfp/seed_N/model.zip --goal G1 G2 "
            "--epsilon 0.05 --out docs/results/goal_following_test_epsilon.jsonl",
        ],
        None,
        "each model (seeds 0-9) and goal; the ensemble's models are those of ensemble_medium_exploration_end.jsonl",
    ),
    "ensemble_medium_exploration_half.jsonl": (
        "ensemble_medium_map_goal_following.md",
        ENSEMBLE_MEDIUM,
        [
            f'{ENSEMBLE_MEDIUM_RUN} --seeds N --hyperparams "{{uncertainty_exploration_fraction: 0.5}}" '
            "--log-folder benchmark_logs/exploration_half --out docs/results/ensemble_medium_exploration_half.jsonl"
        ],
        None,
        "seeds 0-9 in two queues (0 2 4 6 8 and 1 3 5 7 9), one seed per command; uncertainty_exploration_fraction was "
        "renamed uncertainty_exploration_end in 1.0: today {uncertainty_exploration_end: 0.5}",
    ),
    "ensemble_medium_exploration_half_rule.txt": (
        "ensemble_medium_map_goal_following.md",
        ENSEMBLE_MEDIUM + MEDIUM,
        [RULE_MEDIUM],
        None,
        "section 10's rule, written 2026-12-20 ~10:25 UTC; it also fixes the Question's target against DFP's entry",
    ),
    # EnsembleDFP: the large map
    "minigrid_large_input_scale_100.jsonl": (
        "ensemble_large_map_diagnosis.md",
        ENSEMBLE_LARGE,
        [f"{ENSEMBLE_LARGE_RUN} --seeds 0 1 --out docs/results/minigrid_large_input_scale_100.jsonl"],
        None,
        "the input scale / 100 was the default of the day (the large entry reads / 5 since); the large entry was the "
        "thesis' settings at 100k steps",
    ),
    "ensemble_corridor.jsonl": (
        "ensemble_large_map_diagnosis.md",
        ENSEMBLE_LARGE,
        [
            f"{ENSEMBLE_LARGE_RUN} --seeds 0 --checkpoint-every 5000 --log-folder /tmp/runs/diag",
            f"{CORRIDOR} /tmp/runs/diag/large/ensemble_dfp/seed_0/checkpoints/*.zip --rollouts 10 "
            "--plot docs/images/ensemble_corridor.png --out docs/results/ensemble_corridor.jsonl",
        ],
        None,
        "the large entry of the day: the thesis' settings at 100k steps (today: --steps 100000 and the report's THESIS "
        "override); the checkpoints were under /tmp/runs/diag, outside the repository",
    ),
    "ensemble_probes.jsonl": (
        "ensemble_large_map_diagnosis.md",
        ENSEMBLE_LARGE,
        [
            f"{ENSEMBLE_LARGE_RUN} --seeds 0 --checkpoint-every 5000 --log-folder /tmp/runs/probeA "
            '--hyperparams "{exploration_score: disagreement}" --out docs/results/ensemble_probes.jsonl',
            f"{ENSEMBLE_LARGE_RUN} --seeds 0 1 --hyperparams "
            '"{exploration_initial_eps: 0.0, exploration_final_eps: 0.0, buffer_size: 100000, goal_directed_episodes: 0.5}" '
            "--out docs/results/ensemble_probes.jsonl",
        ],
        None,
        "the other probes are the same command with the overrides each line's hyperparams records; exploration_score: "
        "disagreement and bootstrap: true were removed in 1.0 (72d7e67; run at its parent b0c4ecb); "
        "goal_directed_episodes was renamed goal_directed_probability in 1.0",
    ),
    "ensemble_corridor_no_epsilon.jsonl": (
        "ensemble_large_map_diagnosis.md",
        ENSEMBLE_LARGE,
        [
            f"{CORRIDOR} /tmp/runs/probeC/large/ensemble_dfp/seed_0/checkpoints/*.zip "
            "--out docs/results/ensemble_corridor_no_epsilon.jsonl"
        ],
        None,
        "probe C's checkpoints (ensemble_probes.jsonl: epsilon 0, with --checkpoint-every 5000); the command is "
        "reconstructed from the models' paths in the file",
    ),
    "ensemble_rollouts_disagreement.jsonl": (
        "ensemble_large_map_diagnosis.md",
        ENSEMBLE_LARGE,
        [
            f"{CORRIDOR} /tmp/runs/probeA/large/ensemble_dfp/seed_0/checkpoints/model_100000_steps.zip --rollouts 10 "
            "--out docs/results/ensemble_rollouts_disagreement.jsonl"
        ],
        None,
        "the rule alone on probe A's and B's final models (the rollout lines only), reconstructed from the models' "
        "paths; exploration_score: disagreement and bootstrap: true were removed in 1.0 (72d7e67)",
    ),
    "minigrid_large_exploration_200k.jsonl": (
        "ensemble_large_map_exploration.md",
        ENSEMBLE_LARGE,
        [f"{ENSEMBLE_LARGE_RUN} --seeds 1 5 --steps 200000 --out docs/results/minigrid_large_exploration_200k.jsonl"],
        None,
        'J, the entry of the day (uniform replay): on today\'s entry add --hyperparams "{event_replay_fraction: 0.0}"',
    ),
    "minigrid_large_bootstrapped_targets.jsonl": (
        "ensemble_large_map_exploration.md",
        DFP_LARGE,
        [
            f"{LARGE_RUN} --seeds 2 3 --out docs/results/minigrid_large_bootstrapped_targets.jsonl "
            '--hyperparams "{exploration_duration: 30, bootstrapped_target_weight: 1.0}"'
        ],
        None,
        "bootstrapped_target_weight was removed in 1.0 (72d7e67; run at its parent b0c4ecb); exploration_duration was "
        "renamed exploration_max_duration in 1.0",
    ),
    "minigrid_large_event_replay_rule.txt": (
        "ensemble_large_map_exploration.md",
        LARGE,
        [RULE_LARGE],
        None,
        "section 3's rule, written 2026-12-17 ~18:10 UTC, with additions at 18:18 and 19:45 UTC before those runs",
    ),
    "minigrid_large_200k_rule.txt": (
        "ensemble_large_map_exploration.md",
        LARGE,
        [RULE_LARGE],
        None,
        "section 4's rule, written 2026-12-17 ~20:55 UTC, with an addition at ~22:00 UTC before those runs",
    ),
    # EnsembleDFP: throughput
    "throughput_after_hardening.txt": (
        "ensemble_throughput.md",
        MOUNTAIN_CAR,
        [THROUGHPUT],
        None,
        "after the hardening changes (issue 14), the machine otherwise idle",
    ),
    "update_efficiency.txt": (
        "ensemble_throughput.md",
        MOUNTAIN_CAR,
        ["PYTHONPATH=benchmarks python docs/reports/diagnostics/update_efficiency.py --steps 300"],
        None,
        "the file's first line gives python benchmarks/update_efficiency.py, the script's path then",
    ),
}


def git(*arguments: str) -> str:
    return subprocess.run(["git", *arguments], check=True, capture_output=True, text=True).stdout


def commits_of(path: str) -> list[tuple[str, str]]:
    """(hash, ISO date) of the commits that changed ``path``, oldest first."""
    lines = git("log", "--format=%H %aI", "--", path).split()
    return list(reversed(list(zip(lines[::2], lines[1::2], strict=True))))


def entry_at(commit: str, hyperparams: str, env_id: str) -> dict[str, Any] | None:
    try:
        text = git("show", f"{commit}:{hyperparams}")
    except subprocess.CalledProcessError:
        return None
    entry = (yaml.safe_load(text) or {}).get(env_id)
    # Plain JSON values (the zoo's YAML has tagged floats and strings of Python dicts)
    return json.loads(json.dumps(entry, default=str)) if entry is not None else None


def from_lines(path: Path) -> tuple[list[int], list[Any]]:
    """The seeds and the distinct overrides the JSON lines of ``path`` record."""
    seeds: set[int] = set()
    overrides: list[Any] = []
    if path.suffix != ".jsonl":
        return [], []
    for line in path.read_text().splitlines():
        if not line.strip():
            continue
        record = json.loads(line)
        if isinstance(record.get("seed"), int):
            seeds.add(record["seed"])
        for key in ("hyperparams", "overrides"):
            if record.get(key) and record[key] not in overrides:
                overrides.append(record[key])
    return sorted(seeds), overrides


def manifest(name: str) -> dict[str, Any]:
    report, entries, commands, curves, notes = FILES[name]
    path = RESULTS / name
    history = commits_of(str(path))
    added, added_date = git("log", "--diff-filter=A", "--format=%H %aI", "--", str(path)).split()[-2:]
    seeds, overrides = from_lines(path)
    result: dict[str, Any] = {
        "file": str(path),
        "reconstructed_from_git": True,
        "added_by_commit": added,
        "date": added_date,
        "later_commits": [{"commit": commit, "date": date} for commit, date in history if commit != added],
        "commands": commands,
        "seeds": seeds,
        "overrides_recorded_in_lines": overrides,
        "hyperparameter_entries": [
            {
                "file": hyperparams,
                "env_id": env_id,
                "at_commit": entry_at(added, hyperparams, env_id),
                "at_parent_commit": entry_at(f"{added}^", hyperparams, env_id),
            }
            for hyperparams, env_id in entries
        ],
        "report": f"docs/reports/{report}",
    }
    if curves:
        result["curves_or_logs"] = curves
    if notes:
        result["notes"] = notes
    return result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--check", action="store_true", help="list the manifests that would be written, write nothing")
    args = parser.parse_args()
    for name in sorted(FILES):
        target = RESULTS / f"{name}.manifest.json"
        if not (RESULTS / name).exists() or target.exists():
            print(f"skip  {target} ({'no data file' if not (RESULTS / name).exists() else 'exists'})")
            continue
        print(f"write {target}")
        if not args.check:
            target.write_text(json.dumps(manifest(name), indent=2) + "\n")


if __name__ == "__main__":
    main()
