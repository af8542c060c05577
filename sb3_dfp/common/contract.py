"""
DFP's observation contract: the dict keys, and what an observation space and an observation must
be. The env is checked where it enters the model (wrapped or set), an observation where it is
given to ``predict``; the buffer and the policy trust what passed.
"""

from collections.abc import Mapping
from typing import Any

import numpy as np
from gymnasium import spaces
from stable_baselines3.common.preprocessing import is_image_space
from stable_baselines3.common.type_aliases import GymEnv
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper, VecFrameStack, unwrap_vec_normalize

from sb3_dfp.common.parameters import as_finite_vector

MEASUREMENTS_KEY = "measurements"
GOAL_KEY = "goal"
OBSERVATION_KEY = "observation"
DFP_KEYS = (MEASUREMENTS_KEY, GOAL_KEY)
# The info entry in which the call counters count each env's resets and steps, whoever made them:
# (calls through the counter, calls that reached the env past it, whether this call is a reset). A
# count that moves by more than the model's own step tells it that another caller (an evaluation on
# the training env) moved the env, so that the stored episode must end there
ENV_CALLS_KEY = "env_calls"
# The info entry in which a call counter keeps the step's reward as the env gave it: a VecEnv keeps its
# rewards as float32, which the cumulative reward of a VecEnv of plain envs would sum otherwise
REWARD_KEY = "env_reward"
# The measurements' dtype: targets are differences of levels, so the levels keep every digit
MEASUREMENTS_DTYPE = np.float64

_WRAP_HINT = (
    "Wrap the env with sb3_dfp.MeasurementWrapper, e.g. make_vec_env(env_id, wrapper_class=MeasurementWrapper), "
    "and act on the observations of that env (model.get_env())."
)


def check_goal(goal: Any, n_measurements: int) -> np.ndarray:
    """A goal: one finite weight per measurement, not all zero, as float32."""
    checked = as_finite_vector("The goal", goal, n_measurements, "one weight per measurement").astype(np.float32)
    if not checked.any():
        raise ValueError(
            f"The goal {checked.tolist()} weighs no measurement: every action's objective would be 0 and the greedy "
            "action always the first. Give at least one non-zero weight."
        )
    return checked


def check_measurement_space(observation_space: spaces.Space) -> int:
    """
    Check that an observation space follows DFP's contract: a Dict with a 1-D ``measurements`` Box
    and a ``goal`` Box of the same shape.

    :param observation_space: the observation space to check
    :return: the number of measurements
    """
    if not isinstance(observation_space, spaces.Dict) or MEASUREMENTS_KEY not in observation_space.spaces:
        raise ValueError(
            f"DFP needs a Dict observation with a '{MEASUREMENTS_KEY}' entry, got {observation_space}. {_WRAP_HINT}"
        )
    measurements = observation_space[MEASUREMENTS_KEY]
    if not isinstance(measurements, spaces.Box) or len(measurements.shape) != 1 or measurements.shape[0] == 0:
        raise ValueError(f"The '{MEASUREMENTS_KEY}' entry must be a 1-D Box of shape (m,), m >= 1, got {measurements}.")
    goal = observation_space.spaces.get(GOAL_KEY)
    if not isinstance(goal, spaces.Box) or goal.shape != measurements.shape:
        raise ValueError(
            f"The '{GOAL_KEY}' entry must be a Box of the measurements' shape {measurements.shape}, got {goal}: "
            "give one goal weight per measurement."
        )
    return int(measurements.shape[0])


