"""The RL Zoo integration at unit level: register(), the startup hook, the default files, the Optuna samplers."""

import argparse
import pkgutil
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import optuna
import pytest
from conftest import run, small_model

from sb3_dfp import DFP, EnsembleDFP, MeasurementWrapper
from sb3_dfp.zoo import convert_dfp_params, hyperparams_path, register, sample_dfp_params, sample_ensemble_dfp_params


def test_startup_hook_imports_nothing_heavy(tmp_path):
    code = "import sys; print(sorted({'sb3_dfp_zoo_hook', 'torch', 'rl_zoo3', 'sb3_dfp'} & set(sys.modules)))"
    assert run([sys.executable, "-c", code], tmp_path).strip() == "['sb3_dfp_zoo_hook']"
    # Pythons that read .start files (PEP 829) call its entry point instead: it must resolve
    entry_point = (Path(__file__).parent.parent / "startup" / "sb3_dfp_zoo.start").read_text().strip()
    assert callable(pkgutil.resolve_name(entry_point))


def test_register_adds_the_algorithms_samplers_and_default_files(tmp_path):
    import rl_zoo3.exp_manager
    import rl_zoo3.hyperparams_opt
    import rl_zoo3.utils

    register()
    init = rl_zoo3.exp_manager.ExperimentManager.__init__
    register()  # a second call wraps nothing twice
    assert rl_zoo3.exp_manager.ExperimentManager.__init__ is init
    assert (rl_zoo3.utils.ALGOS["dfp"], rl_zoo3.utils.ALGOS["ensemble_dfp"]) == (DFP, EnsembleDFP)
    assert rl_zoo3.hyperparams_opt.HYPERPARAMS_SAMPLER["dfp"] is sample_dfp_params
    assert rl_zoo3.hyperparams_opt.HYPERPARAMS_SAMPLER["ensemble_dfp"] is sample_ensemble_dfp_params
    assert rl_zoo3.hyperparams_opt.HYPERPARAMS_CONVERTER["ensemble_dfp"] is convert_dfp_params

    def config(algo: str) -> str:
        return rl_zoo3.exp_manager.ExperimentManager(
            argparse.Namespace(), algo, "CartPole-v1", str(tmp_path), verbose=0
        ).config

    # Our files without a --conf-file, the zoo's own for its algorithms
    for algo in ("dfp", "ensemble_dfp"):
        assert config(algo) == str(hyperparams_path(algo)) and hyperparams_path(algo).is_file()
    assert config("dqn").endswith("hyperparams/dqn.yml") and "sb3_dfp" not in config("dqn")


def test_the_zoos_learning_rate_schedule_decays_in_dfp(tmp_path):
    import rl_zoo3.exp_manager

    register()
    manager = rl_zoo3.exp_manager.ExperimentManager(argparse.Namespace(), "dfp", "CartPole-v1", str(tmp_path), verbose=0)
    entry = {"policy": "MlpPolicy", "n_timesteps": 200, "learning_rate": 1e-3}
    schedule = manager._preprocess_hyperparams(entry)[0]["learning_rate"]
    assert callable(schedule) and schedule(0.4) == pytest.approx(1e-3)
    # DFP's decay (by the default 0.2 after half the training) applies to the zoo's constant schedule
    model = small_model(learning_rate=schedule, train_freq=1)
    model.learn(200)
    assert model.policy.optimizer.param_groups[0]["lr"] == pytest.approx(2e-4)


@pytest.mark.parametrize("sampler", [sample_dfp_params, sample_ensemble_dfp_params])
def test_every_sampled_combination_builds_and_learns(sampler):
    study = optuna.create_study(sampler=optuna.samplers.RandomSampler(seed=0))
    algorithm = DFP if sampler is sample_dfp_params else EnsembleDFP
    for _ in range(8):
        trial = study.ask()
        kwargs = sampler(trial, 2, 1, {})
        # The stored raw parameters convert back to the same keyword arguments (--trial-id)
        extra = {
            key: kwargs[key]
            for key in ("ensemble_size", "min_prediction_scale", "goal_directed_probability", "uncertainty_exploration_end")
            if key in kwargs
        }
        assert {**convert_dfp_params({k: v for k, v in trial.params.items() if k not in extra}), **extra} == kwargs
        model = algorithm("MlpPolicy", MeasurementWrapper(gym.make("CartPole-v1")), learning_starts=50, **kwargs)
        model.learn(100)
        study.tell(trial, float(np.random.rand()))
