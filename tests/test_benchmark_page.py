"""docs/benchmark.md: generated from the runs, one evaluation for all, and quoted unchanged by the pages."""

import json
import math
import os
import re
import subprocess
import sys
from pathlib import Path
from typing import ClassVar

import gymnasium as gym
import numpy as np
import other_entries
import pytest
import zoo_benchmark
from stable_baselines3 import DQN
from stable_baselines3.common.env_util import make_vec_env

REPOSITORY = Path(__file__).parent.parent
PAGE = REPOSITORY / "docs" / "benchmark.md"
QUOTING = [REPOSITORY / "README.md", REPOSITORY / "docs" / "dfp.md", REPOSITORY / "docs" / "ensemble_dfp.md"]
BLOCK = re.compile(r"<!-- (benchmark|benchmark-earlier|benchmark-entries): ([^>]*?) -->\n(.*?)<!-- /benchmark -->", re.S)
# The other entries' tables each page quotes
ENTRIES_QUOTED = {
    "README.md": {"summary", "speed"},
    "dfp.md": {"small", "medium", "large", "health", "defend-the-center", "speed"},
    "ensemble_dfp.md": {"large", "medium", "speed"},
}


def misquoted(page_text: str, benchmark_text: str) -> list[str]:
    """The table lines of a page's benchmark blocks that are not lines of the benchmark page, and empty blocks."""
    lines = set(benchmark_text.splitlines())
    wrong = []
    for _, _, block in BLOCK.findall(page_text):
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


@pytest.mark.parametrize("page", QUOTING[:2], ids=lambda path: path.name)
def test_a_quoted_results_table_says_which_runs_are_not_in_yet(page):
    blocks = [block for kind, _, block in BLOCK.findall(page.read_text()) if kind == "benchmark"]
    assert blocks, f"{page.name} quotes no results table"
    for block in blocks:
        lines = block.splitlines()
        after_rows = lines[lines.index("") :]
        assert after_rows[:2] == ["", zoo_benchmark.not_yet_run(zoo_benchmark.RUNS)]
        # then the verdict, which the page writes by its rule
        assert after_rows[3] == zoo_benchmark.VERDICT_RULE and after_rows[-1].startswith(
            "The target, DFP's mean return at least DQN's at DQN's own budget (the last column: the means alone), is met on "
        )


def edited(row):
    """The row with its first digit changed."""
    return re.sub(r"\d", lambda digit: str((int(digit.group()) + 1) % 10), row, count=1)


def test_an_edited_number_in_a_quoted_row_is_caught():
    readme = QUOTING[0].read_text()
    first_row = BLOCK.search(readme).group(3).splitlines()[2]
    assert misquoted(readme.replace(first_row, edited(first_row)), PAGE.read_text()) == [edited(first_row)]


def entries_blocks(page_text):
    """The page's blocks of the other entries' tables: (table name, the first cells it names, its lines)."""
    blocks = []
    for kind, arguments, block in BLOCK.findall(page_text):
        if kind == "benchmark-entries":
            name, *firsts = [part.strip() for part in arguments.split(";")]
            blocks.append((name, firsts, block.splitlines()))
    return blocks


@pytest.mark.parametrize("page", QUOTING, ids=lambda path: path.name)
def test_the_pages_quote_the_other_entries_tables_as_their_blocks_name_them(page):
    blocks = entries_blocks(page.read_text())
    assert {name for name, _, _ in blocks} == ENTRIES_QUOTED[page.name]
    tables = {**other_entries.tables(), "speed": zoo_benchmark.speed_table()}
    for name, firsts, lines in blocks:
        chosen = [row for row in tables[name].rows if not firsts or zoo_benchmark.cells(row)[0] in firsts]
        assert lines == [*tables[name].header.splitlines(), *chosen]
        # Every row the block names is there (a misspelt name would quote one row less)
        assert not firsts or sorted(zoo_benchmark.cells(row)[0] for row in chosen) == sorted(firsts)


@pytest.mark.parametrize("page", QUOTING, ids=lambda path: path.name)
def test_an_edited_number_in_an_other_entries_block_is_caught(page):
    text = page.read_text()
    _, _, lines = entries_blocks(text)[0]
    first_row = lines[2]
    assert misquoted(text.replace(first_row, edited(first_row)), PAGE.read_text()) == [edited(first_row)]


