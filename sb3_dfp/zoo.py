"""
RL Zoo integration: ``--algo dfp`` and ``--algo ensemble_dfp``, their default hyperparameter
files and their Optuna samplers.

:func:`register` runs by itself when rl_zoo3 is imported (the startup hook ``sb3_dfp_zoo.pth``
installed with the package), so the zoo's own commands work unchanged::

    python -m rl_zoo3.train --algo dfp --env MountainCar-v0

The explicit route, which needs no startup hook, is the zoo's recipe for outside algorithms::

    python -m sb3_dfp.zoo train --algo dfp --env MountainCar-v0

Everything :func:`register` changes in the zoo (rl_zoo3 2.9), once however often it is called:

==================================================  ========  ==================================================
rl_zoo3                                             how       what and why
==================================================  ========  ==================================================
``utils.ALGOS``                                     added     ``dfp``, ``ensemble_dfp``: the ``--algo`` choices
``hyperparams_opt.HYPERPARAMS_SAMPLER``             added     :func:`sample_dfp_params`,
                                                              :func:`sample_ensemble_dfp_params`
``hyperparams_opt.HYPERPARAMS_CONVERTER``           added     :func:`convert_dfp_params` (both): ``--trial-id``
``ExperimentManager.__init__``                      replaced  no ``--conf-file``: our ``hyperparams/<algo>.yml``
                                                              (the zoo looks inside rl_zoo3 only)
``ExperimentManager._preprocess_hyperparams``       replaced  the evaluation env gets the entry's ``env_kwargs``;
                                                              a reloaded trial's layer sizes go over the entry's
                                                              ``policy_kwargs``
``ExperimentManager.objective``                     replaced  the run's ``policy_kwargs`` reach the sampler, as
                                                              a user attribute of the trial (all it is given)
``ExperimentManager.load_trial``                    replaced  a trial's layer sizes come back beside the entry's
                                                              ``policy_kwargs``, not in their place
``ExperimentManager.hyperparameters_optimization``  replaced  a database URL becomes a :class:`HeartbeatStorage`;
                                                              dead workers' trials are failed before counting
==================================================  ========  ==================================================

Each replacement calls the zoo's own method and changes nothing for the zoo's algorithms (DQN,
PPO...); its factory below names the rl_zoo3 behaviour it works around and the upstream fix.

The ``policy_kwargs`` of a trial, in ``-optimize`` and in its ``--trial-id`` reload alike: the
entry's (or ``-params policy_kwargs:...`` in their place, the zoo's rule for any ``-params`` key),
then the sampled layer sizes key by key on top (the zoo's rule too: tuned values override the
defaults), ``net_arch`` and ``stream_arch`` counting as one key. An entry key that should stay
under ``-params`` must be repeated there: ``policy_kwargs:"dict(net_arch=[32], goal_direction_input=True)"``.
"""

import functools
import importlib
import inspect
import os
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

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
# DFP's policy takes net_arch as SB3's name for stream_arch (and refuses both at different sizes)
SAME_LAYERS = {"net_arch": "stream_arch", "stream_arch": "net_arch"}
# The trial's user attribute that carries the run's policy_kwargs from the objective to the sampler
RUN_POLICY_KWARGS = "run_policy_kwargs"
# The hyperparameter under which a reloaded trial's layer sizes wait, beside the entry's policy_kwargs
TRIAL_POLICY_KWARGS = "trial_policy_kwargs"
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


def merge_policy_kwargs(under: dict[str, Any] | None, over: dict[str, Any]) -> dict[str, Any]:
    """
    ``over``'s policy keyword arguments on top of ``under``'s, ``net_arch`` and ``stream_arch`` as one key.

    :param under: the keyword arguments that ``over`` overrides (none: ``None``)
    :param over: the keyword arguments that win
    """
    kept = {key: value for key, value in (under or {}).items() if key not in over and SAME_LAYERS.get(key) not in over}
    return {**kept, **over}


