"""What ``load()`` is given must agree with the saved model, or be refused."""

import inspect
import io
import pathlib
from typing import TYPE_CHECKING, Any

import torch as th
from stable_baselines3.common.base_class import maybe_make_env
from stable_baselines3.common.save_util import load_from_zip_file
from stable_baselines3.common.type_aliases import GymEnv
from stable_baselines3.common.vec_env import VecEnv

from sb3_dfp.common.parameters import check_future_steps
from sb3_dfp.common.utils import refuse_owned_kwargs

if TYPE_CHECKING:
    from sb3_dfp.dfp.dfp import DFP


def check_load_arguments(
    algorithm: "type[DFP]",
    path: str | pathlib.Path | io.BufferedIOBase,
    env: GymEnv | str | None,
    device: th.device | str,
    custom_objects: dict[str, Any] | None,
    overrides: dict[str, Any],
) -> VecEnv | None:
    """
    Refuse what ``algorithm.load()`` is given that disagrees with the saved model: keywords that are
    no parameters of the class, entries of ``policy_kwargs`` or ``replay_buffer_kwargs`` that the
    algorithm sets, values of the hyperparameters the saved weights compute with
    (``_network_values``), an env of another observation space.

    :return: the env, made from its id and wrapped as the algorithm wraps it (None if none was given)
    """
    unknown = sorted(set(overrides) - set(inspect.signature(algorithm.__init__).parameters) - {"policy", "env"})
    if unknown:
        raise TypeError(f"{algorithm.__name__}.load() got {unknown}, which are no parameters of {algorithm.__name__}: a typo?")
    refuse_owned_kwargs(overrides.get("policy_kwargs"), "policy_kwargs", algorithm.owned_policy_kwargs)
    refuse_owned_kwargs(overrides.get("replay_buffer_kwargs"), "replay_buffer_kwargs", algorithm.owned_replay_buffer_kwargs)
    if not overrides and env is None:
        return None  # (nothing to compare: the file is read once, by SB3's load)
    start = path.tell() if isinstance(path, io.BufferedIOBase) else 0
    saved, _, _ = load_from_zip_file(path, device=device, custom_objects=custom_objects)
    if isinstance(path, io.BufferedIOBase):
        path.seek(start)
    assert saved is not None
    saved.update(custom_objects or {})
    # As the constructor does, an env id makes the env
    wrapped = None if env is None else algorithm._wrap_env(maybe_make_env(env, verbose=0), saved["verbose"])
    if not issubclass(saved["policy_class"], algorithm.policy_aliases["MlpPolicy"]):
        return wrapped  # (the constructor refuses a file of the other algorithm, naming the class to load it with)
    # (checked first: the other values' checks count on the number of offsets)
    if "future_steps" in overrides and len(check_future_steps(overrides["future_steps"])) != len(saved["future_steps"]):
        raise ValueError(
            f"load() was given future_steps={overrides['future_steps']}, the saved weights were trained with "
            f"{tuple(saved['future_steps'])}: they are part of what the network computes; keep them, or train a new model."
        )
    checked = []
    for data in (saved, {**saved, **overrides}):
        probe = algorithm.__new__(algorithm)
        probe.__dict__.update(data)
        probe._check_hyperparameters()  # (the constructor's checks and canonical values)
        checked.append(probe._network_values())
    changed = {name: (checked[0][name], checked[1][name]) for name in checked[0] if checked[0][name] != checked[1][name]}
    if changed:
        raise ValueError(
            f"load() was given values the saved weights were not trained with ((saved, given) by name): {changed}. "
            "They are part of what the network computes: keep them, or train a new model."
        )
    if wrapped is not None and wrapped.observation_space != saved["observation_space"]:
        raise ValueError(
            f"The env's observation space (as DFP wraps it) {wrapped.observation_space} is not the saved model's "
            f"{saved['observation_space']}: build the env as it was trained (the same measurements and wrappers: the "
            "RL Zoo entry's env_wrapper, or sb3_dfp.envs.make_dfp_env for the project's envs)."
        )
    return wrapped