def check_dfp_env(env: GymEnv) -> None:
    """
    Check an env given to a model: its observation space follows DFP's contract (the same in every
    env of a VecEnv), its actions are 0..n-1, and no VecEnv wrapper changes the goal or the
    measurements (``VecNormalize`` of them, ``VecFrameStack`` above the wrapper that adds them).
    """
    action_space = env.action_space
    if isinstance(action_space, spaces.Discrete) and action_space.start != 0:
        raise ValueError(f"DFP's actions are 0..n-1, the env's are {action_space}: shift them in a gymnasium ActionWrapper.")
    wrapper = env
    # A VecEnv wrapper that adds DFP's keys (VecCumulativeReward) reads none: what is below it is free
    while isinstance(wrapper, VecEnvWrapper) and MEASUREMENTS_KEY in getattr(wrapper.venv.observation_space, "spaces", {}):
        if isinstance(wrapper, VecFrameStack):
            raise ValueError(
                "VecFrameStack stacks every key of a Dict observation, the goal and the measurements too (the model "
                "would read stacked goals, and the zero padding at episode starts would make jumps in the targets). "
                "Stack the env's own observation before DFP's keys are added: MeasurementWrapper("
                "gymnasium.wrappers.FrameStackObservation(env, 4), ...), or in an RL Zoo file an env_wrapper entry "
                "(not frame_stack)."
            )
        wrapper = wrapper.venv
    check_measurement_space(env.observation_space)
    if isinstance(env, VecEnv):
        spaces_of_envs = env.get_attr("observation_space")
        if any(space != spaces_of_envs[0] for space in spaces_of_envs):
            raise ValueError(
                f"The VecEnv's envs have different observation spaces ({sorted(set(map(str, spaces_of_envs)))}): give "
                "every env the same measurements (one measure, one n_measurements)."
            )
    vec_normalize = unwrap_vec_normalize(env) if isinstance(env, VecEnv) else None
    if vec_normalize is not None and not isinstance(vec_normalize.observation_space, spaces.Dict):
        raise ValueError(
            "This VecEnv is normalised below the cumulative reward DFP adds as its measurement: the measurement would "
            "be the normalised reward. Give DFP's keys first, make_vec_env(env_id, wrapper_class=MeasurementWrapper), "
            "then VecNormalize(venv, norm_obs_keys=['observation'], norm_reward=...)."
        )
    if vec_normalize is not None and vec_normalize.norm_obs:
        normalized = [key for key in DFP_KEYS if key in (vec_normalize.norm_obs_keys or [])]
        if normalized:
            raise ValueError(
                f"VecNormalize normalises {normalized}: the goal must reach the policy unchanged and the targets "
                "are the measurements' own changes. Normalise the other keys only: "
                "VecNormalize(venv, norm_obs_keys=['observation']), or in an RL Zoo file "
                "normalize: \"dict(norm_obs_keys=['observation'])\" (or norm_obs=False)."
            )


def check_observation(observation: Any, observation_space: spaces.Dict) -> None:
    """
    Check an observation given to the model (``predict``, ``predict_future``): a dict with every key
    of the space, each of the space's shape or a batch of it, all with the same batch size, and a
    finite goal.

    :param observation: a dict observation, of one env or of a VecEnv
    :param observation_space: the model's observation space
    """
    if not isinstance(observation, Mapping):
        kind = type(observation).__name__
        raise ValueError(
            f"DFP acts on dict observations with '{MEASUREMENTS_KEY}' and '{GOAL_KEY}', got a {kind}. {_WRAP_HINT}"
        )
    missing = [key for key in observation_space.spaces if key not in observation]
    if missing:
        raise ValueError(f"The observation has no {missing} (it has {list(observation)}). {_WRAP_HINT}")
    unknown = [key for key in observation if key not in observation_space.spaces]
    if unknown:
        raise ValueError(f"The observation has keys the model does not read, {unknown}: give {list(observation_space)}.")
    batch_sizes: set[int | None] = set()
    for key, space in observation_space.spaces.items():
        shape = np.shape(observation[key])
        # SB3 transposes channel-last images to the channels-first space (VecTransposeImage)
        own_shape = space.shape or ()
        expected = [own_shape, (*own_shape[1:], own_shape[0])] if is_image_space(space) else [own_shape]
        if shape in expected:
            batch_sizes.add(None)
        elif shape[1:] in expected:
            batch_sizes.add(shape[0])
        else:
            raise ValueError(
                f"The observation's '{key}' has shape {shape}, expected {space.shape} or (n_envs, *{space.shape})."
            )
    if len(batch_sizes) > 1:
        raise ValueError(f"The observation's entries are not one batch: their batch sizes are {batch_sizes} (None: no batch).")
    for key, what in ((GOAL_KEY, "goal weights"), (MEASUREMENTS_KEY, "measurements")):
        try:
            finite = bool(np.isfinite(np.asarray(observation[key], dtype=np.float64)).all())
        except (TypeError, ValueError):
            finite = False
        if not finite:
            raise ValueError(f"The observation's {key} must be finite numbers, got {observation[key]}: give finite {what}.")
