"""The RL Zoo's own commands, run as a user runs them, from another folder."""

import json
import os
import pkgutil
import signal
import subprocess
import sys
import time
import uuid
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import optuna
import pytest
from optuna.storages import RetryFailedTrialCallback
from optuna.trial import TrialState
from postgres import find_binaries, throwaway_server
from stable_baselines3.common.monitor import load_results

from sb3_dfp import DFP, EnsembleDFP, MeasurementWrapper
from sb3_dfp.zoo import convert_dfp_params, hyperparams_path, sample_dfp_params, sample_ensemble_dfp_params

FAST = ["--num-threads", "1", "--eval-episodes", "2", "--eval-freq", "1000"]


def run(arguments: list[str], folder: Path, timeout: int = 600, environment: dict[str, str] | None = None) -> str:
    result = subprocess.run(arguments, cwd=folder, capture_output=True, text=True, timeout=timeout, env=environment)
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    return result.stdout


def zoo(command: str, *arguments: str, folder: Path) -> str:
    return run([sys.executable, "-m", f"rl_zoo3.{command}", *arguments], folder)


def test_startup_hook_imports_nothing_heavy(tmp_path):
    code = "import sys; print(sorted({'sb3_dfp_zoo_hook', 'torch', 'rl_zoo3', 'sb3_dfp'} & set(sys.modules)))"
    assert run([sys.executable, "-c", code], tmp_path).strip() == "['sb3_dfp_zoo_hook']"
    # Pythons that read .start files (PEP 829) call its entry point instead: it must resolve
    entry_point = (Path(__file__).parent.parent / "startup" / "sb3_dfp_zoo.start").read_text().strip()
    assert callable(pkgutil.resolve_name(entry_point))


def test_train_then_enjoy_with_the_default_hyperparameters(tmp_path):
    # (seeded: the run read back below must not solve MountainCar by chance in 1500 actions)
    output = zoo("train", "--algo", "dfp", "--env", "MountainCar-v0", "-n", "1500", "--seed", "0", *FAST, folder=tmp_path)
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
    entry = "policy: 'MlpPolicy'\n  n_timesteps: 600\n  learning_rate: 1e-3\n  lr_decay_fraction: 0.5\n"
    (tmp_path / "conf.yml").write_text(f"Acrobot-v1:\n  {entry}")
    zoo("train", "--algo", "dfp", "--env", "Acrobot-v1", "-c", "conf.yml", *FAST, folder=tmp_path)
    model = DFP.load(tmp_path / "logs" / "dfp" / "Acrobot-v1_1" / "Acrobot-v1.zip")
    assert model.observation_space["measurements"].shape == (1,) and model.lr_schedule(1.0) == pytest.approx(1e-3)
    # The zoo's float learning rate is DFP's: it decays (by the default 0.2) after half the training
    assert model.lr_schedule(0.4) == pytest.approx(2e-4)


def test_enjoy_and_record_video_act_greedily(monkeypatch):
    from sb3_dfp import zoo as dfp_zoo

    for command in ("enjoy", "record_video"):
        monkeypatch.setattr(sys, "argv", ["rl_zoo3." + command, "--algo", "ensemble_dfp", "--env", "CartPole-v1"])
        dfp_zoo._act_greedily(command)
        assert sys.argv[-1] == "--deterministic"
    monkeypatch.setattr(sys, "argv", ["rl_zoo3.enjoy", "--algo", "dfp", "--stochastic"])
    dfp_zoo._act_greedily("enjoy")
    assert "--deterministic" not in sys.argv


def test_ensemble_train_and_the_explicit_route(tmp_path):
    output = zoo("train", "--algo", "ensemble_dfp", "--env", "CartPole-v1", "-n", "1200", *FAST, folder=tmp_path)
    assert f"Loading hyperparameters from: {hyperparams_path('ensemble_dfp')}" in output
    assert EnsembleDFP.load(tmp_path / "logs" / "ensemble_dfp" / "CartPole-v1_1" / "CartPole-v1.zip").ensemble_size == 5
    command = [sys.executable, "-m", "sb3_dfp.zoo", "train", "--algo", "dfp", "--env", "MiniGridDFP-Small-v0", "-n", "1200"]
    assert "Saving to logs/dfp/MiniGridDFP-Small-v0_1" in run([*command, *FAST], tmp_path)


@pytest.mark.parametrize("algo", ["dfp", "ensemble_dfp"])
def test_optimize_and_reload_a_trial(algo, tmp_path):
    study = ["--storage", "study.log", "--study-name", "study"]
    optimize = ["-optimize", "--n-trials", "2", "--sampler", "random", "--pruner", "none", "--n-evaluations", "1"]
    optimize += ["--seed", "0"]  # seeded, so that the sampled trials (and the test's time) repeat
    zoo("train", "--algo", algo, "--env", "CartPole-v1", "-n", "1200", *optimize, *study, *FAST, folder=tmp_path)
    storage = optuna.storages.JournalStorage(optuna.storages.journal.JournalFileBackend(str(tmp_path / "study.log")))
    trials = optuna.load_study(study_name="study", storage=storage).trials
    assert [trial.state for trial in trials] == [optuna.trial.TrialState.COMPLETE] * 2
    output = zoo(
        "train", "--algo", algo, "--env", "CartPole-v1", "-n", "500", *study, "--trial-id", "1", *FAST, folder=tmp_path
    )
    assert "Loading from Optuna study" in output


