"""docs/benchmark.md: generated from the runs, one evaluation for all, and quoted unchanged by the pages."""

import math
import re
from pathlib import Path
from typing import ClassVar

import gymnasium as gym
import numpy as np
import pytest
import zoo_benchmark
from stable_baselines3 import DQN
from stable_baselines3.common.env_util import make_vec_env

REPOSITORY = Path(__file__).parent.parent
PAGE = REPOSITORY / "docs" / "benchmark.md"
QUOTING = [REPOSITORY / "README.md", REPOSITORY / "docs" / "dfp.md", REPOSITORY / "docs" / "ensemble_dfp.md"]
BLOCK = re.compile(r"<!-- (benchmark|benchmark-earlier): [^>]*? -->\n(.*?)<!-- /benchmark -->", re.S)


def misquoted(page_text: str, benchmark_text: str) -> list[str]:
    """The table lines of a page's benchmark blocks that are not lines of the benchmark page, and empty blocks."""
    lines = set(benchmark_text.splitlines())
    wrong = []
    for _, block in BLOCK.findall(page_text):
        rows = block.splitlines()
        wrong += [row for row in rows if row not in lines]
        if len(rows) < 3:
            wrong.append(f"an empty block: {block!r}")
    return wrong


@pytest.mark.parametrize("page", QUOTING, ids=lambda path: path.name)
def test_the_pages_quote_the_benchmark_unchanged(page):
    text = page.read_text()
    assert BLOCK.search(text), f"{page.name} quotes no benchmark table"
    assert misquoted(text, PAGE.read_text()) == []


def test_an_edited_number_in_a_quoted_row_is_caught():
    readme = QUOTING[0].read_text()
    first_row = BLOCK.search(readme).group(2).splitlines()[2]
    edited = re.sub(r"\d", lambda digit: str((int(digit.group()) + 1) % 10), first_row, count=1)
    assert misquoted(readme.replace(first_row, edited), PAGE.read_text()) == [edited]


def test_the_readmes_expectation_quotes_the_benchmark():
    readme = QUOTING[0].read_text()
    expectation = re.search(r"What to expect: (.*?)\n\n", readme, re.S).group(1)
    numbers = re.findall(r"-?\d+\.\d+|\d+ of \d+", expectation)
    assert numbers, "the expectation quotes no number"
    benchmark = PAGE.read_text()
    assert [number for number in numbers if number not in benchmark] == []


def test_the_page_is_what_the_runs_give(tmp_path):
    page = tmp_path / "benchmark.md"
    zoo_benchmark.write_page(zoo_benchmark.RUNS, page, tmp_path / "images")
    # The pictures' links are relative to the docs folder in the shipped page
    generated = page.read_text().replace(f"{tmp_path / 'images'}/", "images/")
    assert generated == PAGE.read_text()
    assert sorted(path.name for path in (tmp_path / "images").iterdir()) == sorted(
        re.findall(r"\(images/(benchmark_[a-z0-9]+\.png)\)", PAGE.read_text())
    )


def fake_run(env_id, algo, seed, final_returns, curve_means, budget=50_000):
    steps = list(np.linspace(budget / len(curve_means), budget, len(curve_means)).astype(int))
    return {
        "env": env_id,
        "algo": algo,
        "budget": budget,
        "seed": seed,
        "role": "fresh",
        "env_steps": budget,
        "training_seconds": 100.0,
        "final": {"returns": final_returns, "mean": float(np.mean(final_returns)), "sd": float(np.std(final_returns, ddof=1))},
        "curve": {"env_steps": steps, "training_seconds": [10.0 * (i + 1) for i in range(len(steps))], "means": curve_means},
        "manifest": {"commit": "0" * 40},
    }


