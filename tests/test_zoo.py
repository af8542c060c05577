"""
The RL Zoo integration at unit level: register(), the startup hook, the default files, the entries'
env kwargs, the Optuna samplers.
"""

import argparse
import pkgutil
import sys
from pathlib import Path
from types import SimpleNamespace

import gymnasium as gym
import numpy as np
import optuna
import pytest
import torch as th
from conftest import run, small_model

from sb3_dfp import DFP, EnsembleDFP, MeasurementWrapper
from sb3_dfp.zoo import (
    REPLACED_METHODS,
    RUN_POLICY_KWARGS,
    TRIAL_POLICY_KWARGS,
    HeartbeatStorage,
    convert_dfp_params,
    hyperparams_path,
    register,
    sample_dfp_params,
    sample_ensemble_dfp_params,
)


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
    replaced = {name: getattr(rl_zoo3.exp_manager.ExperimentManager, name) for name in REPLACED_METHODS}
    register()  # a second call replaces nothing twice
    assert replaced == {name: getattr(rl_zoo3.exp_manager.ExperimentManager, name) for name in REPLACED_METHODS}
    assert all(not hasattr(method.__wrapped__, "__wrapped__") for method in replaced.values())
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


def test_registering_leaves_the_zoos_command_line_as_given(monkeypatch):
    arguments = ["enjoy", "--algo", "dfp", "--env", "MountainCar-v0"]
    monkeypatch.setattr(sys, "argv", list(arguments))
    monkeypatch.setattr(sys, "orig_argv", [sys.executable, "-m", "rl_zoo3.enjoy", *arguments[1:]])
    register()
    assert sys.argv == arguments


def test_the_zoos_evaluation_env_takes_the_entrys_env_kwargs(tmp_path):
    from rl_zoo3.exp_manager import ExperimentManager

    register()
    manager = ExperimentManager(argparse.Namespace(), "dfp", "MiniGridDFP-Medium-v0", str(tmp_path), n_timesteps=300)
    manager._preprocess_hyperparams(manager.read_hyperparameters()[0])
    assert manager.eval_env_kwargs == manager.env_kwargs == {"goal_space": "pos-neg-sphere"}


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


@pytest.fixture
def zoo_manager(monkeypatch):
    """
    Build an ExperimentManager, with sb3-dfp's replacements (``patched=True``) or the zoo's own
    methods: the processed hyperparameters (as text, where schedules show their values), the saved
    ones, the file read and both envs' kwargs.
    """
    from rl_zoo3.exp_manager import ExperimentManager

    register()

    def configure(algo: str, patched: bool, **kwargs) -> tuple:
        with monkeypatch.context() as undo:
            if not patched:
                for name in REPLACED_METHODS:
                    undo.setattr(ExperimentManager, name, getattr(ExperimentManager, name).__wrapped__)
            manager = ExperimentManager(argparse.Namespace(), algo, "CartPole-v1", verbose=0, **kwargs)
            hyperparams, saved = manager.read_hyperparameters()
            processed, env_wrapper, callbacks, vec_env_wrapper = manager._preprocess_hyperparams(hyperparams)
        made = (repr(processed), env_wrapper, callbacks, vec_env_wrapper)
        return made, saved, manager.config, manager.env_kwargs, manager.eval_env_kwargs, manager.storage

    return configure


@pytest.mark.parametrize("algo", ["dqn", "ppo"])
def test_the_zoos_algorithms_are_configured_as_by_the_zoo_alone(algo, zoo_manager, tmp_path):
    # An entry with what the replacements read for DFP: env_kwargs (the evaluation env's), a
    # policy_kwargs string under -params' and a database to tune on
    (tmp_path / "conf.yml").write_text(
        "CartPole-v1:\n  policy: 'MlpPolicy'\n  n_timesteps: 1000\n  learning_rate: lin_1e-3\n"
        "  env_kwargs:\n    sutton_barto_reward: true\n  policy_kwargs: 'dict(net_arch=[64])'\n"
    )
    runs = [
        dict(log_folder=str(tmp_path)),
        dict(log_folder=str(tmp_path), config=str(tmp_path / "conf.yml")),
        dict(
            log_folder=str(tmp_path),
            config=str(tmp_path / "conf.yml"),
            hyperparams={"policy_kwargs": dict(net_arch=[32])},
            storage=f"sqlite:///{tmp_path / 'study.db'}",
            study_name="study",
            optimize_hyperparameters=True,
        ),
    ]
    for kwargs in runs:
        assert zoo_manager(algo, True, **kwargs) == zoo_manager(algo, False, **kwargs)


