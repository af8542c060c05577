"""The RL Zoo's own commands, run as a user runs them, from another folder."""

import json
import os
import re
import sys
from pathlib import Path

import optuna
import pytest
from conftest import FAST_ZOO, run, zoo
from stable_baselines3.common.logger import configure
from stable_baselines3.common.monitor import load_results

from sb3_dfp import DFP, EnsembleDFP
from sb3_dfp.zoo import hyperparams_path

pytestmark = pytest.mark.integration


def test_train_then_enjoy_with_the_default_hyperparameters(tmp_path):
    # (seeded: the run read back below must not solve MountainCar by chance in 1500 actions)
    output = zoo("train", "--algo", "dfp", "--env", "MountainCar-v0", "-n", "1500", "--seed", "0", *FAST_ZOO, folder=tmp_path)
    assert f"Loading hyperparameters from: {hyperparams_path('dfp')}" in output
    model_path = tmp_path / "logs" / "dfp" / "MountainCar-v0_1" / "MountainCar-v0.zip"
    model = DFP.load(model_path)
    # The project's MountainCar setup: 4 measurements, scaled
    assert model.observation_space["measurements"].shape == (4,)
    assert list(model.measurement_scales) == [0.5, 0.05, 0.0005, 10.0]
    # The run read back as the benchmark reads it: the evaluation at 1000 actions of 4 env steps
    # is at 4000 env steps, less up to 3 for each episode whose last action ended it early
    benchmark = Path(__file__).parent.parent / "benchmarks" / "zoo_runs.py"
    lines = run([sys.executable, str(benchmark), "logs", "--action-repeat", "4"], tmp_path).splitlines()
    result = json.loads(lines[0])
    episodes = len(load_results(str(tmp_path / "logs" / "dfp" / "MountainCar-v0_1")))
    assert len(lines) == 1 and 4000 - 3 * episodes <= result["final_at"] <= 4000 and result["eval_episodes"] == 2
    assert result["solved_at"] is None and not result["final_solved"]
    output = zoo(
        "enjoy", "--algo", "dfp", "--env", "MountainCar-v0", "-f", "logs", "-n", "250", "--no-render", folder=tmp_path
    )
    assert "Mean reward" in output
    zoo("record_video", "--algo", "dfp", "--env", "MountainCar-v0", "-f", "logs", "-n", "100", "-o", "videos", folder=tmp_path)
    assert list((tmp_path / "videos").glob("*.mp4"))


def test_any_discrete_env_trains_from_an_entry_with_only_policy_and_budget(tmp_path):
    # No env_wrapper: the zoo builds a VecEnv of plain observations, and DFP measures its return
    # (a YAML 1.1 float needs a dot or !!float: 1e-3 alone is a string, which the zoo reads as a schedule name)
    entry = "policy: 'MlpPolicy'\n  n_timesteps: 600\n  learning_rate: !!float 1e-3\n  lr_decay_fraction: 0.5\n"
    (tmp_path / "conf.yml").write_text(f"Acrobot-v1:\n  {entry}")
    zoo("train", "--algo", "dfp", "--env", "Acrobot-v1", "-c", "conf.yml", *FAST_ZOO, folder=tmp_path)
    model = DFP.load(tmp_path / "logs" / "dfp" / "Acrobot-v1_1" / "Acrobot-v1.zip")
    assert model.observation_space["measurements"].shape == (1,) and model.lr_schedule(1.0) == pytest.approx(1e-3)
    # The zoo's float learning rate (its constant schedule) decays in DFP, by the default 0.2, after half the training
    model.set_logger(configure(str(tmp_path / "log"), ["csv"]))
    for progress_remaining, learning_rate in ((0.6, 1e-3), (0.4, 2e-4)):
        model._current_progress_remaining = progress_remaining
        model._update_learning_rate(model.policy.optimizer)
        assert model.policy.optimizer.param_groups[0]["lr"] == pytest.approx(learning_rate)


def test_the_own_env_guides_acrobot_file_trains_with_the_measure_by_import_path(tmp_path):
    root = Path(__file__).parent.parent
    guide = (root / "docs" / "guide" / "own_env.md").read_text()
    (tmp_path / "acrobot_dfp.yml").write_text(re.search(r"```yaml\n(Acrobot-v1:.*?)```", guide, re.S).group(1))
    command = re.search(r"PYTHONPATH=benchmarks python -m rl_zoo3\.train (.*)\n", guide).group(1).split()
    environment = {**os.environ, "PYTHONPATH": str(root / "benchmarks")}
    arguments = [sys.executable, "-m", "rl_zoo3.train", *command, "-n", "1200", "--eval-episodes", "1", "--eval-freq", "1200"]
    run(arguments, tmp_path, environment=environment)
    model = DFP.load(tmp_path / "logs" / "dfp" / "Acrobot-v1_1" / "Acrobot-v1.zip")
    # The guide's measure: [tip height, energy, return], with the guide's scales
    assert model.observation_space["measurements"].shape == (3,) and list(model.measurement_scales) == [1.0, 5.0, 50.0]
    assert model.learning_starts == 1000 and model.num_timesteps == 1200


def test_ensemble_train_and_the_explicit_route(tmp_path):
    output = zoo("train", "--algo", "ensemble_dfp", "--env", "CartPole-v1", "-n", "1200", *FAST_ZOO, folder=tmp_path)
    assert f"Loading hyperparameters from: {hyperparams_path('ensemble_dfp')}" in output
    assert EnsembleDFP.load(tmp_path / "logs" / "ensemble_dfp" / "CartPole-v1_1" / "CartPole-v1.zip").ensemble_size == 5
    command = [sys.executable, "-m", "sb3_dfp.zoo", "train", "--algo", "dfp", "--env", "MiniGridDFP-Small-v0", "-n", "1200"]
    assert "Saving to logs/dfp/MiniGridDFP-Small-v0_1" in run([*command, *FAST_ZOO], tmp_path)


@pytest.mark.parametrize("algo", ["dfp", "ensemble_dfp"])
def test_optimize_and_reload_a_trial(algo, tmp_path):
    study = ["--storage", "study.log", "--study-name", "study"]
    optimize = ["-optimize", "--n-trials", "2", "--sampler", "random", "--pruner", "none", "--n-evaluations", "1"]
    optimize += ["--seed", "0"]  # seeded, so that the sampled trials (and the test's time) repeat
    zoo("train", "--algo", algo, "--env", "CartPole-v1", "-n", "1200", *optimize, *study, *FAST_ZOO, folder=tmp_path)
    storage = optuna.storages.JournalStorage(optuna.storages.journal.JournalFileBackend(str(tmp_path / "study.log")))
    trials = optuna.load_study(study_name="study", storage=storage).trials
    assert [trial.state for trial in trials] == [optuna.trial.TrialState.COMPLETE] * 2
    output = zoo(
        "train", "--algo", algo, "--env", "CartPole-v1", "-n", "500", *study, "--trial-id", "1", *FAST_ZOO, folder=tmp_path
    )
    assert "Loading from Optuna study" in output
