"""
DFP's observation contract and the checks of the numbers it is given, in one place.

The wrapper, the replay buffer, the policy and the algorithm all read the dict keys and call the
checks from here, so that each rule (what a goal, a measurement space, a scale or an integer
parameter must be) is written once and gives the same message wherever it is broken. Every
check raises a ``ValueError`` that names the parameter and how to fix it (Optuna prunes a trial
with a bad value instead of dying).
"""

import itertools
import numbers
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from gymnasium import spaces
from stable_baselines3.common.preprocessing import is_image_space

MEASUREMENTS_KEY = "measurements"
GOAL_KEY = "goal"
OBSERVATION_KEY = "observation"
DFP_KEYS = (MEASUREMENTS_KEY, GOAL_KEY)

DEFAULT_FUTURE_STEPS = (1, 2, 4, 8, 16, 32)
TEMPORAL_PRESETS = ("thesis", "last", "uniform")

_WRAP_HINT = (
    "Wrap the env with sb3_dfp.MeasurementWrapper, e.g. make_vec_env(env_id, wrapper_class=MeasurementWrapper), "
    "and act on the observations of that env (model.get_env())."
)


def as_int(name: str, value: Any, minimum: int | None = None) -> int:
    """
    An integer parameter, also when it comes as an integral float (``1e5`` from YAML) or a string of
    a number ("64"); anything else is refused.

    :param name: the parameter's name, for the message
    :param value: the value given
    :param minimum: the smallest value allowed, if any
    """
    number = _as_real(name, value, "an integer")
    if not number.is_integer():
        raise ValueError(f"{name} must be an integer, got {value!r}.")
    if minimum is not None and number < minimum:
        raise ValueError(f"{name} must be an integer >= {minimum}, got {value!r}.")
    return int(number)


def as_float(name: str, value: Any, low: float | None = None, high: float | None = None, low_open: bool = False) -> float:
    """
    A finite float parameter, also when it comes as a string of a number ("1e-4": YAML 1.1 reads a
    float without a dot as a string), within ``[low, high]`` (``(low, high]`` if ``low_open``).

    :param name: the parameter's name, for the message
    :param value: the value given
    """
    number = _as_real(name, value, "a number")
    below = low is not None and (number <= low if low_open else number < low)
    if below or (high is not None and number > high):
        interval = f"{'(' if low_open else '['}{'-inf' if low is None else low}, {'inf' if high is None else high}]"
        raise ValueError(f"{name} must be in {interval}, got {value!r}.")
    return number


def check_choice(name: str, value: Any, choices: Sequence[str]) -> str:
    """``value`` if it is one of ``choices``, else a ValueError that lists them."""
    if value not in choices:
        raise ValueError(f"{name} must be one of {tuple(choices)}, got {value!r}.")
    return str(value)


def _as_real(name: str, value: Any, kind: str) -> float:
    if isinstance(value, str):
        try:
            value = float(value)
        except ValueError:
            raise ValueError(f"{name} must be {kind}, got the string {value!r}.") from None
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not np.isfinite(float(value)):
        raise ValueError(f"{name} must be {kind} (finite), got {value!r}.")
    return float(value)


def as_finite_vector(name: str, values: Any, size: int, what: str) -> np.ndarray:
    """
    A vector of ``size`` finite numbers (a string, even of digits, is refused: "12" is not [1, 2]).

    :param name: the parameter's name, for the message
    :param values: the values given
    :param size: how many there must be
    :param what: what one value stands for ("one per measurement")
    """
    array = None
    if not isinstance(values, str | bytes | Mapping):
        try:
            array = np.asarray(values, dtype=np.float64)
        except (TypeError, ValueError):
            array = None
    if array is None or array.shape != (size,) or not np.isfinite(array).all():
        raise ValueError(f"{name} must hold {size} finite numbers ({what}), got {values!r}.")
    return array


