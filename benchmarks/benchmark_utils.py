"""Shared by the benchmark scripts: models and envs from the shipped RL Zoo hyperparameters, results as JSON lines."""

import argparse
import json
from pathlib import Path
from typing import Any

import rl_zoo3
import yaml
from rl_zoo3.utils import get_wrapper_class
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.vec_env import VecEnv

from sb3_dfp.zoo import ALGORITHMS, hyperparams_path

# Zoo entries that are not constructor arguments
NOT_KWARGS = {"n_timesteps", "env_wrapper", "env_kwargs", "n_envs", "normalize", "frame_stack", "callback"}


def entries_path(algo: str) -> Path:
    """The algorithm's hyperparameter file: ours for DFP and EnsembleDFP, the RL Zoo's otherwise."""
    return hyperparams_path(algo) if algo in ALGORITHMS else Path(rl_zoo3.__file__).parent / "hyperparams" / f"{algo}.yml"


def read_entries(algo: str) -> dict[str, dict[str, Any]]:
    """Every entry of the algorithm's hyperparameter file, by env id."""
    with open(entries_path(algo)) as file:
        return yaml.load(file, Loader=yaml.UnsafeLoader)  # the zoo's files use !!float tags


def load_entry(algo: str, env_id: str, overrides: dict[str, Any] | None = None) -> dict[str, Any]:
    """
    The algorithm's entry for ``env_id``: ours for DFP and EnsembleDFP, the RL Zoo's otherwise.

    :param overrides: entries replacing the file's (a tuning probe)
    """
    entries = read_entries(algo)
    if env_id not in entries:
        path = entries_path(algo)
        raise ValueError(f"{path} has no entry for {env_id}: add one or pass every setting with --hyperparams.")
    return {**entries[env_id], **(overrides or {})}


def make_env(
    entry: dict[str, Any],
    env_id: str,
    seed: int,
    n_envs: int = 1,
    vec_env_cls: type[VecEnv] | None = None,
    **env_kwargs: Any,
) -> VecEnv:
    """
    ``n_envs`` envs as the zoo makes them from ``entry`` (wrapper and env kwargs), with ``env_kwargs``
    on top, in a ``vec_env_cls`` (SB3's default, ``DummyVecEnv``, if None).
    """
    return make_vec_env(
        env_id,
        n_envs=n_envs,
        seed=seed,
        wrapper_class=get_wrapper_class(entry),  # the zoo's parser: a class name, or a name with its kwargs
        env_kwargs={**entry.get("env_kwargs", {}), **env_kwargs},
        vec_env_cls=vec_env_cls,
    )


def goal_test_env(entry: dict[str, Any], env_id: str, goal: list[float]) -> VecEnv:
    """The greedy test episodes' env: ``goal`` fixed, one seed for every model, so models compare on the same starts."""
    return make_env(entry, env_id, seed=10_000, goal=goal, goal_space=None)


def monitored_env_steps(env: VecEnv) -> int:
    """Env steps taken so far by all of ``env``'s envs, as their Monitors count them (several per timestep with a repeat)."""
    return int(sum(env.get_attr("total_steps")))


def make_model(algo: str, entry: dict[str, Any], env: VecEnv, seed: int) -> BaseAlgorithm:
    """The algorithm built from the constructor arguments of ``entry``."""
    kwargs = {key: value for key, value in entry.items() if key not in NOT_KWARGS}
    if isinstance(kwargs.get("policy_kwargs"), str):
        kwargs["policy_kwargs"] = eval(kwargs["policy_kwargs"])  # the zoo's files write them as Python
    algorithm = ALGORITHMS[algo] if algo in ALGORITHMS else rl_zoo3.ALGOS[algo]
    return algorithm(env=env, seed=seed, **kwargs)


def report(result: dict[str, Any], out: Path | None) -> None:
    """Print ``result`` as a JSON line, and append it to ``out`` when given."""
    line = json.dumps(result)
    print(line, flush=True)
    if out is not None:
        out.parent.mkdir(parents=True, exist_ok=True)
        with open(out, "a") as file:
            file.write(line + "\n")


def recorded_overrides(args: argparse.Namespace) -> dict[str, Any]:
    """The run's ``--hyperparams`` for its result line, so that a probe's line says what it overrode (nothing if none)."""
    return {"hyperparams": args.hyperparams} if args.hyperparams else {}


def add_run_arguments(parser: argparse.ArgumentParser, default_seeds: list[int]) -> None:
    """The options every benchmark script shares: seeds, overrides of the shipped entry, results file."""
    parser.add_argument("--seeds", type=int, nargs="+", default=default_seeds)
    parser.add_argument(
        "--hyperparams", type=yaml.safe_load, default={}, help='YAML mapping over the shipped entry: "{batch_size: 256}"'
    )
    parser.add_argument("--out", type=Path, default=None, help="JSON lines file to append the results to")