def test_the_other_entries_section_is_what_their_result_files_give():
    # (apart from the runs in docs/results/benchmark/, which the page's other sections read)
    assert "\n".join(other_entries.section(other_entries.tables())) in PAGE.read_text()


def test_the_other_entries_figures_are_the_files_means_with_the_sample_sd():
    tables = other_entries.tables()
    d1 = [json.loads(line) for line in (other_entries.RESULTS / "vizdoom_health_60k.jsonl").read_text().splitlines()]
    healths = [line["mean_health"] for line in d1 if line["algo"] == "dfp"]
    (dfp_d1,) = [row for row in tables["health"].rows if row.startswith("| D1, 60k steps | DFP |")]
    assert zoo_benchmark.cells(dfp_d1)[4].startswith(f"{np.mean(healths):.1f} ± {np.std(healths, ddof=1):.1f} ")
    medium = (other_entries.RESULTS / "goal_following_weight_averaging.jsonl").read_text().splitlines()
    green = [json.loads(line)["test_goals"]["[1.0, 0.0]"][0] for line in medium]
    dfp_medium = zoo_benchmark.cells(tables["medium"].rows[0])
    assert dfp_medium[0] == "DFP, seeds 0-14" and dfp_medium[2] == f"{np.mean(green):.2f} ± {np.std(green, ddof=1):.2f}"


def test_seeds_are_listed_as_ranges_and_roles():
    assert other_entries.seed_list([14, 0, 1, 2, 3, 4, 7, 8, 10, 11, 12, 13]) == "0-4, 7, 8, 10-14"
    assert other_entries.role([0, 1, 2, 3, 4], tuning={0, 1, 2}) == "tuning 0-2; fresh 3, 4"
    assert other_entries.role([5, 6], tuning={0}) == "fresh"


@pytest.mark.parametrize(
    ("page", "paragraph"),
    [(QUOTING[0], "What to expect: ")],
    ids=["README expectation"],
)
def test_the_pages_prose_quotes_the_benchmark(page, paragraph):
    text = re.search(re.escape(paragraph) + r"(.*?)\n\n", page.read_text(), re.S).group(1)
    numbers = re.findall(r"-?\d+\.\d+|\d+ of \d+", text)
    assert numbers, "the paragraph quotes no number"
    benchmark = PAGE.read_text()
    assert [number for number in numbers if number not in benchmark] == []


def test_the_page_is_what_the_runs_give(tmp_path):
    page = tmp_path / "benchmark.md"
    zoo_benchmark.write_page(zoo_benchmark.RUNS, page, tmp_path / "images")
    # (the pictures' links are relative to the page)
    assert page.read_text() == PAGE.read_text()
    assert sorted(path.name for path in (tmp_path / "images").iterdir()) == sorted(
        re.findall(r"\(images/(benchmark_[a-z0-9]+\.png)\)", PAGE.read_text())
    )


def test_a_row_with_fresh_seeds_of_its_own_plans_them_and_the_rest_the_benchmarks():
    planned = zoo_benchmark.planned_runs(["CartPole-v1"], ["dfp", "dqn"], None)
    seeds = {algo: [seed for _, run_algo, _, seed in planned if run_algo == algo] for algo in ("dfp", "dqn")}
    assert seeds == {"dfp": list(zoo_benchmark.ROW_SEEDS[("CartPole-v1", "dfp")][0]), "dqn": list(zoo_benchmark.SEEDS)}
    assert not set(seeds["dfp"]) & set(seeds["dqn"])
    # Seeds asked for are every row's
    assert {seed for *_, seed in zoo_benchmark.planned_runs(["CartPole-v1"], ["dfp", "dqn"], [7])} == {7}


def test_dfps_budget_in_env_steps_is_no_larger_than_dqns_on_every_env():
    for env_id in zoo_benchmark.ENVS:
        assert zoo_benchmark.own_budget("dfp", env_id) <= zoo_benchmark.own_budget("dqn", env_id), env_id
    # (LunarLander's entry counts actions of 4 env steps: 25k of them are DQN's 100k env steps)
    assert zoo_benchmark.action_repeat(zoo_benchmark.load_entry("dfp", "LunarLander-v3")) == 4


