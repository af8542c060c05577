"""
The RL Zoo's own commands, run as a user runs them, from another folder (enjoy in this process
where a test watches what the model is given).
"""

import json
import re
import sys
from pathlib import Path

import numpy as np
import optuna
import pytest
from conftest import FAST_ZOO, run, zoo
from stable_baselines3.common.logger import configure
from stable_baselines3.common.monitor import load_results

from sb3_dfp import DFP, EnsembleDFP
from sb3_dfp.zoo import ALGORITHMS, NET_ARCHS, hyperparams_path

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


@pytest.mark.parametrize(("env_id", "n_measurements"), [("Acrobot-v1", 3), ("CartPole-v1", 2), ("LunarLander-v3", 1)])
def test_the_standard_envs_entries_train_through_the_zoo(tmp_path, env_id, n_measurements):
    output = zoo("train", "--algo", "dfp", "--env", env_id, "-n", "1100", *FAST_ZOO, folder=tmp_path)
    assert f"Loading hyperparameters from: {hyperparams_path('dfp')}" in output
    model = DFP.load(tmp_path / "logs" / "dfp" / f"{env_id}_1" / f"{env_id}.zip")
    assert model.observation_space["measurements"].shape == (n_measurements,) and model.num_timesteps == 1100


def test_a_goal_chosen_at_test_time_through_the_zoo(tmp_path, monkeypatch):
    from rl_zoo3.enjoy import enjoy

    # A model trained with sampled goals (the medium map's entry draws them per episode)
    zoo(
        "train", "--algo", "dfp", "--env", "MiniGridDFP-Medium-v0", "-n", "1100", "--seed", "0", "--num-threads", "1",
        "--eval-freq", "-1", folder=tmp_path,
    )  # fmt: skip
    played, greedy = [], []
    predict = DFP.predict

    def spy(self, observation, state=None, episode_start=None, deterministic=False):
        played.append(np.array(observation["goal"]))
        greedy.append(deterministic)
        return predict(self, observation, state, episode_start, deterministic)

    monkeypatch.setattr(DFP, "predict", spy)
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(
        sys,
        "argv",
        ["enjoy", "--algo", "dfp", "--env", "MiniGridDFP-Medium-v0", "-f", "logs", "-n", "50", "--no-render",
         "--env-kwargs", "goal:[1.0,0.0]"],
    )  # fmt: skip
    enjoy()
    assert len(played) == 50 and all(greedy)
    np.testing.assert_array_equal(np.concatenate(played), np.tile([[1.0, 0.0]], (50, 1)))
    assert Path(tmp_path / "logs" / "dfp" / "MiniGridDFP-Medium-v0_1").is_dir()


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
    command = re.search(r"\npython -m rl_zoo3\.train (.*--conf-file acrobot_dfp.yml.*)\n", guide).group(1).split()
    arguments = [sys.executable, "-m", "rl_zoo3.train", *command, "-n", "1200", "--eval-episodes", "1", "--eval-freq", "1200"]
    run(arguments, tmp_path)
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


# A study of two random trials in a journal file, each evaluated once at its end (seeded, so that
# the sampled trials, and the tests' time, repeat)
STUDY = ["--storage", "study.log", "--study-name", "study"]
OPTIMIZE = ["-optimize", "--n-trials", "2", "--sampler", "random", "--pruner", "none", "--n-evaluations", "1", "--seed", "0"]


def journal_study(path: Path) -> optuna.Study:
    """The study that the zoo's -optimize wrote to the journal file ``path``."""
    storage = optuna.storages.JournalStorage(optuna.storages.journal.JournalFileBackend(str(path)))
    return optuna.load_study(study_name="study", storage=storage)


@pytest.mark.parametrize("algo", ["dfp", "ensemble_dfp"])
def test_optimize_and_reload_a_trial(algo, tmp_path):
    # The zoo's own tests give every algorithm this: DFP takes net_arch for stream_arch
    small = ["-params", "policy_kwargs:dict(net_arch=[32])"]
    zoo("train", "--algo", algo, "--env", "CartPole-v1", "-n", "1200", *OPTIMIZE, *STUDY, *small, *FAST_ZOO, folder=tmp_path)
    trials = journal_study(tmp_path / "study.log").trials
    assert [trial.state for trial in trials] == [optuna.trial.TrialState.COMPLETE] * 2
    output = zoo(
        "train", "--algo", algo, "--env", "CartPole-v1", "-n", "500", *STUDY, "--trial-id", "1", *small, *FAST_ZOO,
        folder=tmp_path,
    )  # fmt: skip
    assert "Loading from Optuna study" in output
    # The trial's sampled stream sizes, or -params' where it sampled DFP's defaults
    model = ALGORITHMS[algo].load(tmp_path / "logs" / algo / "CartPole-v1_2" / "CartPole-v1.zip")
    assert model.policy.stream_arch == NET_ARCHS[trials[1].params["net_arch"]].get("stream_arch", [32])


def test_a_reloaded_trial_trains_the_trials_network(tmp_path):
    # The medium map's entry reads the goal's direction (policy_kwargs: goal_direction_input); each
    # trial's model is kept (--optimization-log-path) to compare with the reload
    env = ["--algo", "dfp", "--env", "MiniGridDFP-Medium-v0", "-n", "300"]
    zoo("train", *env, *OPTIMIZE, "--optimization-log-path", "trials", *STUDY, *FAST_ZOO, folder=tmp_path)
    trial = journal_study(tmp_path / "study.log").trials[1]
    # (seeded: a sampled size, not DFP's default, so that the reload cannot match it by chance)
    assert trial.params["net_arch"] == "small"
    zoo("train", *env, *STUDY, "--trial-id", "1", *FAST_ZOO, folder=tmp_path)
    trained = DFP.load(tmp_path / "trials" / "trial_1" / "best_model.zip")
    reloaded = DFP.load(tmp_path / "logs" / "dfp" / "MiniGridDFP-Medium-v0_2" / "MiniGridDFP-Medium-v0.zip")
    layers = dict(measurement_arch=[64, 64], goal_arch=[64, 64], stream_arch=[128])
    for model in (trained, reloaded):
        assert model.policy_kwargs == {"goal_direction_input": True, **layers}
        assert model.policy.goal_direction_input and model.policy.stream_arch == [128]
        assert model.policy.measurement_arch == model.policy.goal_arch == [64, 64]
    assert reloaded.lr_schedule(1.0) == pytest.approx(trial.params["learning_rate"])
    assert reloaded.batch_size == 2 ** trial.params["batch_size_pow"]
