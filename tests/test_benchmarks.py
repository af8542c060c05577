"""The benchmark scripts keep running (tiny budgets: what they measure is not checked here)."""

import json
import os
import subprocess
import sys
import time
from pathlib import Path
from types import SimpleNamespace

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from benchmark_utils import load_entry, make_env, make_model, read_entries
from ensemble_exploration import score_parts
from goal_following_table import green_kept_per_seed
from minigrid_maps import first_optimum_and_kept
from mountain_car_action_values import Counterfactual
from mountain_car_energy_pumping import PushWithTheVelocity
from prediction_errors import episode_statistics
from sample_efficiency import TimedEvalCallback, stayed_solved
from stable_baselines3 import DQN
from zoo_runs import env_steps_at

from sb3_dfp import DFP
from sb3_dfp.ensemble_dfp.policies import exploration_scores
from sb3_dfp.envs import MountainCarEnergyMeasurements

REPOSITORY = Path(__file__).parent.parent
BENCHMARKS = REPOSITORY / "benchmarks"
DIAGNOSTICS = REPOSITORY / "docs" / "reports" / "diagnostics"


def run_script(name: str, *arguments: str, folder: Path) -> str:
    """Run a release benchmark, or a diagnostic (which reads the benchmarks' helpers from ``PYTHONPATH``)."""
    script = BENCHMARKS / name if (BENCHMARKS / name).exists() else DIAGNOSTICS / name
    environment = {**os.environ, "PYTHONPATH": str(BENCHMARKS)}
    command = [sys.executable, str(script), *arguments]
    return subprocess.run(command, cwd=folder, env=environment, capture_output=True, text=True, check=True, timeout=600).stdout


def read_results(path: Path) -> list[dict]:
    return [json.loads(line) for line in path.read_text().splitlines()]


@pytest.mark.parametrize(
    ("mean_rewards", "expected"),
    [
        ([-150, -105, -108, -120, -109], 0.667),  # solved at the 2nd, then 2 of the 3 later ones stay
        ([-150, -130, -105], None),  # solved at the last: no evaluation after it
        ([-150, -130, -120], None),  # never solved
        ([-100, -100, -100], 1.0),
    ],
)
def test_stayed_solved_counts_the_evaluations_after_the_first_solve(mean_rewards, expected):
    # Two episodes per evaluation, averaged as the EvalCallback file is
    results = np.repeat(np.array(mean_rewards, dtype=float)[:, None], 2, axis=1)
    assert stayed_solved({"results": results}) == expected


def test_env_steps_of_the_zoo_timesteps_with_an_action_repeat():
    # Episodes of 10 and 8 env steps took 3 and 2 timesteps at 4 env steps each (the last one short)
    timesteps = np.array([2, 3, 4, 5, 7])
    assert env_steps_at(timesteps, np.array([10, 8]), action_repeat=4).tolist() == [8, 10, 14, 18, 26]
    assert env_steps_at(timesteps, np.array([10, 8]), action_repeat=1).tolist() == timesteps.tolist()


@pytest.mark.parametrize(
    ("green_goals", "expected"),
    [([2, 20, 20, 19], (1, True)), ([2, 20, 18, 20], (1, False)), ([14, 14, 19], (None, False)), ([20], (0, True))],
)
def test_small_map_optimum_and_whether_it_is_kept(green_goals, expected):
    assert first_optimum_and_kept(np.array(green_goals, dtype=float)) == expected


def test_energy_pumping_reaches_the_flag_but_not_in_110_steps(tmp_path):
    # The baseline the MountainCar goal is weighed against: it swings up every time, never fast
    output = run_script("mountain_car_energy_pumping.py", "--episodes", "5", "--action-repeats", "4", folder=tmp_path)
    result = json.loads(output)
    assert result["action_repeat"] == 4 and result["episodes"] == 5
    assert -200.0 < result["worst"] <= result["best"] < -110.0
    policy = PushWithTheVelocity()
    assert policy.predict(np.array([[-0.5, 0.0], [-0.5, -0.01], [0.2, 0.03]]))[0].tolist() == [2, 0, 2]