def test_the_page_names_the_planned_runs_the_folder_lacks(tmp_path):
    text = zoo_benchmark.not_yet_run(tmp_path)
    assert "DFP on CartPole-v1 at 50k (seeds 205-209)" in text and "QR-DQN on MountainCar-v0 at 80k (seeds 200-204)" in text
    for run in zoo_benchmark.planned_runs(list(zoo_benchmark.ENVS), list(zoo_benchmark.NAMES), None):
        path = zoo_benchmark.run_path(tmp_path, *run)
        path.mkdir(parents=True)
        (path / "result.json").write_text("{}")
    assert zoo_benchmark.not_yet_run(tmp_path) == "Every planned run is in."


def test_a_table_of_ones_own_runs_goes_in_their_folder_and_leaves_the_shipped_page(tmp_path, monkeypatch):
    shipped = zoo_benchmark.run_path(zoo_benchmark.RUNS, "CartPole-v1", "dqn", 50_000, 200) / "result.json"
    mine = zoo_benchmark.run_path(tmp_path, "CartPole-v1", "dqn", 50_000, 200)
    mine.mkdir(parents=True)
    (mine / "result.json").write_text(shipped.read_text())
    before = PAGE.read_text()
    monkeypatch.setattr(sys, "argv", ["zoo_benchmark.py", "table", "--folder", str(tmp_path)])
    zoo_benchmark.main()
    assert PAGE.read_text() == before
    text = (tmp_path / "benchmark.md").read_text()
    (picture,) = re.findall(r"!\[CartPole-v1\]\(([^)]+)\)", text)
    assert (tmp_path / picture).exists() and "| DQN | CartPole-v1 | 50k (own) | 104.9 |" in text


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
    # Two of three never: the median is never, and the cell says how many got there
    runs[1]["curve"]["means"] = [100.0] * 3
    assert zoo_benchmark.cells(zoo_benchmark.summary_row("CartPole-v1", "dqn", 50_000, runs))[8] == "never (1 of 3 got there)"
    runs[0]["curve"]["means"] = [100.0] * 3
    assert zoo_benchmark.cells(zoo_benchmark.summary_row("CartPole-v1", "dqn", 50_000, runs))[8] == "never"
    # The target's column: DQN at its own budget is the reference; a DFP row says whether it meets it
    assert cells[12] == "-"
    for run in runs:
        run["algo"] = "dfp"
    assert zoo_benchmark.cells(zoo_benchmark.summary_row("CartPole-v1", "dfp", 50_000, runs, 380.0))[12] == "short, -13.3"
    assert zoo_benchmark.cells(zoo_benchmark.summary_row("CartPole-v1", "dfp", 50_000, runs, 200.0))[12] == "met, +166.7"


