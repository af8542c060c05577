"""The benchmark scripts keep running (tiny budgets: what they measure is not checked here)."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

BENCHMARKS = Path(__file__).parent.parent / "benchmarks"
sys.path.insert(0, str(BENCHMARKS))
from minigrid_maps import first_optimum_and_kept  # noqa: E402
from sample_efficiency import stayed_solved  # noqa: E402


def run_script(name: str, *arguments: str, folder: Path) -> str:
    command = [sys.executable, str(BENCHMARKS / name), *arguments]
    return subprocess.run(command, cwd=folder, capture_output=True, text=True, check=True, timeout=600).stdout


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


@pytest.mark.parametrize(
    ("green_goals", "expected"),
    [([2, 20, 20, 19], (1, True)), ([2, 20, 18, 20], (1, False)), ([14, 14, 19], (None, False)), ([20], (0, True))],
)
def test_small_map_optimum_and_whether_it_is_kept(green_goals, expected):
    assert first_optimum_and_kept(np.array(green_goals, dtype=float)) == expected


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
    # The whole budget is trained (no stop at a first solve), and the final policy is reported
    assert all(result["final_at"] == 1500 and result["stayed_solved"] is None for result in results)
    evaluations = np.load(tmp_path / "benchmark_logs" / "dfp" / "seed_0" / "evaluations.npz")
    assert evaluations["timesteps"].tolist() == [500, 1000, 1500]

    table = run_script("plot_learning_curves.py", "--out", "curves.png", folder=tmp_path)
    assert "| DFP | 0/1 | not solved | - (-200.0) |" in table
    assert (tmp_path / "curves.png").stat().st_size > 10_000


@pytest.mark.slow
def test_minigrid_benchmark_reports_goals_per_colour(tmp_path):
    arguments = ("--seeds", "0", "--steps", "600", "--eval-episodes", "1", "--out", "maps.jsonl", "--eval-every", "300")
    run_script("minigrid_maps.py", "small", *arguments, folder=tmp_path)
    run_script("minigrid_maps.py", "large", "--algo", "ensemble_dfp", *arguments, folder=tmp_path)
    small, large = read_results(tmp_path / "maps.jsonl")
    assert small["eval_steps"] == [300, 600] and len(small["eval_green_goals"]) == 2
    assert small["final_green_goals"] == small["eval_green_goals"][-1]
    assert set(large["test_goals"]) == {"[0.0, 1.0]", "[1.0, 1.0]"}
    assert len(large["training_goals"]) == 2 and large["steps"] == 600
    assert (tmp_path / "benchmark_logs" / "large" / "ensemble_dfp" / "seed_0" / "model.zip").exists()


@pytest.mark.slow
def test_goal_following_benchmark_and_table(tmp_path):
    arguments = ("--seeds", "0", "--steps", "600", "--eval-episodes", "1", "--out", "medium.jsonl")
    run_script("minigrid_maps.py", "medium", *arguments, folder=tmp_path)
    run_script("minigrid_maps.py", "medium", "--train-goal", "1", "0", *arguments, folder=tmp_path)
    sampled, fixed = read_results(tmp_path / "medium.jsonl")
    assert len(sampled["test_goals"]) == 5 and "train_goal" not in sampled
    assert fixed["train_goal"] == [1.0, 0.0]
    table = run_script("goal_following_table.py", "medium.jsonl", folder=tmp_path)
    assert "| sampled goals | 0 |" in table and "| fixed goal [1.0, 0.0] | 0 |" in table
    assert "of 1 seeds" in table and "target >= 90%" in table


@pytest.mark.slow
def test_goal_following_diagnosis(tmp_path):
    run_script("goal_following_diagnosis.py", "--steps", "600", "--seeds", "0", "--out", "diagnosis.jsonl", folder=tmp_path)
    full_size, default = read_results(tmp_path / "diagnosis.jsonl")
    assert (full_size["setting"], default["setting"]) == ("counters at full size", "default input scale")
    sweep = default["next to blue, goal [0, 1], blue counts 0..15"]
    assert len(sweep["greedy_action"]) == len(sweep["margin_of_right"]) == 16
    assert len(default["actions [0.0, 1.0]"]) == 60


@pytest.mark.slow
def test_vizdoom_benchmark_random_policy(tmp_path):
    run_script("vizdoom_health.py", "--algo", "random", "--eval-episodes", "2", "--out", "doom.jsonl", folder=tmp_path)
    (result,) = read_results(tmp_path / "doom.jsonl")
    assert result["algo"] == "random" and len(result["healths"]) == 2
    assert result["mean_health"] == pytest.approx(np.mean(result["healths"]), abs=0.01)
    assert result["mean_episode_length"] > 0


@pytest.mark.slow
def test_throughput_benchmark_reports_every_contender(tmp_path):
    output = run_script("throughput.py", "--steps", "1200", "--repeats", "1", folder=tmp_path)
    names = (
        "DQN (zoo",
        "DFP (thesis network)",
        "DFP (shipped entry)",
        "EnsembleDFP (DQN-sized)",
        "DFP collection",
        "DQN collection",
    )
    for name in names:
        assert f"round 1: {name}" in output
    assert "sample(128), MultiHorizonReplayBuffer" in output and "sample(256), ratio" in output
    assert "x DQN's collection" in output


def test_update_efficiency_benchmark_reports_the_achieved_fraction(tmp_path):
    output = run_script("update_efficiency.py", "--steps", "5", folder=tmp_path)
    rows = [line for line in output.splitlines() if line.startswith(("DFP", "EnsembleDFP"))]
    assert len(rows) == 3
    for row in rows:
        achieved = float(row.split()[-2].rstrip("%"))
        assert 1 <= achieved <= 100