def test_counterfactual_of_the_action_taken_replays_the_real_episode():
    # An untrained model's greedy policy is deterministic: put in the real episode's first state,
    # the counterfactual car must earn the objective the real measurements show at the offsets
    env = MountainCarEnergyMeasurements(gym.make("MountainCar-v0"))
    scales = [0.5, 0.05, 0.0005, 10.0]  # the shipped entry's: energy changes weigh as much as the time's
    model = DFP("MlpPolicy", env, temporal_coefficients="uniform", measurement_scales=scales, seed=0)
    counterfactual = Counterfactual(model, env.measure, env.goal)
    observation, _ = env.reset(seed=3)
    start_state = np.array(env.unwrapped.state)
    first_action = int(model.predict(observation, deterministic=True)[0])
    measurements = [observation["measurements"]]
    for _ in range(max(model.future_steps)):
        observation, *_ = env.step(model.predict(observation, deterministic=True)[0])
        measurements.append(observation["measurements"])
    changes = np.array(measurements)[list(model.future_steps)] - measurements[0]
    expected = (changes * counterfactual.weights).sum()
    assert counterfactual.actual_objective(start_state, 0.0, first_action) == pytest.approx(expected, rel=1e-4)
    # Another first action leads elsewhere; the predictions are the model's own
    other = (first_action + 1) % 3
    assert counterfactual.actual_objective(start_state, 0.0, other) != pytest.approx(expected, rel=1e-4)
    predicted = counterfactual.predicted_objectives(start_state, 0.0)
    assert predicted.shape == (3,) and int(np.argmax(predicted)) == first_action


@pytest.mark.slow
def test_sample_efficiency_and_learning_curves(tmp_path):
    run_script(
        "sample_efficiency.py",
        *("--algo", "dfp", "dqn", "--seeds", "0", "--max-steps", "1500", "--eval-every", "500", "--eval-episodes", "1"),
        *("--out", "results.jsonl", "--hyperparams", "{learning_starts: 500}"),
        folder=tmp_path,
    )
    results = read_results(tmp_path / "results.jsonl")
    assert [(result["algo"], result["budget"], result["solved_at"]) for result in results] == [
        ("dfp", 1500, None),
        ("dqn", 1500, None),
    ]
    # The whole budget is trained (no stop at a first solve), and the final policy is reported,
    # in env steps: DFP's entry acts every 4 (fewer in the last action of an episode that reaches the flag)
    dfp_steps, dqn_steps = (result["final_at"] for result in results)
    assert 5900 <= dfp_steps <= 6000 and dqn_steps == 1500
    assert all(result["stayed_solved"] is None for result in results)
    run_folder = tmp_path / "benchmark_logs" / "dfp" / "seed_0"
    assert np.load(run_folder / "evaluations.npz")["timesteps"].tolist() == [500, 1000, 1500]
    env_steps = np.load(run_folder / "env_steps.npy")
    assert env_steps[-1] == dfp_steps and np.all(np.abs(env_steps - [2000, 4000, 6000]) <= 100)

    assert all(result["training_seconds"] > 0 and result["evaluation_seconds"] > 0 for result in results)
    # Each line says what ran: the code, the command, the seed and the resolved hyperparameters
    dfp_manifest, dqn_manifest = (result["manifest"] for result in results)
    assert len(dfp_manifest["commit"]) == 40 and "sample_efficiency.py" in dfp_manifest["command"]
    assert dfp_manifest["seeds"] == [0] and dfp_manifest["hyperparameters"]["learning_starts"] == 500
    assert dfp_manifest["hyperparameters"]["future_steps"] == [1, 2, 4, 8, 16, 32]
    assert dqn_manifest["hyperparameters"]["policy"] == "DQNPolicy"

    table = run_script("plot_learning_curves.py", "--out", "curves.png", folder=tmp_path)
    assert "| DFP | 0/1 | not solved | - (-200.0) |" in table
    assert (tmp_path / "curves.png").stat().st_size > 10_000