def test_the_verdict_weighs_every_gap_by_the_larger_seed_spread_and_says_which_rows_lack_seeds():
    def row(algo, seed_means, budget=50_000):
        return [fake_run("CartPole-v1", algo, i, [mean, mean], [mean], budget) for i, mean in enumerate(seed_means)]

    # DFP 400 (seeds' sd 10); DQN 380 (sd 20): a gap of 20 within 20 is level
    grouped = {
        ("CartPole-v1", "dfp", 50_000): row("dfp", [390.0, 400.0, 410.0]),
        ("CartPole-v1", "dqn", 50_000): row("dqn", [360.0, 380.0, 400.0]),
    }
    lines, target = zoo_benchmark.verdict(grouped)
    assert lines["CartPole-v1"] == (
        "- **CartPole-v1**: DFP 400.0 (0 of 3 solved) against DQN 380.0 (0 of 3 solved, 3 of its 5 seeds in): "
        "level (+20.0, within 20.0)."
    )
    assert target.endswith(
        "(the last column: the means alone), is met on 1 of 1 envs; "
        "by the rule above, DFP against DQN is level on CartPole-v1."
    )
    # The target counts the means alone, the rule's words the gaps weighed: a second env short by both
    acrobot = {
        ("Acrobot-v1", algo, 100_000): [
            fake_run("Acrobot-v1", algo, i, [mean, mean], [mean], 100_000) for i, mean in enumerate(seed_means)
        ]
        for algo, seed_means in (("dfp", [-95.0, -90.0, -85.0]), ("dqn", [-71.0, -70.0, -69.0]))
    }
    assert zoo_benchmark.verdict(grouped | acrobot)[1].endswith(
        "is met on 1 of 2 envs, short on Acrobot-v1; "
        "by the rule above, DFP against DQN is level on CartPole-v1, short on Acrobot-v1."
    )
    # QR-DQN 479 with sd 1: beyond DFP's own sd of 10, so short, and the larger spread is DFP's
    grouped[("CartPole-v1", "qrdqn", 50_000)] = row("qrdqn", [478.0, 479.0, 480.0, 478.0, 480.0])
    assert zoo_benchmark.verdict(grouped)[0]["CartPole-v1"].endswith(
        "; QR-DQN 479.0 (5 of 5 solved): short (-79.0, beyond 10.0)."
    )
    # A baseline at DFP's budget only is not the verdict's: it weighs the baselines at their own
    del grouped[("CartPole-v1", "dqn", 50_000)]
    grouped[("CartPole-v1", "dqn", 25_000)] = row("dqn", [100.0, 101.0], budget=25_000)
    lines, target = zoo_benchmark.verdict(grouped)
    assert "against QR-DQN" in lines["CartPole-v1"] and " DQN " not in lines["CartPole-v1"]
    assert target.endswith("DQN's own budget, has no DQN row to count by yet.")
    # One seed a row: no spread to call it level by
    grouped = {("CartPole-v1", "dfp", 50_000): row("dfp", [400.0]), ("CartPole-v1", "dqn", 50_000): row("dqn", [300.0])}
    lines, target = zoo_benchmark.verdict(grouped)
    assert lines["CartPole-v1"].endswith("above (+100.0; one seed, no spread to weigh it by).") and target.endswith(
        "1 of 1 envs; by the rule above, DFP against DQN is above on CartPole-v1."
    )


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
    # Seed 7 is no fresh seed of the benchmark's: the file says so
    assert result["role"] == "not one of the row's fresh seeds"


def test_the_speed_figures_are_the_named_runs_medians_over_its_rounds_with_their_range():
    (run,) = [json.loads(line) for line in zoo_benchmark.SPEED_RUN.read_text().splitlines()]
    rounds = run["steps_per_second"]
    dqn = np.median(rounds["DQN (zoo, [256, 256])"])
    table = zoo_benchmark.speed_table()
    assert len(table.rows) == len(zoo_benchmark.SPEED_CONTENDERS)
    for row in table.rows:
        name, speed, versus_dqn, _ = zoo_benchmark.cells(row)
        assert speed == f"{np.median(rounds[name]):.0f} ({min(rounds[name]):.0f}-{max(rounds[name]):.0f})"
        assert versus_dqn == f"{np.median(rounds[name]) / dqn:.2f}x"
    assert f"--repeats {len(rounds['DQN (zoo, [256, 256])'])}" in table.description


def test_the_cartpole_diagnostic_replays_the_benchmarks_final_episodes(tmp_path):
    zoo_benchmark.train("CartPole-v1", "dfp", 50_000, 7, tmp_path, 300)
    run_folder = zoo_benchmark.run_path(tmp_path, "CartPole-v1", "dfp", 50_000, 7)
    script = REPOSITORY / "docs" / "reports" / "diagnostics" / "cartpole_episode_ends.py"
    environment = {**os.environ, "PYTHONPATH": str(REPOSITORY / "benchmarks")}
    command = [sys.executable, str(script), str(run_folder), "--episodes", "3", "--out", "ends.jsonl"]
    subprocess.run(command, cwd=tmp_path, env=environment, check=True, capture_output=True, timeout=300)
    (line,) = [json.loads(text) for text in (tmp_path / "ends.jsonl").read_text().splitlines()]
    final = json.loads((run_folder / "result.json").read_text())["final"]
    # The same starts as the final evaluation, so the same episodes
    assert [end["length"] for end in line["episodes"]] == final["lengths"][:3]
    ended_at_the_edge = sum(abs(end["cart_position"]) > 2.0 for end in line["episodes"] if end["length"] < 500)
    assert line["short_with_the_cart_beyond_2"] == ended_at_the_edge and line["manifest"]["seeds"] == [7]
