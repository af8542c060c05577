"""Small helpers shared by the algorithms."""

from typing import Any

import torch as th

from sb3_dfp.common.policies import goal_objective


def refuse_owned_kwargs(kwargs: dict[str, Any] | None, kwargs_name: str, owned: tuple[str, ...]) -> None:
    """
    Refuse entries of ``kwargs`` that an algorithm's own parameters decide (one of the two values
    would be lost silently).

    :param kwargs: ``policy_kwargs`` or ``replay_buffer_kwargs``, as given
    :param kwargs_name: its name, for the error message
    :param owned: the names of the entries the algorithm sets
    """
    given = kwargs or {}
    for key in owned:
        if key in given:
            raise ValueError(f"Pass {key} to the algorithm itself, not in {kwargs_name} (got {given[key]!r} there).")


def masked_mse_loss(taken: th.Tensor, scaled_targets: th.Tensor, mask: th.Tensor) -> th.Tensor:
    """
    Mean squared error of the predictions for the actions taken, over the unmasked targets. Extra
    dimensions between the batch and the offsets (copies of the predictor) are averaged each on
    its own, then summed: each copy learns as one DFP would.

    :param taken: (batch, copies..., n_future_steps, n_measurements), in scaled units
    :param scaled_targets: the targets divided by the measurement scales, broadcastable to ``taken``
    :param mask: (batch, copies..., n_future_steps), broadcastable to ``taken`` without its last dimension
    """
    squared_errors = th.where(mask[..., None], (taken - scaled_targets) ** 2, 0.0)
    mask = mask.expand(taken.shape[:-1])
    counts = mask.sum(dim=(0, mask.dim() - 1)).clamp(min=1) * taken.shape[-1]
    return (squared_errors.sum(dim=(0, -2, -1)) / counts).sum()


def objective_statistics(predictions: th.Tensor, goal: th.Tensor, temporal_coefficients: th.Tensor) -> dict[str, float]:
    """
    How far apart the actions' goal objectives are predicted (``objective_spread``), beside how large
    the objective is (``objective_size``), averaged over a batch in scaled units. A spread near 0
    next to the size means that the measurements show the actions no difference within the horizon:
    the greedy policy has no signal.

    :param predictions: (batch, n_actions, n_future_steps, n_measurements)
    :param goal: (batch, n_measurements)
    :param temporal_coefficients: (n_future_steps,)
    """
    objective = goal_objective(predictions, goal, temporal_coefficients)
    spread = (objective.amax(dim=1) - objective.amin(dim=1)).mean().item()
    return {"objective_spread": spread, "objective_size": objective.abs().mean().item()}
