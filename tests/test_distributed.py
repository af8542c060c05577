"""Distributed tuning: RL Zoo workers sharing an Optuna study on PostgreSQL (see conftest.py for the server)."""

import os
import signal
import subprocess
import sys
import time
import uuid
from types import SimpleNamespace

import optuna
import pytest
from conftest import FAST_ZOO, run, throwaway_postgres_server, zoo
from optuna.storages import RetryFailedTrialCallback
from optuna.trial import TrialState

from sb3_dfp.zoo import RUN_POLICY_KWARGS, TRIAL_POLICY_KWARGS, convert_dfp_params

pytestmark = pytest.mark.integration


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
                [*command, *optimize, "--seed", str(seed), *study, *FAST_ZOO],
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
        # (its layer sizes beside the entry's policy_kwargs, which CartPole's entry does not have)
        assert loaded.best_trial.user_attrs[RUN_POLICY_KWARGS] == {}
        trial_policy_kwargs = best.pop(TRIAL_POLICY_KWARGS)
        assert {**best, "policy_kwargs": trial_policy_kwargs} == convert_dfp_params(loaded.best_trial.params)
        # and on the command line (rl_zoo3 2.9 ignores --trial-id 0: its check is a truth test)
        index = loaded.trials.index(loaded.best_trial) or 1
        trial = ["--trial-id", str(index)]
        output = zoo("train", "--algo", "dfp", "--env", "CartPole-v1", "-n", "500", *study, *trial, *FAST_ZOO, folder=tmp_path)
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
    command += ["--storage", postgres_url, "--study-name", study_name, *FAST_ZOO]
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


def test_a_throwaway_server_starts_from_the_installed_binaries(postgres_binaries):
    import psycopg

    with throwaway_postgres_server(postgres_binaries) as url, psycopg.connect(url) as connection:
        assert connection.execute("SELECT 1").fetchone() == (1,)