def test_other_algorithms_learning_rates_stay_the_zoos(zoo_manager, tmp_path):
    # A float becomes the zoo's constant schedule, "lin_<rate>" its linear one
    for rate, made in ((1e-4, "ConstantSchedule(val=0.0001)"), ("lin_1e-4", "SimpleLinearSchedule(")):
        patched = zoo_manager("dqn", True, log_folder=str(tmp_path), hyperparams={"learning_rate": rate})
        assert f"'learning_rate': {made}" in patched[0][0]
        assert patched == zoo_manager("dqn", False, log_folder=str(tmp_path), hyperparams={"learning_rate": rate})
    # and a string that is no schedule name stops it as it stops the zoo
    for patched in (True, False):
        with pytest.raises(ValueError, match="not enough values to unpack"):
            zoo_manager("dqn", patched, log_folder=str(tmp_path), hyperparams={"learning_rate": "1e-4"})


@pytest.mark.parametrize("name", [name for name in REPLACED_METHODS if name != "__init__"])
def test_other_algorithms_go_through_the_zoos_own_methods(name):
    # (__init__'s: the test above, and the default file test)
    trial = optuna.create_study().ask()
    arguments = {
        "_preprocess_hyperparams": ({"policy_kwargs": dict(net_arch=[32]), TRIAL_POLICY_KWARGS: {}},),
        "objective": (trial,),
        "load_trial": ("study.log", "study", 1, True),
        "hyperparameters_optimization": (),
    }[name]
    calls = []

    def zoo_method(*given):
        calls.append(given)
        return {"policy_kwargs": "the zoo's"}

    for algo in ("dqn", "ppo"):
        manager = SimpleNamespace(
            algo=algo, storage="postgresql://localhost/test", study_name="study", _hyperparams={"policy_kwargs": {}}
        )
        state = dict(vars(manager))
        assert REPLACED_METHODS[name](zoo_method)(manager, *arguments) == {"policy_kwargs": "the zoo's"}
        assert calls.pop() == (manager, *arguments) and vars(manager) == state and not calls
    assert trial.user_attrs == {}


def test_a_named_dfp_study_on_a_database_gets_a_heartbeat(tmp_path):
    database = f"sqlite:///{tmp_path / 'study.db'}"
    optimization = REPLACED_METHODS["hyperparameters_optimization"](lambda manager: manager.storage)
    storage = optimization(SimpleNamespace(algo="dfp", storage=database, study_name="study"))
    assert isinstance(storage, HeartbeatStorage) and storage.heartbeat_interval == 60
    # The zoo tells a journal file by its name: the heartbeat storage answers as its URL does
    assert not storage.endswith(".log") and storage.endswith("study.db")
    # A journal file has no heartbeat, and a study without a name is nobody else's
    for storage in (str(tmp_path / "study.log"), database):
        manager = SimpleNamespace(algo="dfp", storage=storage, study_name="study" if storage.endswith(".log") else None)
        assert optimization(manager) == storage


SMALL_LAYERS = dict(measurement_arch=[64, 64], goal_arch=[64, 64], stream_arch=[128])
WIDE_LAYERS = dict(measurement_arch=[128, 128], goal_arch=[128, 128], stream_arch=[1024])