@pytest.mark.slow
def test_minigrid_benchmark_reports_goals_per_colour(tmp_path):
    arguments = ("--seeds", "0", "--steps", "600", "--eval-episodes", "1", "--out", "maps.jsonl", "--eval-every", "300")
    run_script("minigrid_maps.py", "small", *arguments, folder=tmp_path)
    overrides = ("--checkpoint-every", "300", "--hyperparams", "{goal_directed_probability: 0.5}")
    run_script("minigrid_maps.py", "large", "--algo", "ensemble_dfp", *arguments, *overrides, folder=tmp_path)
    small, large = read_results(tmp_path / "maps.jsonl")
    assert small["eval_steps"] == [300, 600] and len(small["eval_green_goals"]) == 2
    assert small["final_green_goals"] == small["eval_green_goals"][-1]
    assert set(large["test_goals"]) == {"[0.0, 1.0]", "[1.0, 1.0]"}
    assert len(large["training_goals"]) == 2 and large["steps"] == 600
    assert large["hyperparams"] == {"goal_directed_probability": 0.5} and large["blue_episodes"] == []
    run_folder = tmp_path / "benchmark_logs" / "large" / "ensemble_dfp" / "seed_0"
    assert (run_folder / "model.zip").exists()
    # The exploration diagnosis along the corridor, on the checkpoints, and the exploration table
    checkpoints = sorted(str(path) for path in (run_folder / "checkpoints").glob("*.zip"))
    assert len(checkpoints) == 2
    run_script(
        "ensemble_exploration.py", *checkpoints, "--rollouts", "1", "--plot", "corridor.png", "--out", "corridor.jsonl",
        folder=tmp_path,
    )  # fmt: skip
    *rows, first_rollout, last_rollout = read_results(tmp_path / "corridor.jsonl")
    # An analysis of saved models gets the code's manifest from report()
    assert all("ensemble_exploration.py" in row["manifest"]["command"] for row in [*rows, last_rollout])
    assert [row["step"] for row in rows] == [300] * 13 + [600] * 13
    assert (first_rollout["step"], last_rollout["step"]) == (300, 600) and 0.0 <= last_rollout["turn_share"] <= 1.0
    assert 1 <= last_rollout["farthest_x"][0] <= 17
    assert len(rows[0]["forward"]["blue_std"]) == 6 and (tmp_path / "corridor.png").stat().st_size > 10_000
    table = run_script("exploration_table.py", "maps.jsonl", folder=tmp_path)
    assert "| ensemble_dfp (goal_directed_probability=0.5), 0k steps | 0 | 0 |" in table


def test_the_thesis_score_splits_into_disagreement_and_spread():
    predictions = th.randn(20, 5, 3, 6, 2) * 10.0 ** th.randint(-3, 1, (20, 1, 3, 1, 1))
    parts = score_parts(predictions, min_prediction_scale=0.05)
    th.testing.assert_close(parts["score"], exploration_scores(predictions, 0.05))
    th.testing.assert_close(parts["disagreement"] + parts["spread"], parts["score"])
    # Members that agree have no disagreement, whatever the shape of their prediction
    agreed = score_parts(predictions[:, :1].expand(-1, 5, -1, -1, -1), 0.05)
    assert agreed["disagreement"].abs().max() < 1e-6 and (agreed["spread"] > 0).any()


def test_green_kept_per_seed_compares_with_the_same_seeds_reference_or_the_mean():
    def model(seed, green):
        return {"seed": seed, "test_goals": {"[1.0, 0.0]": [green, 0.0]}}

    fixed = [model(0, 20.0), model(1, 10.0)]
    # seed 0 against 20 (18 is 90%), seed 1 against 10, seed 2 against their mean, 15 (13.5 is 90%)
    sampled = [model(0, 18.0), model(1, 8.9), model(2, 13.4), model(0, 17.9), model(2, 13.5)]
    assert green_kept_per_seed(sampled, fixed) == [True, False, False, False, True]