def check_scales(name: str, scales: Sequence[float] | None, n_measurements: int, default: float) -> list[float]:
    """
    Per-measurement scales: ``n_measurements`` finite positive numbers (``default`` for each if None).
    """
    if scales is None:
        return [default] * n_measurements
    values = as_finite_vector(name, scales, n_measurements, "one per measurement")
    if not (values > 0).all():
        raise ValueError(f"{name} must be positive (one per measurement), got {scales!r}.")
    return values.tolist()


def check_goal(goal: Any, n_measurements: int) -> np.ndarray:
    """A goal: one finite weight per measurement, as float32."""
    return as_finite_vector("The goal", goal, n_measurements, "one weight per measurement").astype(np.float32)


def check_future_steps(future_steps: Sequence[int]) -> tuple[int, ...]:
    """
    The future steps (prediction offsets): strictly increasing positive integers.

    :param future_steps: the offsets ``k`` at which ``m[t + k] - m[t]`` is predicted
    """
    if isinstance(future_steps, str | bytes) or not isinstance(future_steps, Sequence | np.ndarray):
        raise ValueError(f"future_steps must be a list of offsets such as [1, 2, 4, 8, 16, 32], got {future_steps!r}.")
    steps = tuple(as_int("future_steps", k, minimum=1) for k in future_steps)
    if len(steps) == 0:
        raise ValueError("future_steps is empty: use offsets such as [1, 2, 4, 8, 16, 32].")
    if any(later <= earlier for earlier, later in itertools.pairwise(steps)):
        raise ValueError(f"future_steps must be strictly increasing, got {steps}: sort them and remove duplicates.")
    return steps


def temporal_preset(name: str, n_future_steps: int) -> tuple[float, ...]:
    """
    Temporal coefficients by name, for any number of future steps: "thesis" weighs the last three
    offsets 0.5, 0.5, 1 (the first ones are auxiliary targets), "last" only the last offset, and
    "uniform" every offset alike.

    :param name: one of ``TEMPORAL_PRESETS``
    :param n_future_steps: number of prediction offsets
    """
    if name == "thesis":
        return ((0.0,) * n_future_steps + (0.5, 0.5, 1.0))[-n_future_steps:]
    if name == "last":
        return (0.0,) * (n_future_steps - 1) + (1.0,)
    if name == "uniform":
        return (1.0,) * n_future_steps
    raise ValueError(f"Unknown temporal coefficients preset {name!r}: choose among {TEMPORAL_PRESETS} or give the values.")


def check_temporal_coefficients(temporal_coefficients: Sequence[float] | str, n_future_steps: int) -> tuple[float, ...]:
    """
    The weight of each offset in the objective, or a preset name: one finite, non-negative number
    per future step, not all zero (the objective would be 0 for every action, which then always
    picks the first one).
    """
    if isinstance(temporal_coefficients, str):
        return temporal_preset(temporal_coefficients, n_future_steps)
    values = as_finite_vector("temporal_coefficients", temporal_coefficients, n_future_steps, "one per future step")
    if (values < 0).any() or not (values > 0).any():
        raise ValueError(
            f"temporal_coefficients must be non-negative and not all zero, got {temporal_coefficients!r}: "
            f"the objective would not tell the actions apart (or use a preset among {TEMPORAL_PRESETS})."
        )
    return tuple(values.tolist())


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
    if not isinstance(measurements, spaces.Box) or len(measurements.shape) != 1:
        raise ValueError(f"The '{MEASUREMENTS_KEY}' entry must be a 1-D Box of shape (m,), got {measurements}.")
    goal = observation_space.spaces.get(GOAL_KEY)
    if not isinstance(goal, spaces.Box) or goal.shape != measurements.shape:
        raise ValueError(
            f"The '{GOAL_KEY}' entry must be a Box of the measurements' shape {measurements.shape}, got {goal}: "
            "give one goal weight per measurement."
        )
    return int(measurements.shape[0])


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
    if not np.isfinite(np.asarray(observation[GOAL_KEY], dtype=np.float64)).all():
        raise ValueError(f"The observation's goal is not finite: {observation[GOAL_KEY]}. Give finite goal weights.")
