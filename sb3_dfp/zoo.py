"""
RL Zoo integration: ``--algo dfp`` and ``--algo ensemble_dfp``, their default hyperparameter
files and their Optuna samplers.

:func:`register` runs by itself when rl_zoo3 is imported (the startup hook ``sb3_dfp_zoo.pth``
installed with the package), so the zoo's own commands work unchanged::

    python -m rl_zoo3.train --algo dfp --env MountainCar-v0

The explicit route, which needs no startup hook, is the zoo's recipe for outside algorithms::

    python -m sb3_dfp.zoo train --algo dfp --env MountainCar-v0
"""

import functools
import importlib
import inspect
import os
import sys
from pathlib import Path
from typing import Any
from unittest import mock

import optuna

from sb3_dfp.common.parameters import TEMPORAL_PRESETS
from sb3_dfp.dfp import DFP
from sb3_dfp.ensemble_dfp import EnsembleDFP

ALGORITHMS: dict[str, type[DFP]] = {"dfp": DFP, "ensemble_dfp": EnsembleDFP}
# Layer sizes by name, for the samplers (the thesis' are DFP's defaults). The perception module
# keeps its default: many entries have no perception input, where its size would be refused
NET_ARCHS: dict[str, dict[str, list[int]]] = {
    "small": dict(measurement_arch=[64, 64], goal_arch=[64, 64], stream_arch=[128]),
    "thesis": {},
    "wide": dict(measurement_arch=[128, 128], goal_arch=[128, 128], stream_arch=[1024]),
}
ZOO_COMMANDS = ("train", "enjoy", "record_video")
# A distributed study's workers record a heartbeat this often (seconds); a RUNNING trial whose
# worker stopped beating for twice as long is failed and retried (up to MAX_TRIAL_RETRIES times)
HEARTBEAT_INTERVAL = int(os.environ.get("SB3_DFP_OPTUNA_HEARTBEAT", "60"))
MAX_TRIAL_RETRIES = 3


def hyperparams_path(algo: str) -> Path:
    """The default hyperparameter file of ``algo``: inside the installed package, or at the top of the source tree."""
    packaged = Path(__file__).parent / "hyperparams"
    folder = packaged if packaged.is_dir() else Path(__file__).parent.parent / "hyperparams"
    return folder / f"{algo}.yml"