@pytest.mark.slow
def test_goal_following_benchmark_and_table(tmp_path):
    arguments = ("--seeds", "0", "--steps", "600", "--eval-episodes", "1")
    run_script("minigrid_maps.py", "medium", *arguments, "--out", "medium.jsonl", folder=tmp_path)
    run_script("minigrid_maps.py", "medium", "--train-goal", "1", "0", *arguments, "--out", "fixed.jsonl", folder=tmp_path)
    (sampled,) = read_results(tmp_path / "medium.jsonl")
    (fixed,) = read_results(tmp_path / "fixed.jsonl")
    assert len(sampled["test_goals"]) == 5 and "train_goal" not in sampled
    assert fixed["train_goal"] == [1.0, 0.0]
    # The reference may come from another file; a result given twice counts once
    table = run_script("goal_following_table.py", "medium.jsonl", "fixed.jsonl", "medium.jsonl", folder=tmp_path)
    assert "| sampled goals | 0 |" in table and "| fixed goal [1.0, 0.0] | 0 |" in table
    assert "of 1 seeds" in table and "target >= 90%" in table
    fixed_green = fixed["test_goals"]["[1.0, 0.0]"][0]
    assert f"against fixed-goal {fixed_green:.2f}" in table
    # goal_loops.py replays the same greedy test episodes; with epsilon 1 it acts at random
    model = str(Path("benchmark_logs", "medium", "dfp", "seed_0", "model.zip"))
    for epsilon, seed in (("0", "0"), ("1", "3")):
        loop_arguments = ("--goal", "1", "0", "--episodes", "1", "--epsilon", epsilon, "--seed", seed, "--out", "loops.jsonl")
        run_script("goal_loops.py", model, *loop_arguments, folder=tmp_path)
    greedy, random_actions = read_results(tmp_path / "loops.jsonl")
    assert greedy["goals_per_episode"] == sampled["test_goals"]["[1.0, 0.0]"]
    assert (random_actions["epsilon"], random_actions["seed"]) == (1.0, 3)
    # With weight averaging, the same run's trained weights are tested too: training is unchanged by it
    averaging = ("--hyperparams", "{weight_averaging_tau: 0.01}")
    run_script("minigrid_maps.py", "medium", *arguments, *averaging, "--out", "averaged.jsonl", folder=tmp_path)
    (averaged,) = read_results(tmp_path / "averaged.jsonl")
    assert averaged["test_goals_trained_weights"] == sampled["test_goals"]
    table = run_script("goal_following_table.py", "averaged.jsonl", "fixed.jsonl", "--trained-weights", folder=tmp_path)
    green, blue = sampled["test_goals"]["[0.0, 1.0]"]
    assert (
        f"| sampled goals | 0 | {sampled['test_goals']['[1.0, 0.0]'][0]:.2f}" in table and f"{green:.2f} / {blue:.2f}" in table
    )


@pytest.mark.slow
def test_goal_following_diagnosis(tmp_path):
    run_script("goal_following_diagnosis.py", "--steps", "600", "--seeds", "0", "--out", "diagnosis.jsonl", folder=tmp_path)
    full_size, default = read_results(tmp_path / "diagnosis.jsonl")
    assert (full_size["setting"], default["setting"]) == ("counters at full size", "default input scale")
    sweep = default["next to blue, goal [0, 1], blue counts 0..15"]
    assert len(sweep["greedy_action"]) == len(sweep["margin_of_right"]) == 16
    assert len(default["actions [0.0, 1.0]"]) == 60
    assert (
        full_size["manifest"]["hyperparameters"]["measurement_input_scales"]
        != default["manifest"]["hyperparameters"]["measurement_input_scales"]
    )


@pytest.mark.slow
def test_vizdoom_benchmark_random_policy_ppo_and_dfp_on_d2_with_a_health_curve(tmp_path):
    run_script(
        "vizdoom_health.py",
        *("--env", "d2", "--algo", "random", "ppo", "dfp", "--steps", "300", "--eval-episodes", "2"),
        *("--eval-every", "150", "--out", "doom.jsonl"),
        folder=tmp_path,
    )
    random_policy, ppo, dfp = read_results(tmp_path / "doom.jsonl")
    assert random_policy["env"] == ppo["env"] == dfp["env"] == "VizdoomDFP-HealthGatheringSupreme-v1"
    assert (random_policy["algo"], random_policy["steps"], ppo["algo"], ppo["steps"]) == ("random", 0, "ppo", 300)
    for result in (random_policy, ppo, dfp):
        assert len(result["healths"]) == 2
        assert result["mean_health"] == pytest.approx(np.mean(result["healths"]), abs=0.01)
        assert result["mean_episode_length"] > 0 and result["train_seconds"] >= 0
    # Tested while training: DFP at its steps; PPO collects whole rollouts, so past its budget too
    assert "evaluations" not in random_policy
    assert [point["steps"] for point in dfp["evaluations"]] == [150, 300]
    assert all(point["steps"] % 150 == 0 and point["mean_episode_length"] > 0 for point in ppo["evaluations"])


