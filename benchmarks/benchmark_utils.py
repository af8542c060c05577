"""Shared by the benchmark scripts: models and envs from the shipped RL Zoo hyperparameters, results as JSON lines."""

import argparse
import datetime
import hashlib
import inspect
import json
import os
import platform
import subprocess
import sys
from pathlib import Path
from typing import Any

import rl_zoo3
import yaml
from rl_zoo3.utils import get_wrapper_class
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.vec_env import VecEnv

from sb3_dfp.zoo import ALGORITHMS, hyperparams_path

REPOSITORY = Path(__file__).resolve().parent.parent
# The paths whose uncommitted changes would make a result differ from its commit's
RESULT_PATHS = ("sb3_dfp", "benchmarks", "hyperparams", "docs/reports/diagnostics")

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


# The greedy test episodes' seed: the same for every model, so that models compare on the same starts
GOAL_TEST_SEED = 10_000


def goal_test_env(entry: dict[str, Any], env_id: str, goal: list[float]) -> VecEnv:
    """The greedy test episodes' env: ``goal`` fixed, seeded with ``GOAL_TEST_SEED``."""
    return make_env(entry, env_id, seed=GOAL_TEST_SEED, goal=goal, goal_space=None)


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
    """
    Print ``result`` as a JSON line, and append it to ``out`` when given. A line that trained no
    model of its own (an analysis of saved models or logs) and has no manifest gets one here: the
    code, the command, its seed, the date and the machine.
    """
    if "manifest" not in result:
        result = {**result, "manifest": manifest([result["seed"]] if "seed" in result else [], {})}
    line = json.dumps(result)
    print(line, flush=True)
    if out is not None:
        out.parent.mkdir(parents=True, exist_ok=True)
        with open(out, "a") as file:
            file.write(line + "\n")


def read_results(path: Path) -> list[dict[str, Any]]:
    """The result lines of a JSON lines file."""
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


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


def _git(*arguments: str) -> str:
    """A git command's output in this repository ("" outside a git checkout)."""
    try:
        return subprocess.run(["git", *arguments], cwd=REPOSITORY, capture_output=True, text=True, check=True).stdout.rstrip()
    except (OSError, subprocess.CalledProcessError):
        return ""


def _as_json(value: Any) -> Any:
    """``value`` as JSON can hold it: containers element by element, anything else that is no number or string by its repr."""
    if isinstance(value, dict):
        return {str(key): _as_json(item) for key, item in value.items()}
    if isinstance(value, list | tuple):
        return [_as_json(item) for item in value]
    if value is None or isinstance(value, bool | int | float | str):
        return value
    if hasattr(value, "item") and getattr(value, "size", None) == 1:  # numpy and torch scalars
        return value.item()
    if hasattr(value, "tolist"):
        return value.tolist()
    return repr(value)


def resolved_hyperparameters(model: BaseAlgorithm) -> dict[str, Any]:
    """
    Every constructor argument of ``model``'s class as the model holds it after construction (the
    class' defaults included), so that a result line says what ran, not only what was given.
    Arguments the model keeps under no attribute of their name are left out.
    """
    resolved = {}
    for name in inspect.signature(type(model).__init__).parameters:
        if name in ("self", "env", "verbose", "device", "_init_setup_model", "tensorboard_log") or not hasattr(model, name):
            continue
        resolved[name] = _as_json(getattr(model, name))
    resolved["policy"] = type(model.policy).__name__
    return resolved


def code_state() -> dict[str, Any]:
    """
    The commit checked out, the files under ``RESULT_PATHS`` that differ from it (untracked ones
    included) and a hash of those differences (the tracked files' diff and the untracked files'
    contents), which tells two working trees on the same commit apart.
    """
    changed = _git("status", "--porcelain", "--untracked-files=all", "--", *RESULT_PATHS).splitlines()
    digest = hashlib.sha256(_git("diff", "HEAD", "--", *RESULT_PATHS).encode())
    for line in sorted(changed):
        path = REPOSITORY / line[3:]
        if line.startswith("??") and path.is_file():
            digest.update(line[3:].encode() + b"\0" + path.read_bytes())
    return {
        "commit": _git("rev-parse", "HEAD"),
        "uncommitted_changes": sorted(line[3:] for line in changed),
        "uncommitted_diff_sha256": digest.hexdigest() if changed else None,
        "read_at": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
    }


# Read when a script imports this module, about when it imports the package: the code it runs,
# even if the checkout changes (another commit, edits) while it trains
CODE_AT_START = code_state()


def manifest(seeds: list[int], hyperparameters: dict[str, Any], **details: Any) -> dict[str, Any]:
    """
    What every result line carries to be reproduced: the code the process runs (the commit and the
    uncommitted changes under ``RESULT_PATHS`` when it started, see :data:`CODE_AT_START`), the
    command, the seeds, the fully resolved hyperparameters, the date and the machine.

    :param seeds: the seeds of the run (or of the runs the line sums up)
    :param hyperparameters: the hyperparameters, resolved (see :func:`resolved_hyperparameters`)
    :param details: anything else the line needs to be rerun (env, wrappers, budget...)
    """
    return {
        **CODE_AT_START,
        "command": " ".join([Path(sys.executable).name, *sys.argv]),
        "seeds": list(seeds),
        "hyperparameters": _as_json(hyperparameters),
        **_as_json(details),
        "date": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        "machine": {"platform": platform.platform(), "nproc": os.cpu_count(), "python": platform.python_version()},
    }
