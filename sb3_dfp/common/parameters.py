"""
The checks of the hyperparameters DFP is given: each raises a ``ValueError`` that names the
parameter and how to fix it (Optuna prunes a trial with a bad value instead of dying).
"""

import itertools
import numbers
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

DEFAULT_FUTURE_STEPS = (1, 2, 4, 8, 16, 32)
TEMPORAL_PRESETS = ("thesis", "last", "uniform")
# The DFP paper feeds the measurements as x / 100 (apart from the targets' scales): a counter
# that grows all episode stays a small input, so its levels never seen early in training do not
# sway the action choice
DEFAULT_MEASUREMENT_INPUT_SCALE = 100.0


def as_int(name: str, value: Any, minimum: int | None = None) -> int:
    """
    An integer parameter, also when it comes as an integral float (``!!float 1e5`` in an RL Zoo
    file); a string is refused, as SB3 refuses one (``train_freq="4"``).

    :param name: the parameter's name, for the message
    :param value: the value given
    :param minimum: the smallest value allowed, if any
    """
    if isinstance(value, str):
        raise ValueError(
            f"{name} must be an integer, got the string {value!r} (YAML 1.1 reads 1e5 as a string): write the "
            "number in digits (100000) or as !!float 1e5, without quotes."
        )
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
    if isinstance(value, str):
        try:
            value = float(value)
        except ValueError:
            raise ValueError(f"{name} must be a number, got the string {value!r}.") from None
    number = _as_real(name, value, "a number")
    below = low is not None and (number <= low if low_open else number < low)
    if below or (high is not None and number > high):
        interval = f"{'(' if low_open else '['}{'-inf' if low is None else low}, {'inf' if high is None else high}]"
        raise ValueError(f"{name} must be in {interval}, got {value!r}.")
    return number


def _as_real(name: str, value: Any, kind: str) -> float:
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


@dataclass(frozen=True)
class NetworkValues:
    """
    The hyperparameters a DFP network's weights compute with, declared once: checked and made
    canonical here, given to the policy as they are, saved with the model, and compared (never
    changed) when a model, its parameters or its policy is loaded.

    :param n_measurements: number of measurements
    :param future_steps: the offsets ``k`` at which the changes ``m[t + k] - m[t]`` are predicted
    :param temporal_coefficients: the weight of each offset in the objective, or a preset name
    :param measurement_scales: per-measurement scales the targets are divided by (None: 1)
    :param measurement_input_scales: per-measurement scales the measurement module divides its input by (None: 100)
    :param weight_averaging: whether a moving average of the weights acts
    :param ensemble_size: how many copies of the prediction streams (DFP: 1)
    """

    n_measurements: int
    future_steps: Sequence[int] = DEFAULT_FUTURE_STEPS
    temporal_coefficients: Sequence[float] | str = "thesis"
    measurement_scales: Sequence[float] | None = None
    measurement_input_scales: Sequence[float] | None = None
    weight_averaging: bool = False
    ensemble_size: int = 1

    def __post_init__(self) -> None:
        future_steps = check_future_steps(self.future_steps)
        canonical = dict(
            future_steps=future_steps,
            temporal_coefficients=check_temporal_coefficients(self.temporal_coefficients, len(future_steps)),
            measurement_scales=tuple(check_scales("measurement_scales", self.measurement_scales, self.n_measurements, 1.0)),
            measurement_input_scales=tuple(
                check_scales(
                    "measurement_input_scales",
                    self.measurement_input_scales,
                    self.n_measurements,
                    DEFAULT_MEASUREMENT_INPUT_SCALE,
                )
            ),
            weight_averaging=bool(self.weight_averaging),
            ensemble_size=as_int("ensemble_size", self.ensemble_size, minimum=1),
        )
        for name, value in canonical.items():
            object.__setattr__(self, name, value)  # (frozen: the canonical values replace the given ones once)

    def refuse_changes(self, who: str, **asked: Any) -> None:
        """
        Refuse the values ``asked`` (by name) where they differ from these (saved) ones.

        :param who: what asked for them, the message's subject ("load() was given")
        :param asked: values by name, e.g. ``**dataclasses.asdict(other)``
        """
        changed = {name: (getattr(self, name), value) for name, value in asked.items() if getattr(self, name) != value}
        if changed:
            raise ValueError(
                f"{who} values the saved weights were not trained with ((saved, given) by name): {changed}. "
                "They are part of what the network computes: keep them, or train a new model."
            )