@pytest.mark.slow
def test_throughput_benchmark_reports_every_contender(tmp_path):
    output = run_script("throughput.py", "--steps", "1200", "--repeats", "1", "--out", "speed.jsonl", folder=tmp_path)
    names = (
        "DQN (zoo",
        "DFP (thesis network)",
        "DFP (shipped entry)",
        "DFP, weight averaging",
        "EnsembleDFP (DQN-sized)",
        "DFP collection",
        "DQN collection",
    )
    for name in names:
        assert f"round 1: {name}" in output
    assert "sample(128), MultiHorizonReplayBuffer" in output and "sample(256), ratio" in output
    assert "x DQN's collection" in output
    (result,) = read_results(tmp_path / "speed.jsonl")
    assert result["x_dqn"]["DQN (zoo, [256, 256])"] == 1.0 and len(result["steps_per_second"]["DFP (shipped entry)"]) == 1
    assert result["manifest"]["hyperparameters"]["matched"]["train_freq"] == 16 and result["manifest"]["steps"] == 1200


def test_update_efficiency_benchmark_reports_the_achieved_fraction(tmp_path):
    output = run_script("update_efficiency.py", "--steps", "5", folder=tmp_path)
    rows = [line for line in output.splitlines() if line.startswith(("DFP", "EnsembleDFP"))]
    assert len(rows) == 3
    for row in rows:
        achieved = float(row.split()[-2].rstrip("%"))
        assert 1 <= achieved <= 100


def test_vec_env_scaling_keeps_the_replay_ratio(tmp_path):
    output = run_script(
        "vec_env_scaling.py",
        "--algo",
        "dfp",
        "dqn",
        "--steps",
        "1400",
        "--repeats",
        "1",
        "--n-envs",
        "1",
        "2",
        "--vec-env",
        "DummyVecEnv",
        folder=tmp_path,
    )
    table = [line.split() for line in output.splitlines() if line.startswith(("dfp ", "dqn "))]
    # algo, loop (one or two words), vec env, envs, gradient steps, ...
    gradient_steps = {}
    for row in table:
        vec_env_column = row.index("DummyVecEnv")
        gradient_steps[(row[0], row[1], int(row[vec_env_column + 1]))] = int(row[vec_env_column + 2])
    # As many gradient steps with 2 envs as with 1 (the same env steps in all), as many for DQN
    # (DFP's settings), none when only collecting
    for algo in ("dfp", "dqn"):
        assert gradient_steps[(algo, "training", 1)] == gradient_steps[(algo, "training", 2)] == (1400 - 1000) // 4
        assert gradient_steps[(algo, "collection", 1)] == gradient_steps[(algo, "collection", 2)] == 0


def test_the_training_clock_leaves_the_evaluations_out():
    model = DQN("MlpPolicy", "CartPole-v1", learning_starts=100, seed=0)
    clock = TimedEvalCallback(gym.make("CartPole-v1"), n_eval_episodes=2, eval_freq=200, verbose=0)
    start = time.perf_counter()
    model.learn(600, callback=clock)
    elapsed = time.perf_counter() - start
    assert len(clock.training_seconds) == 3 and np.all(np.diff(clock.training_seconds) > 0)
    assert clock.evaluation_seconds > 0
    # Training and evaluation add up to the run: the training clock counted no evaluation
    assert clock.training_seconds[-1] + clock.evaluation_seconds <= elapsed