@pytest.mark.parametrize(
    "run_policy_kwargs, net_arch, policy_kwargs",
    [
        # The entry's: the sampled sizes override theirs, the rest stays
        (dict(goal_direction_input=True, stream_arch=[1024]), "small", dict(goal_direction_input=True, **SMALL_LAYERS)),
        (dict(goal_direction_input=True, stream_arch=[1024]), "thesis", dict(goal_direction_input=True, stream_arch=[1024])),
        # -params policy_kwargs in their place (as the zoo's own tests give): net_arch is DFP's
        # other name for stream_arch, which the sampled sizes replace
        (dict(net_arch=[32]), "small", SMALL_LAYERS),
        (dict(net_arch=[32]), "thesis", dict(net_arch=[32])),
        ({}, "wide", WIDE_LAYERS),
    ],
)
def test_the_sampled_layers_go_on_top_of_the_runs_policy_kwargs(run_policy_kwargs, net_arch, policy_kwargs):
    study = optuna.create_study(sampler=optuna.samplers.RandomSampler(seed=0))
    study.enqueue_trial({"net_arch": net_arch})
    trial = study.ask()
    objective = REPLACED_METHODS["objective"](lambda manager, trial: sample_dfp_params(trial, 3, 1, {}))
    sampled = objective(SimpleNamespace(algo="dfp", _hyperparams={"policy_kwargs": run_policy_kwargs}), trial)
    assert sampled["policy_kwargs"] == policy_kwargs
    assert convert_dfp_params(trial.params, trial.user_attrs[RUN_POLICY_KWARGS]) == sampled
    # and DFP builds that network
    model = DFP("MlpPolicy", MeasurementWrapper(gym.make("CartPole-v1")), policy_kwargs=sampled["policy_kwargs"])
    assert model.policy.stream_arch == policy_kwargs.get("stream_arch", policy_kwargs.get("net_arch", [512]))


def test_a_policy_kwarg_a_study_file_cannot_keep_is_named(tmp_path):
    storage = optuna.storages.JournalStorage(optuna.storages.journal.JournalFileBackend(str(tmp_path / "study.log")))
    trial = optuna.create_study(storage=storage).ask()
    objective = REPLACED_METHODS["objective"](lambda manager, trial: 0.0)
    manager = SimpleNamespace(algo="dfp", _hyperparams={"policy_kwargs": dict(activation_fn=th.nn.ReLU)})
    with pytest.raises(ValueError, match=r"as JSON, and policy_kwargs=\{'activation_fn': <class 'torch.nn"):
        objective(manager, trial)
    # In memory, any value is kept
    objective(manager, optuna.create_study().ask())


def test_a_reloaded_trials_layer_sizes_go_on_top_of_the_entrys(tmp_path):
    from rl_zoo3.exp_manager import ExperimentManager

    register()
    storage = str(tmp_path / "study.log")
    journal = optuna.storages.JournalStorage(optuna.storages.journal.JournalFileBackend(storage))
    study = optuna.create_study(storage=journal, study_name="study", sampler=optuna.samplers.RandomSampler(seed=0))
    for net_arch in ("thesis", "small"):
        study.enqueue_trial({"net_arch": net_arch})
        trial = study.ask()
        sample_dfp_params(trial, 3, 1, {})
        study.tell(trial, 0.0)
    entry = {"policy": "MlpPolicy", "n_timesteps": 100, "policy_kwargs": "dict(goal_direction_input=True, stream_arch=[1024])"}
    manager = ExperimentManager(argparse.Namespace(), "dfp", "MountainCar-v0", str(tmp_path))
    for trial_id, layers in ((0, {}), (1, SMALL_LAYERS)):
        loaded = manager.load_trial(storage, "study", trial_id)
        # Beside the entry's policy_kwargs (read_hyperparameters puts the trial over the entry), then on top
        assert "policy_kwargs" not in loaded and loaded[TRIAL_POLICY_KWARGS] == layers
        policy_kwargs = manager._preprocess_hyperparams({**entry, **loaded})[0]["policy_kwargs"]
        assert policy_kwargs == {"goal_direction_input": True, "stream_arch": [1024], **layers}