def convert_dfp_params(sampled_params: dict[str, Any], entry_policy_kwargs: dict[str, Any] | None = None) -> dict[str, Any]:
    """
    Turn the raw parameters of a trial (as Optuna stores them) into DFP's keyword arguments.

    :param sampled_params: the trial's parameters
    :param entry_policy_kwargs: the run's ``policy_kwargs``, under the sampled layer sizes
    """
    hyperparams = dict(sampled_params)
    hyperparams["batch_size"] = 2 ** hyperparams.pop("batch_size_pow")
    hyperparams["gradient_steps"] = max(hyperparams["train_freq"] // hyperparams.pop("subsample_steps"), 1)
    hyperparams["policy_kwargs"] = merge_policy_kwargs(entry_policy_kwargs, NET_ARCHS[hyperparams.pop("net_arch")])
    return hyperparams


def sample_dfp_params(trial: optuna.Trial, n_actions: int, n_envs: int, additional_args: dict[str, Any]) -> dict[str, Any]:
    """
    Optuna sampler for DFP: learning rate, batch and buffer sizes, replay, exploration, targets, objective, layers.
    The layer sizes go on top of the run's ``policy_kwargs``, which the zoo's objective left on the trial.

    :param trial: the trial to sample
    :param n_actions: unused (the zoo's action-noise size)
    :param n_envs: unused (the number of training envs)
    :param additional_args: unused (the zoo's replay-buffer details)
    """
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
    return convert_dfp_params(raw, trial.user_attrs.get(RUN_POLICY_KWARGS))


def sample_ensemble_dfp_params(
    trial: optuna.Trial, n_actions: int, n_envs: int, additional_args: dict[str, Any]
) -> dict[str, Any]:
    """
    Optuna sampler for EnsembleDFP: DFP's parameters, the ensemble size, v_l, and how the training
    balances exploring by uncertainty with acting for the goal.

    :param trial: the trial to sample
    :param n_actions: unused (the zoo's action-noise size)
    :param n_envs: unused (the number of training envs)
    :param additional_args: unused (the zoo's replay-buffer details)
    """
    hyperparams = sample_dfp_params(trial, n_actions, n_envs, additional_args)
    hyperparams["ensemble_size"] = trial.suggest_categorical("ensemble_size", [3, 5, 8])
    hyperparams["min_prediction_scale"] = trial.suggest_float("min_prediction_scale", 0.005, 0.5, log=True)
    hyperparams["goal_directed_probability"] = trial.suggest_categorical("goal_directed_probability", [0.0, 0.25, 0.5, 0.75])
    hyperparams["uncertainty_exploration_end"] = trial.suggest_categorical("uncertainty_exploration_end", [0.5, 0.8, 1.0])
    return hyperparams


SAMPLERS = {"dfp": sample_dfp_params, "ensemble_dfp": sample_ensemble_dfp_params}


class HeartbeatStorage(optuna.storages.RDBStorage):
    """
    An RDB storage (PostgreSQL, MySQL, SQLite URL) whose workers record heartbeats, so that the
    trial of a killed worker is failed and run again instead of staying RUNNING for ever.

    :param url: the database URL, as given to ``--storage``
    """

    def __init__(self, url: str) -> None:
        super().__init__(
            url,
            heartbeat_interval=HEARTBEAT_INTERVAL,
            grace_period=2 * HEARTBEAT_INTERVAL,
            failed_trial_callback=optuna.storages.RetryFailedTrialCallback(max_retry=MAX_TRIAL_RETRIES),
        )

    def endswith(self, suffix: str) -> bool:
        """
        Whether the URL ends with ``suffix``: rl_zoo3 2.9 takes ``--storage`` for a string, and a
        journal file for one that ends with ``.log``, before it hands the storage to Optuna.

        :param suffix: the ending to test
        """
        return self.url.endswith(suffix)


def fail_stale_trials(storage: HeartbeatStorage, study_name: str) -> None:
    """
    Fail (and queue again) the trials of the study whose workers stopped beating, if the study exists.

    :param storage: the study's storage
    :param study_name: the study's name
    """
    try:
        study = optuna.load_study(study_name=study_name, storage=storage)
    except KeyError:  # a study not created yet has no trials
        return
    optuna.storages.fail_stale_trials(study)


# The replaced ExperimentManager methods. Each factory takes the zoo's method and returns the
# replacement, which calls it and changes nothing for the zoo's own algorithms.


def _with_default_config(original_init: Callable[..., None]) -> Callable[..., None]:
    """
    ``ExperimentManager.__init__``: with no ``--conf-file``, our ``hyperparams/<algo>.yml``.
    rl_zoo3 2.9's ``__init__`` looks for ``hyperparams/<algo>.yml`` inside the rl_zoo3 package.
    upstream: an entry point group for outside algorithms, giving their default file.

    :param original_init: the zoo's method
    """
    signature = inspect.signature(original_init)

    @functools.wraps(original_init)
    def init(*args: Any, **kwargs: Any) -> None:
        arguments = signature.bind(*args, **kwargs)
        if arguments.arguments.get("algo") in ALGORITHMS and arguments.arguments.get("config") is None:
            arguments.arguments["config"] = str(hyperparams_path(arguments.arguments["algo"]))
        original_init(*arguments.args, **arguments.kwargs)

    return init


def _preprocess_for_dfp(original_preprocess: Callable[..., Any]) -> Callable[..., Any]:
    """
    ``ExperimentManager._preprocess_hyperparams``, for DFP and EnsembleDFP:

    - the evaluation env takes the entry's ``env_kwargs`` as the training env does, unless
      ``--eval-env-kwargs`` is given. rl_zoo3 2.9's ``read_hyperparameters`` gives it the entry's
      only when ``--env-kwargs`` is given too, so an entry that draws goals was evaluated on the
      env's default goal.
      upstream: copy the final ``env_kwargs`` to the evaluation env whenever ``--eval-env-kwargs`` is absent.
    - a reloaded trial's layer sizes (:data:`TRIAL_POLICY_KWARGS`, from :func:`_load_trial_for_dfp`)
      go on top of the entry's ``policy_kwargs``, as in the trial; only here are both evaluated
      (the zoo reads ``policy_kwargs`` given as a string in this method).

    :param original_preprocess: the zoo's method
    """

    @functools.wraps(original_preprocess)
    def preprocess(self: Any, hyperparams: dict[str, Any]) -> Any:
        if self.algo not in ALGORITHMS:
            return original_preprocess(self, hyperparams)
        processed, *wrappers_and_callbacks = original_preprocess(self, hyperparams)
        if TRIAL_POLICY_KWARGS in processed:
            trial_policy_kwargs = processed.pop(TRIAL_POLICY_KWARGS)
            processed["policy_kwargs"] = merge_policy_kwargs(processed.get("policy_kwargs"), trial_policy_kwargs)
        if self._eval_env_kwargs_args is None:
            self.eval_env_kwargs = self.env_kwargs
        return (processed, *wrappers_and_callbacks)

    return preprocess


def _objective_for_dfp(original_objective: Callable[..., float]) -> Callable[..., float]:
    """
    ``ExperimentManager.objective``, for DFP and EnsembleDFP: the trial carries the run's
    ``policy_kwargs`` (:data:`RUN_POLICY_KWARGS`) to the sampler, which puts the sampled layer
    sizes on top. rl_zoo3 2.9's ``objective`` calls a sampler with the trial alone (no run
    hyperparameters) and puts its ``policy_kwargs`` in place of the entry's (``dict.update``), which
    dropped e.g. ``goal_direction_input``.
    upstream: merge the sampled ``policy_kwargs`` into the run's, or pass the run's to the sampler.

    :param original_objective: the zoo's method
    """

    @functools.wraps(original_objective)
    def objective(self: Any, trial: optuna.Trial) -> float:
        if self.algo in ALGORITHMS:
            policy_kwargs = self._hyperparams.get("policy_kwargs") or {}
            try:
                trial.set_user_attr(RUN_POLICY_KWARGS, policy_kwargs)
            except TypeError as error:  # a journal file or a database stores JSON
                raise ValueError(
                    f"The study's storage keeps a trial's attributes as JSON, and policy_kwargs={policy_kwargs!r} "
                    "are not: tune without --storage, or with JSON values only (lists, numbers, strings)."
                ) from error
        return original_objective(self, trial)

    return objective


def _load_trial_for_dfp(original_load_trial: Callable[..., dict[str, Any]]) -> Callable[..., dict[str, Any]]:
    """
    ``ExperimentManager.load_trial``, for DFP and EnsembleDFP: the converted trial's
    ``policy_kwargs`` (its layer sizes) come back as :data:`TRIAL_POLICY_KWARGS`, which
    :func:`_preprocess_for_dfp` puts on top of the entry's. rl_zoo3 2.9's ``read_hyperparameters``
    puts the trial over the entry with ``dict.update``, so ``--trial-id`` trained the sampled layer
    sizes without the entry's ``policy_kwargs`` (no ``goal_direction_input``): another network than the trial's.
    upstream: merge a trial's ``policy_kwargs`` into the entry's in ``read_hyperparameters``.

    :param original_load_trial: the zoo's method
    """

    @functools.wraps(original_load_trial)
    def load_trial(
        self: Any, storage: str, study_name: str, trial_id: int | None = None, convert: bool = True
    ) -> dict[str, Any]:
        hyperparams = original_load_trial(self, storage, study_name, trial_id, convert)
        if self.algo in ALGORITHMS and convert:
            hyperparams[TRIAL_POLICY_KWARGS] = hyperparams.pop("policy_kwargs")
        return hyperparams

    return load_trial


def _optimization_for_dfp(original_optimization: Callable[..., None]) -> Callable[..., None]:
    """
    ``ExperimentManager.hyperparameters_optimization``, for the named studies of DFP and
    EnsembleDFP on a database: the ``--storage`` URL becomes a :class:`HeartbeatStorage`, and the
    trials of dead workers are failed (and queued again) first. rl_zoo3 2.9 hands the URL string to
    ``optuna.create_study`` (no heartbeat: a killed worker's trial stays RUNNING), then counts
    RUNNING trials towards ``--max-total-trials`` before any trial starts (when Optuna would fail
    the stale ones).
    upstream: a storage factory the zoo calls (or heartbeat options on the command line).

    :param original_optimization: the zoo's method
    """

    @functools.wraps(original_optimization)
    def optimization(self: Any) -> None:
        database = isinstance(self.storage, str) and not self.storage.endswith(".log")
        if self.algo in ALGORITHMS and database and self.study_name is not None:
            self.storage = HeartbeatStorage(self.storage)
            fail_stale_trials(self.storage, self.study_name)
        return original_optimization(self)

    return optimization


REPLACED_METHODS: dict[str, Callable[[Any], Any]] = {
    "__init__": _with_default_config,
    "_preprocess_hyperparams": _preprocess_for_dfp,
    "objective": _objective_for_dfp,
    "load_trial": _load_trial_for_dfp,
    "hyperparameters_optimization": _optimization_for_dfp,
}


def register() -> None:
    """Register DFP and EnsembleDFP with the RL Zoo: every change is listed at the top of :mod:`sb3_dfp.zoo`."""
    import rl_zoo3.exp_manager
    import rl_zoo3.hyperparams_opt
    import rl_zoo3.utils

    rl_zoo3.utils.ALGOS.update(ALGORITHMS)
    rl_zoo3.hyperparams_opt.HYPERPARAMS_SAMPLER.update(SAMPLERS)
    rl_zoo3.hyperparams_opt.HYPERPARAMS_CONVERTER.update(dfp=convert_dfp_params, ensemble_dfp=convert_dfp_params)
    manager = rl_zoo3.exp_manager.ExperimentManager
    for name, replacement in REPLACED_METHODS.items():
        original = getattr(manager, name)
        # A second call replaces nothing twice
        if not getattr(original, "sb3_dfp_replacement", False):
            replaced = replacement(original)
            replaced.sb3_dfp_replacement = True
            setattr(manager, name, replaced)


def main() -> None:
    if len(sys.argv) < 2 or sys.argv[1] not in ZOO_COMMANDS:
        raise SystemExit(f"usage: python -m sb3_dfp.zoo {{{','.join(ZOO_COMMANDS)}}} [RL Zoo arguments]")
    command = sys.argv[1]
    sys.argv = [f"rl_zoo3.{command}", *sys.argv[2:]]
    register()
    getattr(importlib.import_module(f"rl_zoo3.{command}"), command)()


if __name__ == "__main__":
    main()