def test_prediction_errors_against_what_the_episode_did():
    model = SimpleNamespace(future_steps=[1, 2], policy=SimpleNamespace(temporal_coefficients=[1.0, 0.5]))
    # 4 steps, 2 actions, measurements [green, blue]: green reached at step 1 (-> m[2]), nothing else
    measurements = np.array([[0, 0], [0, 0], [1, 0], [1, 0], [1, 0]], dtype=float)
    predictions = np.zeros((4, 2, 2, 2))
    predictions[:, 0] = 1.0  # action 0 predicts one more of each at every offset
    predictions[:, 1, :, 0] = 0.5
    actions = np.array([0, 1, 1, 0])
    # (cell x, cell y, direction) at each step: steps 0 and 2 share one, with the goal in between
    places = np.array([[1, 1, 0], [1, 1, 1], [1, 1, 0], [1, 1, 0]])
    statistics = episode_statistics(
        dict(predictions=predictions, actions=actions, measurements=measurements, places=places), model, np.array([1.0, 0.0])
    )
    # Step 0, action 0: actual changes [0, 0] at offset 1 and [1, 0] at offset 2
    np.testing.assert_allclose(statistics["errors"][0], [[1, 1], [0, 1]])
    # Step 1, action 1: actual [1, 0] and [1, 0]: green error -0.5 at both offsets
    np.testing.assert_allclose(statistics["errors"][1, :, 0], [-0.5, -0.5])
    # Offsets past the episode's end are unknown
    assert np.isnan(statistics["errors"][3, 1]).all() and not np.isnan(statistics["errors"][2]).any()
    # Objective errors (goal [1, 0], temporal [1, 0.5]) where both offsets are known
    np.testing.assert_allclose(statistics["objective_errors"][:3], [1.0, -0.75, 0.75])
    assert np.isnan(statistics["objective_errors"][3])
    # Gaps: objective of the chosen action minus the other's (action 0: 1.5, action 1: 0.75)
    np.testing.assert_allclose(statistics["gaps"], [0.75, -0.75, -0.75, 0.75])
    # Step 3 is back where step 2 was, with no goal in between; step 2 follows the goal, so it counts anew
    assert statistics["no_progress"].tolist() == [False, False, False, True]


def test_ensemble_mountain_car_entry_is_dfps_with_half_of_the_episodes_goal_directed():
    # The zoo reads one file per algorithm, so the entry is a copy: a change to DFP's must be made to both
    ensemble_entry = load_entry("ensemble_dfp", "MountainCar-v0")
    assert ensemble_entry.pop("goal_directed_probability") == 0.5
    assert ensemble_entry == load_entry("dfp", "MountainCar-v0")


@pytest.mark.parametrize(
    ("algo", "env_id"), [(algo, env_id) for algo in ("dfp", "ensemble_dfp") for env_id in read_entries(algo)]
)
def test_every_shipped_entry_builds_and_trains(algo, env_id, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # (ViZDoom writes its settings into the working folder)
    # The entry as the zoo reads it, with an early start and a small batch, so that it trains at once
    entry = {**load_entry(algo, env_id), "learning_starts": 32, "batch_size": 16}
    model = make_model(algo, entry, make_env(entry, env_id, seed=0), seed=0)
    # The steps before learning starts, then the entry's training fits a batch of them better
    model.learn(32)
    batch = model.replay_buffer.sample(64)

    def loss() -> float:
        with th.no_grad():
            return model._prediction_loss(batch, with_statistics=False)[0].item()

    before = loss()
    model.learn(32, reset_num_timesteps=False)
    # (measured: 8% lower at least, the ViZDoom entries', which learn at the thesis' 1e-4 from 8 gradient steps)
    assert loss() < 0.97 * before


def test_own_env_example_trains_saves_and_tests_other_goals(tmp_path):
    arguments = ("--setup", "dfp-example", "--seeds", "0", "--budget", "1200", "--eval-episodes", "1")
    run_script(*("own_env.py", *arguments, "--save-folder", "models", "--out", "run.jsonl"), folder=tmp_path)
    (trained,) = read_results(tmp_path / "run.jsonl")
    assert trained["env_steps"] == 1200 and set(trained["evaluations"]) == {"top", "low", "still", "return only"}
    assert trained["manifest"]["action_repeat"] == 1 and trained["manifest"]["hyperparameters"]["learning_starts"] == 1000
    assert trained["manifest"]["hyperparameters"]["weight_averaging_tau"] == 0.001
    spread = trained["objective_spread"]["final"]
    assert spread["relative"] == pytest.approx(spread["spread"] / spread["mean_abs_objective"], abs=1e-3)
    # The saved model, tested again with the same goal and another, plays the same episode for the same goal
    model = tmp_path / "models" / "dfp-example_repeat_1_seed_0.zip"
    goals = ("--goals", "top=0,1,1", "more_return=0,1,2", "--eval-episodes", "1", "--out", "saved.jsonl")
    run_script("own_env.py", "--test-saved", str(model), *goals, folder=tmp_path)
    (saved,) = read_results(tmp_path / "saved.jsonl")
    assert saved["seed"] == 0 and saved["evaluations"]["top"]["returns"] == trained["evaluations"]["top"]["returns"]
    assert saved["evaluations"]["more_return"]["goal"] == [0.0, 1.0, 2.0]