def convert_dfp_params(sampled_params: dict[str, Any], entry_policy_kwargs: dict[str, Any] | None = None) -> dict[str, Any]:
    """
    Turn the raw parameters of a trial (as Optuna stores them) into DFP's keyword arguments.

    :param entry_policy_kwargs: the entry's own ``policy_kwargs``, under the sampled layer sizes
    """
    hyperparams = dict(sampled_params)
    hyperparams["batch_size"] = 2 ** hyperparams.pop("batch_size_pow")
    hyperparams["gradient_steps"] = max(hyperparams["train_freq"] // hyperparams.pop("subsample_steps"), 1)
    hyperparams["policy_kwargs"] = {**(entry_policy_kwargs or {}), **NET_ARCHS[hyperparams.pop("net_arch")]}
    return hyperparams


def sample_dfp_params(
    trial: optuna.Trial,
    n_actions: int,
    n_envs: int,
    additional_args: dict[str, Any],
    entry_policy_kwargs: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """Optuna sampler for DFP: learning rate, batch and buffer sizes, replay, exploration, targets, objective, layers."""
    raw = {
        "learning_rate": trial.suggest_float("learning_rate", 1e-5, 3e-3, log=True),
        "batch_size_pow": trial.suggest_int("batch_size_pow", 5, 8),
        "buffer_size": trial.suggest_categorical("buffer_size", [10_000, 20_000, 50_000, 100_000]),
        "train_freq": trial.suggest_categorical("train_freq", [1, 4, 8, 16]),
        "subsample_steps": trial.suggest_categorical("subsample_steps", [1, 2, 4]),
        "exploration_fraction": trial.suggest_float("exploration_fraction", 0.05, 0.6),
        "exploration_final_eps": trial.suggest_float("exploration_final_eps", 0.0, 0.2),
        "event_replay_fraction": trial.suggest_categorical("event_replay_fraction", [0.0, 0.25, 0.5]),
        # Presets fit any number of future steps, so no combination is invalid
        "temporal_coefficients": trial.suggest_categorical("temporal_coefficients", list(TEMPORAL_PRESETS)),
        "net_arch": trial.suggest_categorical("net_arch", list(NET_ARCHS)),
    }
    return convert_dfp_params(raw, entry_policy_kwargs)


def sample_ensemble_dfp_params(
    trial: optuna.Trial,
    n_actions: int,
    n_envs: int,
    additional_args: dict[str, Any],
    entry_policy_kwargs: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """
    Optuna sampler for EnsembleDFP: DFP's parameters, the ensemble size, v_l, and how the training
    balances exploring by uncertainty with acting for the goal.
    """
    hyperparams = sample_dfp_params(trial, n_actions, n_envs, additional_args, entry_policy_kwargs)
    hyperparams["ensemble_size"] = trial.suggest_categorical("ensemble_size", [3, 5, 8])
    hyperparams["min_prediction_scale"] = trial.suggest_float("min_prediction_scale", 0.005, 0.5, log=True)
    hyperparams["goal_directed_probability"] = trial.suggest_categorical("goal_directed_probability", [0.0, 0.25, 0.5, 0.75])
    hyperparams["uncertainty_exploration_end"] = trial.suggest_categorical("uncertainty_exploration_end", [0.5, 0.8, 1.0])
    return hyperparams


SAMPLERS = {"dfp": sample_dfp_params, "ensemble_dfp": sample_ensemble_dfp_params}


def _with_entry_eval_env_kwargs(original_preprocess: Any) -> Any:
    """
    ``ExperimentManager._preprocess_hyperparams`` for DFP and EnsembleDFP: the evaluation env takes the
    entry's ``env_kwargs`` as the training env does (rl_zoo3 2.9 gives it only the command line's, so an
    entry that draws goals would be evaluated on the env's default goal), unless ``--eval-env-kwargs`` is given.
    """

    @functools.wraps(original_preprocess)
    def preprocess(self: Any, hyperparams: dict[str, Any]) -> Any:
        processed = original_preprocess(self, hyperparams)
        if self.algo in ALGORITHMS and self._eval_env_kwargs_args is None:
            self.eval_env_kwargs = self.env_kwargs
        return processed

    preprocess.sb3_dfp_eval_env_kwargs = True  # type: ignore[attr-defined]
    return preprocess


def _with_default_config(original_init: Any) -> Any:
    """Make ``ExperimentManager`` read our hyperparameter file when no ``--conf-file`` is given."""
    signature = inspect.signature(original_init)

    @functools.wraps(original_init)
    def init(*args: Any, **kwargs: Any) -> None:
        arguments = signature.bind(*args, **kwargs)
        if arguments.arguments.get("algo") in ALGORITHMS and arguments.arguments.get("config") is None:
            arguments.arguments["config"] = str(hyperparams_path(arguments.arguments["algo"]))
        original_init(*arguments.args, **arguments.kwargs)

    init.sb3_dfp_default_config = True  # type: ignore[attr-defined]
    return init


def heartbeat_storage(url: str) -> optuna.storages.RDBStorage:
    """
    An RDB storage (PostgreSQL, MySQL, SQLite URL) whose workers record heartbeats, so that the
    trial of a killed worker is failed and run again instead of staying RUNNING for ever.
    """
    return optuna.storages.RDBStorage(
        url,
        heartbeat_interval=HEARTBEAT_INTERVAL,
        grace_period=2 * HEARTBEAT_INTERVAL,
        failed_trial_callback=optuna.storages.RetryFailedTrialCallback(max_retry=MAX_TRIAL_RETRIES),
    )


def _for_dfp_studies(original_optimization: Any) -> Any:
    """
    ``ExperimentManager.hyperparameters_optimization`` for DFP and EnsembleDFP (other algorithms run
    as the zoo has them): the sampled layer sizes go on top of the entry's ``policy_kwargs`` (the
    zoo replaces them, dropping e.g. ``goal_direction_input``), and an RDB URL (the zoo passes it
    on as a string) gets a heartbeat storage, whose stale trials are failed before the zoo counts
    the trials left to run (``--max-total-trials`` counts RUNNING ones).
    """

    @functools.wraps(original_optimization)
    def optimization(self: Any) -> None:
        if self.algo not in ALGORITHMS:
            return original_optimization(self)
        import rl_zoo3.hyperparams_opt

        sampler = functools.partial(SAMPLERS[self.algo], entry_policy_kwargs=self._hyperparams.get("policy_kwargs"))
        with mock.patch.dict(rl_zoo3.hyperparams_opt.HYPERPARAMS_SAMPLER, {self.algo: sampler}):
            if self.storage is None or self.storage.endswith(".log"):
                return original_optimization(self)
            storage = heartbeat_storage(self.storage)
            create_study = optuna.create_study

            def create_study_with_heartbeat(*args: Any, **kwargs: Any) -> optuna.Study:
                study = create_study(*args, **{**kwargs, "storage": storage})
                optuna.storages.fail_stale_trials(study)
                return study

            with mock.patch.object(optuna, "create_study", create_study_with_heartbeat):
                return original_optimization(self)

    optimization.sb3_dfp_studies = True  # type: ignore[attr-defined]
    return optimization


def register() -> None:
    """Register DFP and EnsembleDFP with the RL Zoo: algorithms, Optuna samplers and converters, hyperparameter files."""
    import rl_zoo3.exp_manager
    import rl_zoo3.hyperparams_opt
    import rl_zoo3.utils

    rl_zoo3.utils.ALGOS.update(ALGORITHMS)
    rl_zoo3.hyperparams_opt.HYPERPARAMS_SAMPLER.update(SAMPLERS)
    rl_zoo3.hyperparams_opt.HYPERPARAMS_CONVERTER.update(dfp=convert_dfp_params, ensemble_dfp=convert_dfp_params)
    manager = rl_zoo3.exp_manager.ExperimentManager
    if not getattr(manager.__init__, "sb3_dfp_default_config", False):
        manager.__init__ = _with_default_config(manager.__init__)  # type: ignore[method-assign]
    if not getattr(manager._preprocess_hyperparams, "sb3_dfp_eval_env_kwargs", False):
        manager._preprocess_hyperparams = _with_entry_eval_env_kwargs(manager._preprocess_hyperparams)  # type: ignore[method-assign]
    if not getattr(manager.hyperparameters_optimization, "sb3_dfp_studies", False):
        manager.hyperparameters_optimization = _for_dfp_studies(manager.hyperparameters_optimization)  # type: ignore[method-assign]


def main() -> None:
    if len(sys.argv) < 2 or sys.argv[1] not in ZOO_COMMANDS:
        raise SystemExit(f"usage: python -m sb3_dfp.zoo {{{','.join(ZOO_COMMANDS)}}} [RL Zoo arguments]")
    command = sys.argv[1]
    sys.argv = [f"rl_zoo3.{command}", *sys.argv[2:]]
    register()
    getattr(importlib.import_module(f"rl_zoo3.{command}"), command)()


if __name__ == "__main__":
    main()
