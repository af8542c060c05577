"""The benchmark scripts keep running (tiny budgets: what they measure is not checked here)."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

BENCHMARKS = Path(__file__).parent.parent / "benchmarks"


def run_script(name: str, *arguments: str, folder: Path) -> str:
    command = [sys.executable, str(BENCHMARKS / name), *arguments]
    return subprocess.run(command, cwd=folder, capture_output=True, text=True, check=True, timeout=600).stdout


def read_results(path: Path) -> list[dict]:
    return [json.loads(line) for line in path.read_text().splitlines()]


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
    assert set(large["test_goals"]) == {"[0.0, 1.0]", "[1.0, 1.0]"}
    assert len(large["training_goals"]) == 2 and large["steps"] == 600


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
    for name in ("DQN (zoo", "DFP (thesis network)", "DFP (shipped entry)", "EnsembleDFP (DQN-sized)", "DFP collection"):
        assert f"round 1: {name}" in output
    assert "sample(128), MultiHorizonReplayBuffer" in output