def test_a_summary_row_counts_seeds_solved_uses_the_sample_sd_and_counts_never_in_the_median():
    # CartPole's threshold is 475: seeds 0 and 1 end above it, seed 2 never gets there
    runs = [
        fake_run("CartPole-v1", "dqn", 0, [500.0, 480.0], [100.0, 480.0, 500.0]),
        fake_run("CartPole-v1", "dqn", 1, [500.0, 500.0], [490.0, 500.0, 500.0]),
        fake_run("CartPole-v1", "dqn", 2, [100.0, 120.0], [100.0, 100.0, 100.0]),
    ]
    cells = zoo_benchmark.cells(zoo_benchmark.summary_row("CartPole-v1", "dqn", 50_000, runs))
    returns = [500.0, 480.0, 500.0, 500.0, 100.0, 120.0]
    assert cells[3] == f"{np.mean(returns):.1f}" and cells[4] == f"{np.std(returns, ddof=1):.1f}"
    assert cells[5] == f"{np.std([490.0, 500.0, 110.0], ddof=1):.1f}" and cells[6] == "6" and cells[7] == "2 of 3"
    # First at the threshold: 33.3k (seed 0), 16.7k (seed 1), never: the median is seed 0's
    assert cells[8] == "33.3k" and cells[9] == "20"
    assert zoo_benchmark.first_at_threshold(runs[2]) == (math.inf, math.inf)
    # Two of three never: the median is never
    runs[1]["curve"]["means"] = [100.0] * 3
    assert zoo_benchmark.cells(zoo_benchmark.summary_row("CartPole-v1", "dqn", 50_000, runs))[8] == "never"
    # The target's column: DQN at its own budget is the reference; a DFP row says whether it meets it
    assert cells[12] == "-"
    for run in runs:
        run["algo"] = "dfp"
    assert zoo_benchmark.cells(zoo_benchmark.summary_row("CartPole-v1", "dfp", 50_000, runs, 380.0))[12] == "short, -13.3"
    assert zoo_benchmark.cells(zoo_benchmark.summary_row("CartPole-v1", "dfp", 50_000, runs, 200.0))[12] == "met, +166.7"


class ResetRecorder(gym.Wrapper):
    """Keeps every reset's observation."""

    starts: ClassVar[list] = []

    def reset(self, **kwargs):
        observation, info = self.env.reset(**kwargs)
        ResetRecorder.starts.append(observation)
        return observation, info


def test_the_final_evaluation_starts_episode_i_from_the_same_seed_for_every_model():
    ResetRecorder.starts = []
    env = make_vec_env("CartPole-v1", wrapper_class=ResetRecorder)
    evaluation = zoo_benchmark.final_evaluation(DQN("MlpPolicy", env, seed=0), env, episodes=3)
    assert evaluation["episodes"] == 3 and len(evaluation["returns"]) == 3
    expected = [gym.make("CartPole-v1").reset(seed=zoo_benchmark.EVALUATION_SEED + i)[0] for i in range(3)]
    # (each episode's own reset; the auto-reset after an episode's end is not one of them)
    firsts = ResetRecorder.starts[::2][:3]
    np.testing.assert_array_equal(np.array(firsts), np.array(expected))
    assert evaluation["sd"] == round(float(np.std(evaluation["returns"], ddof=1)), 2)


@pytest.mark.slow
def test_train_writes_a_run_with_its_manifest_and_skips_it_the_second_time(tmp_path):
    arguments = ["CartPole-v1", "dqn", 50_000, 7, tmp_path, 512]  # (two of the zoo entry's rollouts of 256)
    result = zoo_benchmark.train(*arguments)
    path = zoo_benchmark.run_path(tmp_path, "CartPole-v1", "dqn", 50_000, 7) / "result.json"
    assert path.exists() and result["model_timesteps"] == 512 and result["final"]["episodes"] == zoo_benchmark.FINAL_EPISODES
    assert len(result["curve"]["means"]) == zoo_benchmark.CURVE_POINTS and result["manifest"]["seeds"] == [7]
    assert result["manifest"]["zoo_entry"]["learning_rate"] == pytest.approx(2.3e-3)  # the zoo's own DQN entry
    assert zoo_benchmark.missing_runs(tmp_path, ["CartPole-v1"], ["dqn", "dfp"], [7]) == [("CartPole-v1", "dfp", 50_000, 7)]