def test_two_workers_share_a_postgresql_study(tmp_path, postgres_url):
    POSTGRES = postgres_url
    study_name = f"sb3-dfp-test-{uuid.uuid4().hex[:8]}"
    study = ["--storage", POSTGRES, "--study-name", study_name]
    optuna.create_study(study_name=study_name, storage=POSTGRES, direction="maximize")
    try:
        optimize = ["-optimize", "--n-trials", "2", "--sampler", "random", "--pruner", "none", "--n-evaluations", "1"]
        command = [sys.executable, "-m", "rl_zoo3.train", "--algo", "dfp", "--env", "CartPole-v1", "-n", "1200"]
        workers = [
            subprocess.Popen(
                [*command, *optimize, "--seed", str(seed), *study, *FAST],
                cwd=tmp_path,
                stdout=subprocess.PIPE,
                stderr=subprocess.STDOUT,
            )
            for seed in range(2)  # seeded, each its own draws
        ]
        for worker in workers:
            output, _ = worker.communicate(timeout=600)
            assert worker.returncode == 0, output.decode()[-3000:]
        loaded = optuna.load_study(study_name=study_name, storage=POSTGRES)
        assert [trial.state for trial in loaded.trials] == [optuna.trial.TrialState.COMPLETE] * 4
        # The best trial's parameters reload, through the zoo's own loader
        from rl_zoo3.exp_manager import ExperimentManager

        best = ExperimentManager.load_trial(SimpleNamespace(algo="dfp"), POSTGRES, study_name)  # type: ignore[arg-type]
        assert best == convert_dfp_params(loaded.best_trial.params)
        # and on the command line (rl_zoo3 2.9 ignores --trial-id 0: its check is a truth test)
        index = loaded.trials.index(loaded.best_trial) or 1
        trial = ["--trial-id", str(index)]
        output = zoo("train", "--algo", "dfp", "--env", "CartPole-v1", "-n", "500", *study, *trial, *FAST, folder=tmp_path)
        assert "Loading from Optuna study" in output
        assert f"('learning_rate', {loaded.trials[index].params['learning_rate']})" in output
    finally:
        optuna.delete_study(study_name=study_name, storage=POSTGRES)


def test_a_killed_workers_trial_is_failed_and_run_again(tmp_path, postgres_url):
    study_name = f"sb3-dfp-test-{uuid.uuid4().hex[:8]}"
    optuna.create_study(study_name=study_name, storage=postgres_url, direction="maximize")
    # Not seeded: with one seed for both workers the new worker's first draw would equal the killed
    # trial's parameters, and the check that the retry carries them over could not fail
    optimize = ["-optimize", "--sampler", "random", "--pruner", "none", "--n-evaluations", "1", "--max-total-trials", "2"]
    command = [sys.executable, "-m", "rl_zoo3.train", "--algo", "dfp", "--env", "CartPole-v1", *optimize]
    command += ["--storage", postgres_url, "--study-name", study_name, *FAST]
    environment = {**os.environ, "SB3_DFP_OPTUNA_HEARTBEAT": "1"}
    try:
        # A worker killed while its (long) trial runs
        doomed = subprocess.Popen([*command, "-n", "200000"], cwd=tmp_path, env=environment, stdout=subprocess.DEVNULL)
        deadline = time.monotonic() + 120
        while not optuna.load_study(study_name=study_name, storage=postgres_url).get_trials(states=[TrialState.RUNNING]):
            assert time.monotonic() < deadline and doomed.poll() is None, "the first worker never started a trial"
            time.sleep(0.5)
        time.sleep(2)
        doomed.send_signal(signal.SIGKILL)
        doomed.wait()
        time.sleep(3)  # past the grace period of two heartbeats
        # A new worker fails the stale trial, runs it again, and completes the study's two trials
        run([*command, "-n", "1200"], tmp_path, environment=environment)
        trials = optuna.load_study(study_name=study_name, storage=postgres_url).trials
        assert [trial.state for trial in trials] == [TrialState.FAIL, TrialState.COMPLETE, TrialState.COMPLETE]
        assert RetryFailedTrialCallback.retried_trial_number(trials[1]) == 0
        assert trials[1].params == trials[0].params
    finally:
        optuna.delete_study(study_name=study_name, storage=postgres_url)


def test_a_throwaway_server_starts_from_the_installed_binaries():
    import psycopg

    binaries = find_binaries()
    assert binaries is not None, "PostgreSQL's binaries (initdb, pg_ctl) are needed: apt install postgresql"
    with throwaway_server(binaries) as url, psycopg.connect(url) as connection:
        assert connection.execute("SELECT 1").fetchone() == (1,)


@pytest.mark.parametrize("sampler", [sample_dfp_params, sample_ensemble_dfp_params])
def test_every_sampled_combination_builds_and_learns(sampler):
    import gymnasium as gym

    study = optuna.create_study(sampler=optuna.samplers.RandomSampler(seed=0))
    algorithm = DFP if sampler is sample_dfp_params else EnsembleDFP
    for _ in range(8):
        trial = study.ask()
        kwargs = sampler(trial, 2, 1, {})
        # The stored raw parameters convert back to the same keyword arguments (--trial-id)
        extra = {
            key: kwargs[key]
            for key in (
                "ensemble_size",
                "min_prediction_scale",
                "bootstrap",
                "exploration_score",
                "goal_directed_episodes",
                "uncertainty_exploration_fraction",
            )
            if key in kwargs
        }
        assert {**convert_dfp_params({k: v for k, v in trial.params.items() if k not in extra}), **extra} == kwargs
        model = algorithm("MlpPolicy", MeasurementWrapper(gym.make("CartPole-v1")), learning_starts=50, **kwargs)
        model.learn(100)
        study.tell(trial, float(np.random.rand()))
